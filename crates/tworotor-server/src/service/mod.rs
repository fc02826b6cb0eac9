//! The six gRPC services, one file each, all implemented on [`super::Api`]. Streams use
//! spawn + channel + `ReceiverStream`: a task per stream forwards what the loop reports, so
//! that a slow client holds up only its own task.

mod attitude;
mod controller;
mod estimator;
mod motors;
mod session;
mod telemetry;
