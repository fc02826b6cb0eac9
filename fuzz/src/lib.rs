//! The fuzz targets' logic, one module per target, each with `pub fn run(data: &[u8])` (must
//! never panic) and `pub fn seeds()` (valid inputs to start from). The cargo-fuzz binaries in
//! fuzz_targets/ call `run`; the stable drivers (tests/fuzz_smoke.rs, fmu/tests/fuzz_calls.rs)
//! include the same files with `#[path]`, together with harness.rs, which is not part of this
//! library.

pub mod bytes;
pub mod csv;
pub mod fmi_seq;
pub mod proto;
pub mod wire;
