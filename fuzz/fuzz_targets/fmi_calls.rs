//! cargo-fuzz target `fmi_calls`: random call sequences through the FMU's FMI 2.0 C ABI.
//! The logic is `tworotor_fuzz::fmi_seq::run` (src/fmi_seq.rs), run on stable by `cargo test` too.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tworotor_fuzz::fmi_seq::run(data));
