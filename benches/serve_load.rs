//! `tworotor serve` under load, the figures of BENCHMARKS.md's "Service under load" section: the
//! load generator of `tests/load_gen` (ghz's GetStatus and EmergencyStop runs, 64 telemetry
//! streams and 16 GetStatus pollers) against a `tworotor serve` process at the paper's Ts and
//! time scale 1, beside the idle baseline measured in the same run. Run:
//! `cargo bench --bench serve_load` (with BENCH_MD=FILE, the tables are written there too).
//! Its bounded smoke version is `tests/server/serve_load.rs`, in the test command.

#[path = "../tests/load_gen/mod.rs"]
mod load_gen;

use load_gen::Plan;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn main() {
    // A long lease: a heartbeat starved of CPU by the load generator is the client's problem.
    let mut child = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--lease-timeout-ms",
            "3000",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn serve");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a line").expect("utf8");
    let addr = first
        .split("listening on ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .expect("address")
        .to_string();
    std::thread::spawn(move || for _ in lines {});
    let plan = Plan {
        // 14 s of rig time per phase.
        steps: vec![(0.0, 2.0), (10.0, 4.0), (-10.0, 4.0), (0.0, 4.0)],
        streams: 64,
        pollers: 16,
        status_calls: 20_000,
        status_concurrency: 50,
        estop_calls: 2_000,
        estop_concurrency: 10,
        fresh_estops: 60,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let phases = rt.block_on(load_gen::run(
        &format!("http://{addr}"),
        Some(child.id()),
        &plan,
    ));
    let _ = child.kill();
    let _ = child.wait();
    let md = format!(
        "Command: `cargo bench --bench serve_load` (a `tworotor serve` process on 127.0.0.1, Ts 24.3 ms, time scale 1, the bench as its clients on the same 2 cores; every phase flies the same 14 s sequence 0, 10, -10, 0 deg and ends with {} e-stops, each from a fresh connection; the ghz phase starts its e-stops half-way through its GetStatus calls, and the first one cuts the sequence).\n\n{}",
        plan.fresh_estops,
        load_gen::markdown(&phases)
    );
    println!("{md}");
    for p in &phases {
        println!(
            "{}: {} errors, sequence {:?}, latched {:?} (+{} later)",
            p.name,
            p.errors(),
            p.sequence,
            p.after.latched_cause,
            p.after.later_estops
        );
    }
    if let Ok(path) = std::env::var("BENCH_MD") {
        std::fs::write(&path, md).expect("write BENCH_MD");
    }
}
