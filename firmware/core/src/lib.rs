//! The tworotor rig firmware's core, `no_std` and board-independent: the link state machine of
//! docs/hardware-protocol.md (`link`), the hardware it drives behind a trait (`hw`), and a plant
//! simulated on the MCU for boards without a rig (`sim`). The boards (firmware/qemu,
//! firmware/rp2040) and the host's firmware emulator (crates/tworotor-rig/src/emulator.rs) run this same code.
#![no_std]

pub mod hw;
pub mod link;
pub mod sim;

pub use hw::{Hardware, LinkEvent, Outgoing, RawSample};
pub use link::{ARM_WATCHDOG_US, Counters, DEFAULT_MAX_WATCHDOG_MS, Link, LinkConfig};
pub use tworotor_wire as wire;
