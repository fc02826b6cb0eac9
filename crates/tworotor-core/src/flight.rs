//! A recorded closed-loop flight (the encoder angle, the gyro and the PWM pair the loop sent,
//! one row per period) and the checks that make a bad log an error naming the flight, the line
//! and the problem instead of a fit that looks fine: too short, a non-finite value, a time base
//! that is not uniform, a flight that never armed, no excitation, saturated throughout, and
//! flights of different periods fitted together.

/// Shortest flight the fit accepts (s).
pub const MIN_DURATION: f64 = 5.0;
/// Largest relative deviation of a time step from the flight's median step.
pub const TS_TOLERANCE: f64 = 0.01;
/// Smallest spread (max - min) of the encoder angle that counts as excitation (deg).
pub const MIN_THETA_SPAN: f64 = 0.5;
/// Smallest spread of the differential command u_R - u_L that counts as excitation (%).
pub const MIN_COMMAND_SPAN: f64 = 0.1;
/// A flight whose commands sit at one of their extremes in more than this share of the rows is
/// saturated throughout.
pub const MAX_SATURATED_SHARE: f64 = 0.9;

/// One flight: columns of equal length, one row per period. `theta_ref` may be empty (a log
/// without it), the rest must not be.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Flight {
    /// Name in messages and the report (the file, or file#segment).
    pub name: String,
    /// Time (s).
    pub t: Vec<f64>,
    /// Reference (deg), or empty.
    pub theta_ref: Vec<f64>,
    /// Encoder angle (deg).
    pub theta: Vec<f64>,
    /// Gyro (deg/s).
    pub y_g: Vec<f64>,
    /// Right motor PWM held over the period after the row (%).
    pub u_r: Vec<f64>,
    /// Left motor PWM held over the period after the row (%).
    pub u_l: Vec<f64>,
    /// The file line of each row (1-based), for messages; empty: rows are counted from 1.
    pub lines: Vec<usize>,
}

/// A flight that cannot be fitted. Every message names the flight.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error("{flight}: too short: {seconds:.2} s of flight, need at least {min} s")]
    TooShort {
        flight: String,
        seconds: f64,
        min: f64,
    },
    #[error("{flight}: column '{column}' has {len} values, column 't' has {expected}")]
    Length {
        flight: String,
        column: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("{flight}:{line}: column '{column}' is {value}, not a finite number (a lost sample?)")]
    NonFinite {
        flight: String,
        column: &'static str,
        line: usize,
        value: f64,
    },
    #[error("{flight}:{line}: {msg}")]
    Time {
        flight: String,
        line: usize,
        msg: String,
    },
    #[error(
        "{flight}: the flight never armed: u_R = u_L in every row (no differential command reached the motors)"
    )]
    NeverArmed { flight: String },
    #[error("{flight}: no excitation: {detail}")]
    Unexcited { flight: String, detail: String },
    #[error(
        "{flight}: saturated throughout: {column} sits at its limit {value} in {pct:.0} % of the rows"
    )]
    Saturated {
        flight: String,
        column: &'static str,
        value: f64,
        pct: f64,
    },
    #[error(
        "{flight}: sampled at Ts = {ts} s but {other} at Ts = {other_ts} s: identify flights of one period together"
    )]
    MismatchedTs {
        flight: String,
        ts: f64,
        other: String,
        other_ts: f64,
    },
}

impl Flight {
    /// Rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    fn line(&self, row: usize) -> usize {
        self.lines.get(row).copied().unwrap_or(row + 1)
    }

    /// Checks the flight and returns its period Ts (the mean step of t).
    pub fn check(&self) -> Result<f64, FlightError> {
        let n = self.len();
        let flight = || self.name.clone();
        let mut cols: Vec<(&'static str, &[f64])> = vec![
            ("t", &self.t),
            ("theta", &self.theta),
            ("y_g", &self.y_g),
            ("u_R", &self.u_r),
            ("u_L", &self.u_l),
        ];
        if !self.theta_ref.is_empty() {
            cols.push(("theta_ref", &self.theta_ref));
        }
        for &(column, c) in &cols {
            if c.len() != n {
                return Err(FlightError::Length {
                    flight: flight(),
                    column,
                    len: c.len(),
                    expected: n,
                });
            }
        }
        for row in 0..n {
            for &(column, c) in &cols {
                if !c[row].is_finite() {
                    return Err(FlightError::NonFinite {
                        flight: flight(),
                        column,
                        line: self.line(row),
                        value: c[row],
                    });
                }
            }
        }
        if n < 2 {
            return Err(FlightError::TooShort {
                flight: flight(),
                seconds: 0.0,
                min: MIN_DURATION,
            });
        }
        let t = &self.t;
        for k in 1..n {
            if t[k] <= t[k - 1] {
                return Err(FlightError::Time {
                    flight: flight(),
                    line: self.line(k),
                    msg: format!("t = {} does not increase (previous row {})", t[k], t[k - 1]),
                });
            }
        }
        let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        steps.sort_by(f64::total_cmp);
        let median = steps[steps.len() / 2];
        for k in 1..n {
            let d = t[k] - t[k - 1];
            if (d - median).abs() > TS_TOLERANCE * median {
                return Err(FlightError::Time {
                    flight: flight(),
                    line: self.line(k),
                    msg: format!(
                        "a step of {d} s where the flight's period is {median} s: a lost or repeated sample (the rows must be one per period)"
                    ),
                });
            }
        }
        let seconds = t[n - 1] - t[0];
        if seconds < MIN_DURATION {
            return Err(FlightError::TooShort {
                flight: flight(),
                seconds,
                min: MIN_DURATION,
            });
        }
        let du: Vec<f64> = self.u_r.iter().zip(&self.u_l).map(|(r, l)| r - l).collect();
        if du.iter().all(|&d| d == 0.0) {
            return Err(FlightError::NeverArmed { flight: flight() });
        }
        for (column, c) in [("u_R", &self.u_r), ("u_L", &self.u_l)] {
            let (lo, hi) = span(c);
            for v in [lo, hi] {
                let at = c.iter().filter(|&&x| x == v).count() as f64 / n as f64;
                if at > MAX_SATURATED_SHARE {
                    return Err(FlightError::Saturated {
                        flight: flight(),
                        column,
                        value: v,
                        pct: 100.0 * at,
                    });
                }
            }
        }
        let (tlo, thi) = span(&self.theta);
        let (ulo, uhi) = span(&du);
        if thi - tlo < MIN_THETA_SPAN || uhi - ulo < MIN_COMMAND_SPAN {
            return Err(FlightError::Unexcited {
                flight: flight(),
                detail: format!(
                    "theta spans {:.3} deg (need {MIN_THETA_SPAN}) and u_R - u_L spans {:.3} % (need {MIN_COMMAND_SPAN})",
                    thi - tlo,
                    uhi - ulo
                ),
            });
        }
        Ok(seconds / (n - 1) as f64)
    }

    /// The rows `range` as a flight of its own named `name`.
    pub fn slice(&self, name: String, range: std::ops::Range<usize>) -> Flight {
        let cut = |c: &[f64]| {
            if c.is_empty() {
                Vec::new()
            } else {
                c[range.clone()].to_vec()
            }
        };
        Flight {
            name,
            t: cut(&self.t),
            theta_ref: cut(&self.theta_ref),
            theta: cut(&self.theta),
            y_g: cut(&self.y_g),
            u_r: cut(&self.u_r),
            u_l: cut(&self.u_l),
            lines: if self.lines.is_empty() {
                range.map(|r| r + 1).collect()
            } else {
                self.lines[range].to_vec()
            },
        }
    }

    /// The armed stretches of a recording (`armed[k]`: the loop was flying at row k), each a
    /// flight named `NAME#i`. Stretches shorter than [`MIN_DURATION`] are left out. No armed
    /// row at all is [`FlightError::NeverArmed`].
    pub fn armed_segments(&self, armed: &[bool]) -> Result<Vec<Flight>, FlightError> {
        let mut out = Vec::new();
        let mut k = 0;
        let n = self.len().min(armed.len());
        let mut any = false;
        while k < n {
            if !armed[k] {
                k += 1;
                continue;
            }
            any = true;
            let start = k;
            while k < n && armed[k] {
                k += 1;
            }
            if self.t[k - 1] - self.t[start] >= MIN_DURATION {
                let name = format!("{}#{}", self.name, out.len() + 1);
                out.push(self.slice(name, start..k));
            }
        }
        if !any {
            return Err(FlightError::NeverArmed {
                flight: self.name.clone(),
            });
        }
        if out.is_empty() {
            return Err(FlightError::TooShort {
                flight: self.name.clone(),
                seconds: 0.0,
                min: MIN_DURATION,
            });
        }
        Ok(out)
    }
}

fn span(c: &[f64]) -> (f64, f64) {
    c.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        })
}

/// Checks every flight and that they share one period; returns it (the first flight's).
pub fn check_all(flights: &[Flight]) -> Result<f64, FlightError> {
    let mut first: Option<(String, f64)> = None;
    for f in flights {
        let ts = f.check()?;
        match &first {
            None => first = Some((f.name.clone(), ts)),
            Some((name, t0)) if (ts - t0).abs() > TS_TOLERANCE * t0 => {
                return Err(FlightError::MismatchedTs {
                    flight: f.name.clone(),
                    ts,
                    other: name.clone(),
                    other_ts: *t0,
                });
            }
            Some(_) => {}
        }
    }
    Ok(first.map_or(0.0, |f| f.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flight(n: usize, ts: f64) -> Flight {
        let t: Vec<f64> = (0..n).map(|k| k as f64 * ts).collect();
        let u: Vec<f64> = t.iter().map(|t| (t * 2.0).sin()).collect();
        Flight {
            name: "f".into(),
            theta: u.iter().map(|v| 5.0 * v).collect(),
            y_g: vec![0.0; n],
            u_r: u.iter().map(|v| 50.0 + v).collect(),
            u_l: u.iter().map(|v| 50.0 - v).collect(),
            t,
            ..Default::default()
        }
    }

    #[test]
    fn a_good_flight_passes_and_gives_its_period() {
        let ts = flight(400, 0.0243).check().expect("good");
        assert!((ts - 0.0243).abs() < 1e-12);
    }

    #[test]
    fn each_bad_log_gets_its_error() {
        let f = flight(100, 0.0243);
        assert!(matches!(f.check(), Err(FlightError::TooShort { .. })));
        let mut f = flight(400, 0.0243);
        f.u_l[17] = f64::NAN;
        let e = f.check().unwrap_err().to_string();
        assert!(e.starts_with("f:18: column 'u_L' is NaN"), "{e}");
        let mut f = flight(400, 0.0243);
        f.u_l = f.u_r.clone();
        assert!(matches!(f.check(), Err(FlightError::NeverArmed { .. })));
        let mut f = flight(400, 0.0243);
        f.u_r = vec![100.0; 400];
        f.u_r[3] = 99.0;
        assert!(matches!(f.check(), Err(FlightError::Saturated { .. })));
        let mut f = flight(400, 0.0243);
        f.theta = vec![1.0; 400];
        assert!(matches!(f.check(), Err(FlightError::Unexcited { .. })));
        let mut f = flight(400, 0.0243);
        f.t.remove(200);
        f.t.push(400.0 * 0.0243);
        assert!(matches!(f.check(), Err(FlightError::Time { .. })));
        let e = check_all(&[flight(400, 0.0243), flight(1000, 0.01)]).unwrap_err();
        assert!(matches!(e, FlightError::MismatchedTs { .. }), "{e}");
    }

    #[test]
    fn armed_segments_split_a_recording() {
        let f = flight(1000, 0.0243);
        let mut armed = vec![false; 1000];
        armed[100..400].iter_mut().for_each(|a| *a = true);
        armed[500..520].iter_mut().for_each(|a| *a = true);
        armed[600..1000].iter_mut().for_each(|a| *a = true);
        let s = f.armed_segments(&armed).expect("segments");
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].len(), s[1].len()), (300, 400));
        assert_eq!(s[1].lines[0], 601);
        assert!(matches!(
            f.armed_segments(&[false; 1000]),
            Err(FlightError::NeverArmed { .. })
        ));
    }
}
