//! The rig's device drivers behind embedded-hal 1.0 traits, `no_std` and board-independent, so
//! they are unit-tested on the host against the datasheets: the MPU-6050 over I2C (`mpu6050`), the
//! ESC servo pulses and the RP2040 PWM slice settings (`esc`), the quadrature encoder decoder
//! (`encoder`) and the RP2040 PIO program that feeds it (`quadrature_pio`), the status LED patterns (`led`), and a real rig as the firmware core's
//! `Hardware` (`board`). firmware/rp2040 puts them on the Raspberry Pi Pico.
#![no_std]

pub mod board;
pub mod encoder;
pub mod esc;
pub mod led;
pub mod mpu6050;
pub mod quadrature_pio;

pub use board::{Axes, Axis, Monotonic, RigBoard, SignedAxis};
pub use encoder::{EncoderCounter, Quadrature};
pub use esc::{Esc, EscConfig, PwmSlice};
pub use led::LedState;
pub use mpu6050::Mpu6050;
