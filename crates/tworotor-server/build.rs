//! Compiles proto/tworotor/v1/*.proto (at the repository's top level) with protox (pure Rust,
//! no system protoc) through tonic-prost-build, and writes the descriptor set that server
//! reflection and the MCAP recording's schema use.

use prost::Message;

fn main() {
    println!("cargo:rerun-if-changed=../../proto");
    let files = [
        "common",
        "session",
        "attitude",
        "estimator",
        "controller",
        "motors",
        "telemetry",
    ]
    .map(|f| format!("../../proto/tworotor/v1/{f}.proto"));
    let fds = match protox::compile(&files, ["../../proto"]) {
        Ok(f) => f,
        Err(e) => panic!("proto compilation failed: {e}"),
    };
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()));
    if let Err(e) = std::fs::write(out.join("tworotor_descriptor.bin"), fds.encode_to_vec()) {
        panic!("writing the descriptor set: {e}");
    }
    if let Err(e) = tonic_prost_build::configure().compile_fds(fds) {
        panic!("tonic-prost-build failed: {e}");
    }
}
