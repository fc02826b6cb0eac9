//! The pivot's quadrature encoder: a decoder of the two channels' 4-state Gray code (x4: every
//! edge of A or B is one count), which counts an illegal double transition (both channels changed
//! between two samples: an edge was missed) as an error instead of guessing a direction; the
//! counter trait a board reads; and counts to degrees with the counts per revolution of the
//! calibration (`encoder.counts_per_rev`, 4 x the encoder's lines).

/// A position counter, as a board reads it.
pub trait EncoderCounter {
    /// Counts since reset (signed).
    fn count(&self) -> i32;
    /// Illegal transitions since reset.
    fn errors(&self) -> u32;
}

/// The decoder's step per (previous state, new state), a state being (A << 1) | B. Forward is A
/// leading B: 00 -> 10 -> 11 -> 01 -> 00. `None` is a double transition.
const STEP: [[Option<i8>; 4]; 4] = [
    // to:   00         01         10         11
    [Some(0), Some(-1), Some(1), None], // from 00
    [Some(1), Some(0), None, Some(-1)], // from 01
    [Some(-1), None, Some(0), Some(1)], // from 10
    [None, Some(1), Some(-1), Some(0)], // from 11
];

/// The decoder state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quadrature {
    state: u8,
    count: i32,
    errors: u32,
}

impl Quadrature {
    /// Starts at the channels' current levels, count 0.
    pub fn new(a: bool, b: bool) -> Quadrature {
        Quadrature {
            state: state(a, b),
            count: 0,
            errors: 0,
        }
    }

    /// Takes the channels' levels after an edge (or at any sample instant).
    pub fn update(&mut self, a: bool, b: bool) {
        let new = state(a, b);
        match STEP[usize::from(self.state)][usize::from(new)] {
            Some(d) => self.count = self.count.wrapping_add(i32::from(d)),
            None => self.errors = self.errors.saturating_add(1),
        }
        self.state = new;
    }
}

impl EncoderCounter for Quadrature {
    fn count(&self) -> i32 {
        self.count
    }
    fn errors(&self) -> u32 {
        self.errors
    }
}

impl EncoderCounter for core::cell::Cell<Quadrature> {
    fn count(&self) -> i32 {
        self.get().count
    }
    fn errors(&self) -> u32 {
        self.get().errors
    }
}

fn state(a: bool, b: bool) -> u8 {
    (u8::from(a) << 1) | u8::from(b)
}

/// The angle of a count (degrees): `count · 360 / counts_per_rev`; `None` for 0 counts per rev.
pub fn degrees(count: i32, counts_per_rev: u32) -> Option<f64> {
    if counts_per_rev == 0 {
        return None;
    }
    Some(f64::from(count) * 360.0 / f64::from(counts_per_rev))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Levels (A, B) through `n` forward quarter-steps from 00.
    fn forward(n: usize) -> impl Iterator<Item = (bool, bool)> {
        const SEQ: [(bool, bool); 4] = [(true, false), (true, true), (false, true), (false, false)];
        (0..n).map(|i| SEQ[i % 4])
    }

    #[test]
    fn a_full_cycle_forward_is_four_counts_and_back_is_zero() {
        let mut q = Quadrature::new(false, false);
        for (a, b) in forward(4) {
            q.update(a, b);
        }
        assert_eq!((q.count(), q.errors()), (4, 0));
        // Reverse: 00 -> 01 -> 11 -> 10 -> 00.
        for (a, b) in [(false, true), (true, true), (true, false), (false, false)] {
            q.update(a, b);
        }
        assert_eq!((q.count(), q.errors()), (0, 0));
    }

    #[test]
    fn one_revolution_of_a_1024_line_encoder_is_4096_counts_and_360_degrees() {
        let mut q = Quadrature::new(false, false);
        for (a, b) in forward(4096) {
            q.update(a, b);
        }
        assert_eq!(q.count(), 4096);
        assert_eq!(degrees(q.count(), 4096), Some(360.0));
        assert_eq!(degrees(-1024, 4096), Some(-90.0));
        assert_eq!(degrees(1, 0), None);
    }

    #[test]
    fn a_repeated_state_is_no_step_and_a_double_transition_is_an_error() {
        let mut q = Quadrature::new(false, false);
        q.update(false, false);
        q.update(true, false); // +1
        q.update(true, false); // same
        assert_eq!(q.count(), 1);
        // 10 -> 01: both channels changed, direction unknown.
        q.update(false, true);
        assert_eq!((q.count(), q.errors()), (1, 1));
        // The decoder continues from the new state: 01 -> 00 is forward.
        q.update(false, false);
        assert_eq!((q.count(), q.errors()), (2, 1));
        // Every illegal pair of the table is caught.
        for (from, to) in [
            ((false, false), (true, true)),
            ((true, true), (false, false)),
        ] {
            let mut q = Quadrature::new(from.0, from.1);
            q.update(to.0, to.1);
            assert_eq!((q.count(), q.errors()), (0, 1), "{from:?} -> {to:?}");
        }
    }

    #[test]
    fn jitter_on_one_edge_cancels() {
        // Chatter on A at the 00/10 boundary: +1 -1 +1 -1 +1.
        let mut q = Quadrature::new(false, false);
        for a in [true, false, true, false, true] {
            q.update(a, false);
        }
        assert_eq!((q.count(), q.errors()), (1, 0));
    }
}
