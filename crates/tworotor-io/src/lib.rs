//! The I/O layer: files in and out, and the threads the core's parallel work runs on. Only this
//! layer and `cli` touch the file system.

pub mod csv;
pub mod flight;
pub mod rig_model;
pub mod threads;
pub mod thrust;
