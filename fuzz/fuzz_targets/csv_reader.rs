//! cargo-fuzz target `csv_reader`: the sensor-log and thrust-test CSV readers.
//! The logic is `tworotor_fuzz::csv::run` (src/csv.rs), which `cargo test` runs on stable too.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tworotor_fuzz::csv::run(data));
