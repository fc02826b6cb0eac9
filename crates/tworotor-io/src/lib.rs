//! The I/O layer: files in and out. Only this layer and `cli` touch the file system.

pub mod csv;
pub mod flight;
pub mod rig_model;
pub mod thrust;
