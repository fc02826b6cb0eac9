//! The machine's cores for the core's data-parallel work: a [`tworotor_core::spread::Spread`]
//! on scoped threads, one contiguous chunk of the jobs per core, the caller's thread taking the
//! first. Threads are spawned per call, which pays where the jobs take milliseconds (the
//! output-error fit's windows with friction and gravity terms on) against tens of microseconds
//! for a spawn; on the fit's cheapest jobs (`--effects none`) it costs more than it saves
//! (BENCHMARKS.md: 0.16 -> 0.20 s), which a persistent pool would avoid.

use std::sync::OnceLock;

/// The cores available to this process (1 where that cannot be known).
pub fn cores() -> usize {
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Runs `job(i)` for every `i` in `0..n` over [`cores`] threads.
pub fn spread(n: usize, job: &(dyn Fn(usize) + Sync)) {
    spread_on(cores(), n, job);
}

/// [`spread`] on at most `threads` threads.
pub fn spread_on(threads: usize, n: usize, job: &(dyn Fn(usize) + Sync)) {
    let k = threads.min(n);
    if k < 2 {
        (0..n).for_each(job);
        return;
    }
    let size = n.div_ceil(k);
    std::thread::scope(|scope| {
        for a in (size..n).step_by(size) {
            let b = (a + size).min(n);
            scope.spawn(move || (a..b).for_each(job));
        }
        (0..size).for_each(job);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU32, Ordering};

    #[test]
    fn every_job_runs_once_on_any_thread_count() {
        for threads in [1, 2, 3, 8, 64] {
            for n in [0, 1, 2, 5, 20, 21] {
                let runs: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
                spread_on(threads, n, &|i| {
                    runs[i].fetch_add(1, Ordering::Relaxed);
                });
                assert!(
                    runs.iter().all(|r| r.load(Ordering::Relaxed) == 1),
                    "threads {threads}, n {n}"
                );
            }
        }
    }

    #[test]
    fn the_jobs_really_spread_over_threads_in_chunks() {
        let ids = Mutex::new(vec![None; 4]);
        spread_on(2, 4, &|i| {
            ids.lock().expect("lock")[i] = Some(std::thread::current().id());
        });
        let ids = ids.into_inner().expect("ids");
        assert_eq!(ids[0], ids[1]);
        assert_eq!(ids[2], ids[3]);
        assert_ne!(ids[0], ids[2], "two chunks, two threads");
        assert_eq!(
            ids[0],
            Some(std::thread::current().id()),
            "the caller takes the first"
        );
    }

    #[test]
    fn a_panicking_job_panics_the_caller_not_the_process() {
        let r = std::panic::catch_unwind(|| {
            spread_on(2, 4, &|i| assert!(i != 3, "job 3 fails"));
        });
        assert!(r.is_err());
    }
}
