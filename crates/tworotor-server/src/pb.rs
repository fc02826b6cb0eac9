//! The generated protobuf and gRPC code. Architecture Invariant: only `server` (and the CLI's
//! `log export`) sees these types; the core never does.
#![allow(clippy::all, missing_docs, missing_debug_implementations)]

tonic::include_proto!("tworotor.v1");

/// The encoded FileDescriptorSet of proto/tworotor/v1, for reflection and MCAP schemas.
pub const DESCRIPTOR: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tworotor_descriptor.bin"));
