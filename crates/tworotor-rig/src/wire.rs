//! The host–MCU wire protocol, re-exported from the `no_std` crate `tworotor-wire`
//! (crates/tworotor-wire) that the host, the firmware emulator, the fuzz targets and the firmware
//! share, so that `crate::wire` stays the host's name for it.

pub use tworotor_wire::*;
