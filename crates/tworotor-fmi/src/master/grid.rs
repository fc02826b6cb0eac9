//! The communication points of a run: a fixed step that ends exactly at the stop time.

use crate::FmiError;

/// The communication points from `start` to `stop` by `h`: start + k h while that is before
/// `stop`, then `stop` (a point within 1e-9 relative of `stop` counts as it, as in fmpy's
/// `math.isclose`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Grid {
    start: f64,
    stop: f64,
    h: f64,
    /// Steps.
    pub n: u64,
    /// The last step's size when it is shorter than h.
    pub short_last: Option<f64>,
}

fn isclose(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

impl Grid {
    pub fn new(start: f64, stop: f64, h: f64) -> Result<Grid, FmiError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(FmiError::Other(format!("step = {h}: must be positive")));
        }
        if !(start.is_finite() && stop.is_finite() && stop > start) {
            return Err(FmiError::Other(format!(
                "stop = {stop}: must be finite and after the start time {start}"
            )));
        }
        let span = (stop - start) / h;
        if span > 1e12 {
            return Err(FmiError::Other(format!(
                "stop = {stop} with step = {h} is {span:e} steps: more than 10^12"
            )));
        }
        let at = |k: u64| start + k as f64 * h;
        let mut m = span.floor() as u64;
        while m > 0 && at(m) > stop && !isclose(at(m), stop) {
            m -= 1;
        }
        while at(m + 1) < stop || isclose(at(m + 1), stop) {
            m += 1;
        }
        // Now at(m) <= stop (or close to it) and at(m + 1) is past it.
        Ok(if m > 0 && isclose(at(m), stop) {
            Grid {
                start,
                stop,
                h,
                n: m,
                short_last: None,
            }
        } else {
            Grid {
                start,
                stop,
                h,
                n: m + 1,
                short_last: Some(stop - at(m)),
            }
        })
    }

    /// Step k: (t_k, its size, the next communication point).
    pub fn step(&self, k: u64) -> (f64, f64, f64) {
        let t = self.start + k as f64 * self.h;
        if k + 1 == self.n && self.short_last.is_some() {
            (t, self.stop - t, self.stop)
        } else {
            (t, self.h, self.start + (k + 1) as f64 * self.h)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_ends_exactly_at_stop() {
        let check = |start: f64, stop: f64, h: f64, n: u64, last: Option<f64>| {
            let g = Grid::new(start, stop, h).expect("grid");
            assert_eq!(
                (g.n, g.short_last.is_some()),
                (n, last.is_some()),
                "{start} {stop} {h}"
            );
            if let Some(l) = last {
                assert!((g.short_last.unwrap_or(0.0) - l).abs() < 1e-12, "{g:?}");
            }
            assert_eq!(
                g.step(n - 1).2,
                if last.is_some() {
                    stop
                } else {
                    start + n as f64 * h
                }
            );
        };
        check(0.0, 0.25, 0.1, 3, Some(0.05));
        check(0.0, 1.005, 0.01, 101, Some(0.005));
        check(0.0, 1.0, 0.1, 10, None);
        check(0.0, 0.3, 0.1, 3, None); // 3 * 0.1 = 0.30000000000000004: close to 0.3
        check(0.0, 20.0, 0.0243, 824, Some(20.0 - 823.0 * 0.0243));
        check(0.0, 0.01, 0.1, 1, Some(0.01));
        assert!(Grid::new(0.0, 1.0, 0.0).is_err());
        assert!(Grid::new(1.0, 1.0, 0.1).is_err());
        assert!(Grid::new(0.0, f64::NAN, 0.1).is_err());
    }
}
