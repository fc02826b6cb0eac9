//! cargo-fuzz target `wire_decoder`: the host–MCU wire protocol's deframer and decoder.
//! The logic is `tworotor_fuzz::wire::run` (src/wire.rs), which `cargo test` runs on stable too.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tworotor_fuzz::wire::run(data));
