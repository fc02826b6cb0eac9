//! The fuzz targets that need only this crate (wire protocol, CSV readers, gRPC requests), run
//! on stable as part of `cargo test`: every regression input in fuzz/regressions/<target>/,
//! the corpus in fuzz/corpus/<target>/ if there is one, the targets' seeds, and a fixed number
//! of generated inputs (mutated seeds and random bytes from a seeded generator). The target
//! logic is the cargo-fuzz targets' own (fuzz/src/); `scripts/fuzz.sh` runs them under
//! libFuzzer. The FMU's target runs in fmu/tests/fuzz_calls.rs.

#[path = "../fuzz/src/bytes.rs"]
mod bytes;
#[path = "../fuzz/src/csv.rs"]
mod csv;
#[path = "../fuzz/src/harness.rs"]
mod harness;
#[path = "../fuzz/src/proto.rs"]
mod proto;
#[path = "../fuzz/src/wire.rs"]
mod wire;

use harness::{Plan, drive};
use std::path::PathBuf;

fn plan(name: &'static str, seeds: Vec<Vec<u8>>, generated: usize, max_len: usize) -> Plan {
    Plan {
        name,
        fuzz_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz"),
        seeds,
        generated,
        max_len,
        seed: 0x7e57_0001,
    }
}

#[test]
fn wire_decoder() {
    drive(plan("wire_decoder", wire::seeds(), 20_000, 300), wire::run);
}

#[test]
fn csv_reader() {
    drive(plan("csv_reader", csv::seeds(), 5_000, 3_000), csv::run);
}

#[test]
fn proto_requests() {
    let seeds = proto::seeds();
    // About 5000 decodes of each of the 16 message types: every input is tried as each.
    drive(plan("proto_requests", seeds, 5_000, 200), proto::run);
}
