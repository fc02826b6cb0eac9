//! The `fmi_calls` fuzz target run on stable as part of `cargo test -p tworotor-fmu --features
//! fmi2`: random call sequences through the FMI 2.0 C ABI (fuzz/src/fmi_seq.rs, the cargo-fuzz
//! target's own logic), on the regression inputs in fuzz/regressions/fmi_calls/, the corpus if
//! there is one, the seeds, and a fixed number of generated sequences.
#![cfg(feature = "fmi2")]

#[path = "../../fuzz/src/bytes.rs"]
mod bytes;
#[path = "../../fuzz/src/fmi_seq.rs"]
mod fmi_seq;
#[path = "../../fuzz/src/harness.rs"]
mod harness;

use std::path::PathBuf;

#[test]
fn fmi_calls() {
    harness::drive(
        harness::Plan {
            name: "fmi_calls",
            fuzz_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz"),
            seeds: fmi_seq::seeds(),
            generated: 3_000,
            max_len: 600,
            seed: 0x7e57_0002,
        },
        fmi_seq::run,
    );
}
