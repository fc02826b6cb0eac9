//! How the core's data-parallel work is spread over threads: the caller's choice. The core
//! starts no threads itself (it does no I/O and keeps no clock); a caller that may use the
//! machine's cores passes a [`Spread`] that does (`tworotor_io::threads::spread`), and the
//! default is [`serial`]. Each job writes only its own slot, so the results are the same
//! whichever spread ran them.

use std::sync::Mutex;

/// Runs `job(i)` for every `i` in `0..n`, each once, in any order and on any threads, and
/// returns when all have run.
pub type Spread = fn(usize, &(dyn Fn(usize) + Sync));

/// One job after another on the caller's thread.
pub fn serial(n: usize, job: &(dyn Fn(usize) + Sync)) {
    for i in 0..n {
        job(i);
    }
}

/// `job(i, &mut slots[i])` for every slot, spread by `spread`.
pub fn each_mut<T, F>(spread: Spread, slots: &mut [T], job: F)
where
    T: Send,
    F: Fn(usize, &mut T) + Sync,
{
    // One lock per slot, each taken once by the one job that owns it: never contended.
    let cells: Vec<Mutex<&mut T>> = slots.iter_mut().map(Mutex::new).collect();
    spread(cells.len(), &|i| {
        let mut slot = cells[i]
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        job(i, &mut slot);
    });
}

/// Cuts `out` into consecutive pieces of the given lengths (which sum to `out.len()`).
pub fn split_lengths<'a>(mut out: &'a mut [f64], lengths: &[usize]) -> Vec<&'a mut [f64]> {
    let mut pieces = Vec::with_capacity(lengths.len());
    for &n in lengths {
        let (head, tail) = out.split_at_mut(n);
        pieces.push(head);
        out = tail;
    }
    debug_assert!(out.is_empty(), "lengths cover {} fewer rows", out.len());
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A spread that runs the jobs backwards, as a threaded one may reorder them.
    fn backwards(n: usize, job: &(dyn Fn(usize) + Sync)) {
        for i in (0..n).rev() {
            job(i);
        }
    }

    #[test]
    fn every_slot_gets_its_own_index_once_in_any_order() {
        for spread in [serial as Spread, backwards] {
            for n in [0, 1, 2, 5, 21] {
                let mut slots = vec![(usize::MAX, 0u32); n];
                each_mut(spread, &mut slots, |i, s| {
                    s.0 = i;
                    s.1 += 1;
                });
                for (i, s) in slots.iter().enumerate() {
                    assert_eq!(*s, (i, 1), "n {n}");
                }
            }
        }
    }

    #[test]
    fn pieces_are_consecutive_and_cover_the_buffer() {
        let mut buf: Vec<f64> = (0..10).map(f64::from).collect();
        let pieces = split_lengths(&mut buf, &[3, 0, 7]);
        assert_eq!(
            pieces.iter().map(|p| p.len()).collect::<Vec<_>>(),
            [3, 0, 7]
        );
        assert_eq!(pieces[0][0], 0.0);
        assert_eq!(pieces[2][0], 3.0);
        assert_eq!(pieces[2][6], 9.0);
    }
}
