//! The stable driver of the fuzz targets for `cargo test` (not part of the cargo-fuzz library):
//! each target's `run` on its regression inputs, its corpus, its seeds and a fixed number of
//! inputs from a seeded generator (mutated seeds and random bytes), on a worker thread watched
//! for hangs.
//!
//! A failing input is printed in hex and written to a temporary file, with the command that
//! makes it a regression test (fuzz/regressions/<target>/, replayed first on every run).
//!
//! Environment: `FUZZ_SMOKE_SCALE=N` runs N times the generated inputs (a longer search on
//! stable); `FUZZ_SMOKE_WRITE_SEEDS=1` writes the seeds into fuzz/corpus/<target>/ as
//! `seed-NN`, the starting corpus of scripts/fuzz.sh.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

/// Time without progress after which an input counts as a hang.
const HANG: Duration = Duration::from_secs(10);
/// Time spent replaying a (possibly large, locally grown) corpus, at most.
const CORPUS_BUDGET: Duration = Duration::from_secs(2);

/// xorshift64*: small, fast, and the same sequence on every machine.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    pub fn byte(&mut self) -> u8 {
        self.next_u64() as u8
    }
}

/// Bytes that matter to the targets' formats: delimiters, separators, signs, edges.
const INTERESTING: [u8; 16] = [
    0, 1, 0x7f, 0x80, 0xff, b',', b'\n', b'\r', b' ', b'-', b'.', b'e', b'9', 0xfe, 0x08, 0x10,
];

/// A few random edits of `seed`: bit flips, new or interesting bytes, insertions, deletions,
/// duplicated ranges, truncation.
pub fn mutate(rng: &mut Rng, seed: &[u8], max_len: usize) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(7) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.byte();
            }
            2 if len > 0 => {
                let i = rng.below(len);
                v[i] = INTERESTING[rng.below(INTERESTING.len())];
            }
            3 => {
                let i = rng.below(len + 1);
                for _ in 0..1 + rng.below(4) {
                    v.insert(i, rng.byte());
                }
            }
            4 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(8));
                v.drain(i..i + n);
            }
            5 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(16));
                let piece = v[i..i + n].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, piece);
            }
            _ if len > 0 => v.truncate(rng.below(len)),
            _ => v.push(rng.byte()),
        }
    }
    v.truncate(max_len);
    v
}

/// How one target is driven.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Its name under fuzz/corpus and fuzz/regressions.
    pub name: &'static str,
    /// The fuzz/ directory.
    pub fuzz_dir: PathBuf,
    /// Valid inputs to start from (and to mutate).
    pub seeds: Vec<Vec<u8>>,
    /// Generated inputs (before `FUZZ_SMOKE_SCALE`).
    pub generated: usize,
    /// Longest generated input.
    pub max_len: usize,
    /// Generator seed.
    pub seed: u64,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub regressions: usize,
    pub corpus: usize,
    pub generated: usize,
    pub elapsed: Duration,
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Where the input being run came from, and its bytes, for the report of a failure.
type Current = Arc<Mutex<(String, Vec<u8>)>>;

fn report(plan: &Plan, what: &str, input: &[u8], why: &str) -> String {
    let file = std::env::temp_dir().join(format!(
        "fuzz-{}-{:016x}",
        plan.name,
        input
            .iter()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b))
                .wrapping_mul(0x100_0000_01b3))
    ));
    let saved = std::fs::write(&file, input).is_ok();
    let mut m = format!(
        "fuzz target {} {why} on {what} ({} bytes): {}\n",
        plan.name,
        input.len(),
        hex(input)
    );
    if saved && !what.starts_with("regression") {
        m.push_str(&format!(
            "  input saved as {f}\n  to keep it as a regression test:\n    \
             mkdir -p {d} && cp {f} {d}/\n",
            f = file.display(),
            d = plan.fuzz_dir.join("regressions").join(plan.name).display()
        ));
    }
    m
}

/// Runs `run` on everything the plan names; panics with a report on the first failure or
/// hang.
pub fn drive(mut plan: Plan, run: fn(&[u8])) -> Summary {
    if let Ok(d) = plan.fuzz_dir.canonicalize() {
        plan.fuzz_dir = d;
    }
    if std::env::var_os("FUZZ_SMOKE_WRITE_SEEDS").is_some() {
        let dir = plan.fuzz_dir.join("corpus").join(plan.name);
        std::fs::create_dir_all(&dir).expect("create the corpus directory");
        for (i, s) in plan.seeds.iter().enumerate() {
            std::fs::write(dir.join(format!("seed-{i:02}")), s).expect("write a seed");
        }
    }
    let scale: usize = std::env::var("FUZZ_SMOKE_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let progress = Arc::new(AtomicUsize::new(0));
    let current: Current = Arc::new(Mutex::new((String::new(), Vec::new())));
    let (done_tx, done_rx) = mpsc::channel();
    let worker = {
        let (plan, progress, current) = (plan.clone(), progress.clone(), current.clone());
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let mut sum = Summary::default();
            let one = |what: String, input: &[u8]| {
                if let Ok(mut c) = current.lock() {
                    *c = (what.clone(), input.to_vec());
                }
                if catch_unwind(AssertUnwindSafe(|| run(input))).is_err() {
                    panic!("{}", report(&plan, &what, input, "panicked"));
                }
                progress.fetch_add(1, Ordering::Relaxed);
            };
            for f in files(&plan.fuzz_dir.join("regressions").join(plan.name)) {
                let input = std::fs::read(&f).expect("read a regression input");
                one(format!("regression {}", f.display()), &input);
                sum.regressions += 1;
            }
            let corpus = files(&plan.fuzz_dir.join("corpus").join(plan.name));
            let c0 = Instant::now();
            for f in &corpus {
                if c0.elapsed() > CORPUS_BUDGET {
                    break;
                }
                if let Ok(input) = std::fs::read(f) {
                    one(format!("corpus file {}", f.display()), &input);
                    sum.corpus += 1;
                }
            }
            for (i, s) in plan.seeds.iter().enumerate() {
                one(format!("seed {i}"), s);
            }
            let mut rng = Rng::new(plan.seed);
            for i in 0..plan.generated * scale {
                let input = if plan.seeds.is_empty() || rng.below(4) == 0 {
                    let n = rng.below(plan.max_len + 1);
                    (0..n).map(|_| rng.byte()).collect()
                } else {
                    let mut v = plan.seeds[rng.below(plan.seeds.len())].clone();
                    // Mutations of mutations reach further from the seed.
                    for _ in 0..1 + rng.below(3) {
                        v = mutate(&mut rng, &v, plan.max_len);
                    }
                    v
                };
                one(
                    format!("generated input {i} (seed {:#x})", plan.seed),
                    &input,
                );
                sum.generated += 1;
            }
            sum.elapsed = t0.elapsed();
            let _ = done_tx.send(());
            sum
        })
    };
    let mut seen = 0;
    let mut last = Instant::now();
    loop {
        match done_rx.recv_timeout(Duration::from_millis(200)) {
            Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        let now = progress.load(Ordering::Relaxed);
        if now != seen {
            (seen, last) = (now, Instant::now());
        } else if last.elapsed() > HANG {
            // The worker is left spinning; the test process ends with the failed test.
            let (what, input) = current.lock().map(|c| c.clone()).unwrap_or_default();
            panic!(
                "{}",
                report(
                    &plan,
                    &what,
                    &input,
                    &format!("did not finish within {} s", HANG.as_secs())
                )
            );
        }
    }
    let sum = match worker.join() {
        Ok(s) => s,
        Err(e) => std::panic::resume_unwind(e),
    };
    eprintln!(
        "fuzz target {}: {} regression, {} corpus, {} seed and {} generated inputs in {:.2} s",
        plan.name,
        sum.regressions,
        sum.corpus,
        plan.seeds.len(),
        sum.generated,
        sum.elapsed.as_secs_f64()
    );
    sum
}
