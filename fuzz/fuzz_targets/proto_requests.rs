//! cargo-fuzz target `proto_requests`: prost decoding and validation of the gRPC requests.
//! The logic is `tworotor_fuzz::proto::run` (src/proto.rs), which `cargo test` runs on stable too.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tworotor_fuzz::proto::run(data));
