//! The one server integration-test binary (`cargo test --test server`): one module per concern,
//! all on the shared helpers of `support` (server start, connect, lease, heartbeat, stream reads).

mod audit;
mod envelope;
mod faults;
mod firmware_qemu;
mod flood;
mod fmu_rig;
mod load;
#[path = "../load_gen/mod.rs"]
mod load_gen;
mod loop_limits;
mod reflection;
mod roles;
mod rpc;
mod security;
mod serial;
mod serve_load;
mod smoke;
mod stability;
mod support;
mod telemetry;
mod users;
