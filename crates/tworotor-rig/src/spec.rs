//! Which rig to drive, and [`open`], which builds it (`tworotor serve --rig ...`).

use super::calib::Calibration;
use super::link_endpoint::Endpoint;
use super::serial::{SerialConfig, SerialRig};
use super::{FmuMapping, FmuRig, Rig, SimRig};
use std::path::PathBuf;
use std::time::Duration;
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;

/// How long `serve` waits for a serial rig's first handshake before it starts anyway.
const FIRST_HANDSHAKE_WAIT: Duration = Duration::from_secs(2);

/// Which rig to drive.
#[derive(Debug, Clone)]
pub enum RigSpec {
    /// The built-in simulated rig.
    Sim,
    /// The built-in simulated rig flying a rig model (`serve --model`) instead of [`SIM_RIG`].
    SimModel {
        /// The plant.
        rig: RigParams,
        /// The sensors (the model's gyro bias on the paper's noise).
        sensors: SensorParams,
    },
    /// A plant FMU with inputs u_R, u_L and outputs y_a, y_g, theta (or a mapping).
    Fmu(PathBuf, FmuMapping),
    /// The hardware over its serial link (docs/hardware-protocol.md): a serial device or a TCP
    /// endpoint, with a calibration file (None: the nominal calibration, and `Calibrate` cannot
    /// write back).
    Serial {
        device: Endpoint,
        calibration: Option<PathBuf>,
        link: SerialConfig,
    },
}

impl RigSpec {
    /// The calibration file a serial rig was opened with, which `Calibrate` may write back.
    pub fn calibration_file(&self) -> Option<&PathBuf> {
        match self {
            RigSpec::Serial { calibration, .. } => calibration.as_ref(),
            _ => None,
        }
    }
}

/// The server's simulated rig: the paper's plant with light viscous friction (0.3 /s), so that a
/// disarmed bar comes to rest as a real one does instead of coasting for ever.
pub const SIM_RIG: RigParams = RigParams {
    viscous: 0.3,
    ..RigParams::PAPER
};

/// Opens the rig `spec` names for control period `ts` (`seed`: the simulated sensors' noise).
/// The error names the rig and what failed.
pub fn open(spec: &RigSpec, ts: f64, seed: u64) -> Result<Box<dyn Rig>, String> {
    Ok(match spec {
        RigSpec::Sim => Box::new(
            SimRig::new(SIM_RIG, SensorParams::default(), ts, seed).map_err(|e| e.to_string())?,
        ),
        RigSpec::SimModel { rig, sensors } => {
            Box::new(SimRig::new(*rig, *sensors, ts, seed).map_err(|e| e.to_string())?)
        }
        RigSpec::Fmu(path, map) => {
            let p = RigParams::default();
            Box::new(
                FmuRig::new(path, map, ts, p.u_nom, (p.pwm_min, p.pwm_max))
                    .map_err(|e| e.to_string())?,
            )
        }
        RigSpec::Serial {
            device,
            calibration,
            link,
        } => {
            let cal = match calibration {
                Some(p) => Calibration::load(p).map_err(|e| e.to_string())?,
                None => {
                    tracing::warn!(
                        "serial rig without --calibration: using the nominal calibration"
                    );
                    Calibration::default()
                }
            };
            let link = SerialConfig { ts, ..*link };
            // The link keeps retrying in the background: the server starts even if the rig is
            // not connected yet (status says why), and arming waits for a healthy link.
            let rig = SerialRig::open(device, cal, link, FIRST_HANDSHAKE_WAIT)
                .map_err(|e| e.to_string())?;
            let st = rig.stats();
            if !st.connected {
                // Say so at once, naming the device and why: a server that only retries in
                // silence looks healthy to an operator who mistyped the device.
                tracing::warn!(
                    "serial rig {}: no link after {} s ({}); retrying every {} ms, and Arm is refused until the link is up",
                    device,
                    FIRST_HANDSHAKE_WAIT.as_secs(),
                    if st.down_cause.is_empty() {
                        "no answer to Hello"
                    } else {
                        &st.down_cause
                    },
                    crate::serial::RECONNECT_EVERY.as_millis()
                );
            }
            Box::new(rig)
        }
    })
}
