//! The paper's numbers, written once (Suh, Choi, Ro and Kang, "Attitude Control of Two Rotor
//! 1 DOF Aerial Vehicle", 2005): Table 2, the sample period, the sensor noise variances and the
//! step sequence of Fig. 13.
//!
//! `no_std` and without dependencies, so that the core (`RigParams`, `Scenario`), the FMUs'
//! start values, the rig and the firmware's on-chip plant all read these same constants, and
//! the server serves the same sequence to its clients (`Attitude.GetPaperSteps`).

#![no_std]
#![forbid(unsafe_code)]

/// The model parameters of eq. (4), G(s) = 2 l b / (J s^3 + a s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table2 {
    /// Motor model coefficient a.
    pub a: f64,
    /// Motor model coefficient b.
    pub b: f64,
    /// Rotor-to-pivot distance l (m).
    pub l: f64,
    /// Bar moment of inertia J (kg m^2).
    pub j: f64,
}

/// Table 2 of the paper.
pub const TABLE2: Table2 = Table2 {
    a: 0.3129,
    b: 10.0,
    l: 0.25,
    j: 0.0219,
};

/// The controller period Ts = 24.3 ms (s).
pub const TS: f64 = 0.0243;

/// The accelerometer inclination's noise variance R_a (deg^2), as the paper measured it.
pub const R_A: f64 = 3.42;

/// The gyro's noise variance R_g ((deg/s)^2), as the paper measured it.
pub const R_G: f64 = 1.22;

/// The step sequence of Fig. 13: (theta_ref in deg, hold in s), 0, -15, 0, 15, 0 deg for 10 s
/// each.
pub const STEPS: [(f64, f64); 5] = [
    (0.0, 10.0),
    (-15.0, 10.0),
    (0.0, 10.0),
    (15.0, 10.0),
    (0.0, 10.0),
];
