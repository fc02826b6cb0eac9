//! The loop's vocabulary: the commands handlers send it, their replies and refusals, and what
//! runs report back (sequence progress, thrust-test points, calibrations).

use super::LoopSample;
use std::time::Duration;
use tokio::sync::oneshot;
use tworotor_core::controller::ControllerConfig;
use tworotor_core::estimator::FilterConfig;
use tworotor_core::metrics::StepMetrics;

/// The rig's safety state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Safety {
    /// Motors safe, closed loop off.
    #[default]
    Disarmed,
    /// Closed loop on.
    Armed,
    /// Direct PWM.
    MotorTest,
    /// Emergency stop latched.
    EStop,
}

impl Safety {
    /// Whether the loop drives the motors in this state.
    pub fn driving(self) -> bool {
        matches!(self, Safety::Armed | Safety::MotorTest)
    }
}

/// Which motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorId {
    /// Right (u_R).
    Right,
    /// Left (u_L).
    Left,
}

impl MotorId {
    pub(super) fn index(self) -> usize {
        match self {
            MotorId::Right => 0,
            MotorId::Left => 1,
        }
    }
}

/// A refused or failed command. Every `Precondition` is a rule of `rules.rs` (`tests/tidy.rs`
/// checks that no other file builds one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// A safety rule refused it.
    #[error("{0}")]
    Precondition(String),
    /// It ran and failed (a calibration that could not be fitted).
    #[error("{0}")]
    Failed(String),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Unavailable(String),
}

/// Where the loop answers a command.
pub type Reply<T> = oneshot::Sender<Result<T, LoopError>>;

/// Progress of a running sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub step: u32,
    pub sample: LoopSample,
    pub summary: Option<StepMetrics>,
    pub done: bool,
    /// The sequence was cut short, and why (it then ends with no `done` message).
    pub cut: Option<Cut>,
}

/// Why a running sequence (or thrust test) ended before its end; each kind ends the stream
/// with its own status code.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Cut {
    /// Something else stopped it: an emergency stop, a safety rule, a disarm, a lost or taken
    /// lease. The text names the cause.
    Aborted(String),
    /// Its own client cancelled it.
    Cancelled(String),
    /// The server is shutting down.
    Unavailable(String),
}

/// A sample of a thrust test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustPoint {
    pub t: f64,
    pub pwm: [f64; 2],
    pub theta: f64,
    pub y_g: f64,
    pub done: bool,
}

/// The outcome of a standstill calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibrated {
    pub frames: u32,
    pub old: tworotor_rig::calib::Calibration,
    pub new: tworotor_rig::calib::Calibration,
}

/// Commands to the loop.
#[derive(Debug)]
pub enum Cmd {
    Arm(Reply<()>),
    /// A disarm; the text says who asked (told to a running sequence).
    Disarm(String, Reply<()>),
    EStop(String, Reply<()>),
    ClearEStop(Reply<()>),
    /// A new reference; the handler has answered already (checked with the same rule,
    /// [`super::rules::setpoint`]), so there is no reply: one that loses a race is dropped.
    Setpoint {
        deg: f64,
        ttl: Option<Duration>,
    },
    Sequence {
        steps: Vec<(f64, f64)>,
        every: u32,
        progress: tokio::sync::mpsc::UnboundedSender<Progress>,
        reply: Reply<()>,
    },
    /// Ends a running sequence for the reason given (a cancel, a lease taken over).
    CancelSequence(Cut),
    SetFilter(FilterConfig, Reply<FilterConfig>),
    SetController(ControllerConfig, Reply<ControllerConfig>),
    EnterTest(Reply<()>),
    ExitTest(Reply<()>),
    SetPwm {
        motor: MotorId,
        pwm: f64,
        ttl: Duration,
        reply: Reply<()>,
    },
    ThrustTest {
        motor: MotorId,
        base: f64,
        step: f64,
        duration: f64,
        out: tokio::sync::mpsc::UnboundedSender<ThrustPoint>,
        reply: Reply<()>,
    },
    /// Standstill calibration over this many periods.
    Calibrate(u32, Reply<Calibrated>),
    /// Stop with the motors safe; `None` when every handle to the loop is gone.
    Shutdown(Option<Reply<()>>),
}
