//! What every target shares: a reader of fuzz input as a stream of small choices, and the
//! budget of expensive steps.
//!
//! Reads never fail: past the end of the input every read returns zero, so each input, however
//! short, is one well-defined run. (A dependency such as `arbitrary` would do the same; this is
//! the little that the targets need, and it builds on stable for the `cargo test` drivers.)

// Each target reads with a part of these methods.
#![allow(dead_code)]

use std::sync::atomic::{AtomicUsize, Ordering};

/// Whether an expensive step (a CRA design, a motor fit) may run for this input: always under
/// libFuzzer (release build, `--cfg fuzzing`), and at most `limit` times per process in the
/// stable drivers, whose debug builds take up to seconds for one such step.
#[allow(unexpected_cfgs)] // `fuzzing` is cargo-fuzz's cfg.
pub fn costly(counter: &AtomicUsize, limit: usize) -> bool {
    cfg!(fuzzing) || counter.fetch_add(1, Ordering::Relaxed) < limit
}

/// The unread rest of a fuzz input.
#[derive(Debug, Clone)]
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    /// Reads `data` from its start.
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data }
    }

    /// True when every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Up to `n` bytes (fewer at the end of the input).
    pub fn take(&mut self, n: usize) -> &'a [u8] {
        let (head, tail) = self.data.split_at(n.min(self.data.len()));
        self.data = tail;
        head
    }

    /// Everything not read yet.
    pub fn rest(&mut self) -> &'a [u8] {
        self.take(self.data.len())
    }

    /// `N` bytes, zero-padded at the end of the input.
    pub fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0u8; N];
        let t = self.take(N);
        a[..t.len()].copy_from_slice(t);
        a
    }

    pub fn u8(&mut self) -> u8 {
        self.array::<1>()[0]
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }

    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// A number in `0..n` (`n` > 0): one byte when `n` <= 256, so that a choice costs one byte.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        if n <= 256 {
            usize::from(self.u8()) % n
        } else {
            self.u32() as usize % n
        }
    }

    /// One of `items` (not empty).
    pub fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.below(items.len())]
    }

    /// A double that is usually interesting: one of `typical`, a value at the edge of the
    /// floating-point range (NaN, infinities, zeros, subnormals, the extremes), or any bit
    /// pattern.
    pub fn f64(&mut self, typical: &[f64]) -> f64 {
        const EDGES: [f64; 14] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            f64::MAX,
            f64::MIN,
            1e300,
            -1e300,
        ];
        match self.u8() % 4 {
            0 | 1 if !typical.is_empty() => self.pick(typical),
            2 => self.pick(&EDGES),
            _ => f64::from_bits(self.u64()),
        }
    }
}
