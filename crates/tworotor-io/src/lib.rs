//! The I/O layer: files in and out. Only this layer and `cli` touch the file system.

pub mod csv;
pub mod thrust;
