//! tworotor: attitude estimation and control of the two-rotor 1-DOF rig of Suh et al. (2005).
//!
//! `core` is the pure model (no I/O, no clock, no `unsafe`); `io` reads and writes files;
//! `cli` is the `tworotor` command line. See ARCHITECTURE.md for the code map.

#[cfg(feature = "cli")]
pub mod cli;
pub mod core;
#[cfg(feature = "cli")]
pub mod fmi;
#[cfg(feature = "cli")]
pub mod io;
#[cfg(feature = "cli")]
pub mod report;
#[cfg(feature = "cli")]
pub mod rig;
#[cfg(feature = "cli")]
pub mod server;
