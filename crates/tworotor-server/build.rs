//! Compiles proto/tworotor/v1/*.proto (at the repository's top level) with protox (pure Rust,
//! no system protoc) through tonic-prost-build, and writes the descriptor set that server
//! reflection and the MCAP recording's schema use, and `methods.rs`: every RPC of the protos
//! (path and streaming kinds), which the role table is checked against.

use prost::Message;
use std::fmt::Write as _;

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
    let mut methods = String::from("&[\n");
    for f in &fds.file {
        for s in &f.service {
            for m in &s.method {
                let _ = writeln!(
                    methods,
                    "    ProtoMethod {{ path: \"/{}.{}/{}\", client_streaming: {}, server_streaming: {} }},",
                    f.package(),
                    s.name(),
                    m.name(),
                    m.client_streaming(),
                    m.server_streaming()
                );
            }
        }
    }
    methods.push(']');
    if let Err(e) = std::fs::write(out.join("methods.rs"), methods) {
        panic!("writing methods.rs: {e}");
    }
    // Serialize on every message: the audit trail records a request's fields as JSON.
    if let Err(e) = tonic_prost_build::configure()
        .type_attribute(".tworotor.v1", "#[derive(serde::Serialize)]")
        .compile_fds(fds)
    {
        panic!("tonic-prost-build failed: {e}");
    }
}
