//! The one server integration-test binary (`cargo test --test server`): one module per concern,
//! all on the shared helpers of `support` (server start, connect, lease, heartbeat, stream reads).

mod audit;
mod envelope;
mod faults;
mod firmware_qemu;
mod flood;
mod fmu_rig;
mod load;
mod loop_limits;
mod roles;
mod rpc;
mod security;
mod serial;
mod smoke;
mod support;
mod telemetry;
mod users;
