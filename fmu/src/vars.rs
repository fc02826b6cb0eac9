//! The one variable table of each model, and everything generated from it: the
//! modelDescription.xml of FMI 2.0 and FMI 3.0, the GUID / instantiation token derived from
//! that XML, and the HTML documentation.

use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use tworotor_core::paper;

/// Which model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Kind {
    /// Estimator plus controller.
    Controller,
    /// The rig.
    Plant,
}

impl Kind {
    /// Both models.
    pub const ALL: [Kind; 2] = [Kind::Controller, Kind::Plant];

    /// The modelIdentifier (and model name).
    pub fn id(self) -> &'static str {
        match self {
            Kind::Controller => "TwoRotorController",
            Kind::Plant => "TwoRotorPlant",
        }
    }

    /// The variable table.
    pub fn vars(self) -> &'static [Var] {
        match self {
            Kind::Controller => CONTROLLER,
            Kind::Plant => PLANT,
        }
    }

    /// The table index of a value reference, in constant time (the lookup is on every get and
    /// set of every step).
    pub fn index_of(self, vr: u32) -> Option<usize> {
        let t = match self {
            Kind::Controller => &CONTROLLER_BY_VR,
            Kind::Plant => &PLANT_BY_VR,
        };
        match t.get(vr as usize) {
            Some(&i) if i != NO_VAR => Some(usize::from(i)),
            _ => None,
        }
    }

    fn description(self) -> &'static str {
        match self {
            Kind::Controller => {
                "Attitude estimator and PID controller of the two-rotor 1-DOF rig (Suh et al. 2005), sampled at its own period Ts"
            }
            Kind::Plant => {
                "Two-rotor 1-DOF rig: per-motor thrust lags and bar inertia, eq. (4) of Suh et al. (2005), with accelerometer and gyro"
            }
        }
    }
}

/// FMI version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fmi {
    /// FMI 2.0.
    V2,
    /// FMI 3.0.
    V3,
}

/// Value type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// fmi2Real / fmi3Float64.
    Real,
    /// fmi2Integer / fmi3Int32.
    Integer,
    /// fmi2Boolean / fmi3Boolean.
    Boolean,
}

impl Ty {
    /// The standard's name of the type in messages: FMI 3 says Float64 and Int32.
    pub fn name(self, fmi: Fmi) -> &'static str {
        match (self, fmi) {
            (Ty::Real, Fmi::V2) => "Real",
            (Ty::Real, Fmi::V3) => "Float64",
            (Ty::Integer, Fmi::V2) => "Integer",
            (Ty::Integer, Fmi::V3) => "Int32",
            (Ty::Boolean, _) => "Boolean",
        }
    }
}

/// The standard this build exports (the `fmi3` feature, else FMI 2), for messages.
pub const BUILT_FMI: Fmi = if cfg!(feature = "fmi3") {
    Fmi::V3
} else {
    Fmi::V2
};

/// Causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Simulation time.
    Independent,
    /// Set by the environment.
    Input,
    /// Computed.
    Output,
    /// Set before initialization.
    Parameter,
}

/// Variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Fixed after initialization.
    Fixed,
    /// May change between steps.
    Tunable,
    /// Changes only at sample instants.
    Discrete,
    /// Changes continuously.
    Continuous,
}

/// One variable.
#[derive(Debug, Clone, Copy)]
pub struct Var {
    /// Value reference.
    pub vr: u32,
    /// Name, as the CLI and the core name it.
    pub name: &'static str,
    /// Type.
    pub ty: Ty,
    /// Causality.
    pub causality: Causality,
    /// Variability.
    pub variability: Variability,
    /// Start value (inputs and parameters).
    pub start: Option<f64>,
    /// Inclusive bounds checked when the value is set.
    pub min: Option<f64>,
    /// Inclusive upper bound.
    pub max: Option<f64>,
    /// Unit.
    pub unit: Option<&'static str>,
    /// Description.
    pub desc: &'static str,
}

#[allow(clippy::too_many_arguments)]
const fn v(
    vr: u32,
    name: &'static str,
    ty: Ty,
    causality: Causality,
    variability: Variability,
    start: Option<f64>,
    unit: Option<&'static str>,
    desc: &'static str,
) -> Var {
    Var {
        vr,
        name,
        ty,
        causality,
        variability,
        start,
        min: None,
        max: None,
        unit,
        desc,
    }
}

const fn bounded(mut x: Var, min: f64, max: f64) -> Var {
    x.min = Some(min);
    x.max = Some(max);
    x
}

use Causality::*;
use Ty::*;
use Variability::*;

/// Value reference of the independent variable `time` in both models.
pub const VR_TIME: u32 = 0;

/// TwoRotorController's variables.
/// Value references are below this (checked when the tables are built, at compile time).
const VR_SLOTS: usize = 256;
const NO_VAR: u8 = u8::MAX;

/// vr -> index in `vars`, built at compile time; fails the build on a duplicate or too large vr.
const fn by_vr(vars: &[Var]) -> [u8; VR_SLOTS] {
    let mut t = [NO_VAR; VR_SLOTS];
    let mut i = 0;
    while i < vars.len() {
        let vr = vars[i].vr as usize;
        assert!(
            vr < VR_SLOTS && i < NO_VAR as usize,
            "value reference out of table range"
        );
        assert!(t[vr] == NO_VAR, "duplicate value reference");
        t[vr] = i as u8;
        i += 1;
    }
    t
}

static CONTROLLER_BY_VR: [u8; VR_SLOTS] = by_vr(CONTROLLER);
static PLANT_BY_VR: [u8; VR_SLOTS] = by_vr(PLANT);

pub const CONTROLLER: &[Var] = &[
    v(
        0,
        "time",
        Real,
        Independent,
        Continuous,
        None,
        Some("s"),
        "Simulation time",
    ),
    v(
        1,
        "theta_ref",
        Real,
        Input,
        Continuous,
        Some(0.0),
        Some("deg"),
        "Attitude reference",
    ),
    v(
        2,
        "y_a",
        Real,
        Input,
        Continuous,
        Some(0.0),
        Some("deg"),
        "Accelerometer inclination asin(a/g)",
    ),
    v(
        3,
        "y_g",
        Real,
        Input,
        Continuous,
        Some(0.0),
        Some("deg/s"),
        "Rate gyro output",
    ),
    v(
        10,
        "u",
        Real,
        Output,
        Discrete,
        None,
        Some("pwm"),
        "Differential command u = (u_R - u_L)/2",
    ),
    v(
        11,
        "u_R",
        Real,
        Output,
        Discrete,
        None,
        Some("pwm"),
        "Right motor PWM u_nom + u",
    ),
    v(
        12,
        "u_L",
        Real,
        Output,
        Discrete,
        None,
        Some("pwm"),
        "Left motor PWM u_nom - u",
    ),
    v(
        13,
        "theta_hat",
        Real,
        Output,
        Discrete,
        None,
        Some("deg"),
        "Estimated attitude",
    ),
    v(
        14,
        "bias_hat",
        Real,
        Output,
        Discrete,
        None,
        Some("deg/s"),
        "Estimated gyro bias (bias Kalman filter; 0 otherwise)",
    ),
    bounded(
        v(
            100,
            "filter",
            Integer,
            Parameter,
            Tunable,
            Some(0.0),
            None,
            "Estimator: 0 complementary, 1 Kalman, 2 indirect Kalman, 3 bias Kalman (switched bumplessly)",
        ),
        0.0,
        3.0,
    ),
    bounded(
        v(
            101,
            "a_c",
            Real,
            Parameter,
            Tunable,
            Some(5.3),
            Some("rad/s"),
            "Complementary filter corner a_c",
        ),
        0.0,
        1e4,
    ),
    bounded(
        v(
            102,
            "kf_q",
            Real,
            Parameter,
            Tunable,
            Some(50000.0),
            None,
            "Kalman filter process noise Q ((deg/s^2)^2 s)",
        ),
        0.0,
        1e12,
    ),
    bounded(
        v(
            103,
            "r_a",
            Real,
            Parameter,
            Tunable,
            Some(paper::R_A),
            Some("deg2"),
            "Accelerometer noise variance R_a",
        ),
        0.0,
        1e9,
    ),
    bounded(
        v(
            104,
            "r_g",
            Real,
            Parameter,
            Tunable,
            Some(paper::R_G),
            None,
            "Gyro noise variance R_g ((deg/s)^2)",
        ),
        0.0,
        1e9,
    ),
    bounded(
        v(
            105,
            "q_bias",
            Real,
            Parameter,
            Tunable,
            Some(0.0122),
            None,
            "Bias random-walk intensity of the bias Kalman filter ((deg/s)^2/s)",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            106,
            "kp",
            Real,
            Parameter,
            Tunable,
            Some(0.38),
            None,
            "Proportional gain (PWM/deg)",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            107,
            "ki",
            Real,
            Parameter,
            Tunable,
            Some(0.3),
            None,
            "Integral gain (PWM/(deg s))",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            108,
            "kd",
            Real,
            Parameter,
            Tunable,
            Some(0.86),
            None,
            "Gyro (derivative) gain (PWM/(deg/s))",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            109,
            "structure",
            Integer,
            Parameter,
            Tunable,
            Some(0.0),
            None,
            "Controller structure: 0 paper Fig. 4 (PI-D), 1 I-PD",
        ),
        0.0,
        1.0,
    ),
    v(
        110,
        "u_nom",
        Real,
        Parameter,
        Fixed,
        Some(50.0),
        Some("pwm"),
        "Nominal PWM of both motors",
    ),
    v(
        111,
        "u_min",
        Real,
        Parameter,
        Fixed,
        Some(0.0),
        Some("pwm"),
        "Lowest PWM per motor",
    ),
    v(
        112,
        "u_max",
        Real,
        Parameter,
        Fixed,
        Some(100.0),
        Some("pwm"),
        "Highest PWM per motor",
    ),
    bounded(
        v(
            113,
            "Ts",
            Real,
            Parameter,
            Fixed,
            Some(paper::TS),
            Some("s"),
            "Controller sample period",
        ),
        0.0,
        1.0,
    ),
];

/// TwoRotorPlant's variables.
pub const PLANT: &[Var] = &[
    v(
        0,
        "time",
        Real,
        Independent,
        Continuous,
        None,
        Some("s"),
        "Simulation time",
    ),
    v(
        1,
        "u_R",
        Real,
        Input,
        Continuous,
        Some(50.0),
        Some("pwm"),
        "Right motor PWM",
    ),
    v(
        2,
        "u_L",
        Real,
        Input,
        Continuous,
        Some(50.0),
        Some("pwm"),
        "Left motor PWM",
    ),
    v(
        10,
        "theta",
        Real,
        Output,
        Continuous,
        None,
        Some("deg"),
        "Bar angle (encoder truth, unquantized)",
    ),
    v(
        11,
        "theta_dot",
        Real,
        Output,
        Continuous,
        None,
        Some("deg/s"),
        "Bar rate",
    ),
    v(
        12,
        "y_a",
        Real,
        Output,
        Continuous,
        None,
        Some("deg"),
        "Accelerometer inclination, sampled at each communication point",
    ),
    v(
        13,
        "y_g",
        Real,
        Output,
        Continuous,
        None,
        Some("deg/s"),
        "Gyro output, sampled at each communication point",
    ),
    bounded(
        v(
            100,
            "a",
            Real,
            Parameter,
            Fixed,
            Some(paper::TABLE2.a),
            None,
            "Motor coefficient a (Table 2); motor pole -a/J",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            101,
            "b",
            Real,
            Parameter,
            Fixed,
            Some(paper::TABLE2.b),
            None,
            "Motor coefficient b (Table 2)",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            102,
            "l",
            Real,
            Parameter,
            Fixed,
            Some(paper::TABLE2.l),
            Some("m"),
            "Rotor-to-pivot distance",
        ),
        0.0,
        1e3,
    ),
    bounded(
        v(
            103,
            "J",
            Real,
            Parameter,
            Fixed,
            Some(paper::TABLE2.j),
            Some("kg.m2"),
            "Bar moment of inertia",
        ),
        0.0,
        1e6,
    ),
    v(
        104,
        "u_nom",
        Real,
        Parameter,
        Fixed,
        Some(50.0),
        Some("pwm"),
        "Nominal PWM (centre of the dead band)",
    ),
    v(
        105,
        "noise",
        Boolean,
        Parameter,
        Fixed,
        Some(0.0),
        None,
        "Add sensor noise",
    ),
    bounded(
        v(
            106,
            "r_a",
            Real,
            Parameter,
            Fixed,
            Some(paper::R_A),
            Some("deg2"),
            "Accelerometer noise variance",
        ),
        0.0,
        1e9,
    ),
    bounded(
        v(
            107,
            "r_g",
            Real,
            Parameter,
            Fixed,
            Some(paper::R_G),
            None,
            "Gyro noise variance ((deg/s)^2)",
        ),
        0.0,
        1e9,
    ),
    bounded(
        v(
            108,
            "gyro_bias",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            Some("deg/s"),
            "Constant gyro bias",
        ),
        -1e4,
        1e4,
    ),
    bounded(
        v(
            109,
            "seed",
            Integer,
            Parameter,
            Fixed,
            Some(1.0),
            None,
            "Noise seed",
        ),
        0.0,
        2147483647.0,
    ),
    v(
        110,
        "saturation",
        Boolean,
        Parameter,
        Fixed,
        Some(0.0),
        None,
        "Clamp each motor's PWM to [pwm_min, pwm_max]",
    ),
    v(
        111,
        "pwm_min",
        Real,
        Parameter,
        Fixed,
        Some(0.0),
        Some("pwm"),
        "Lowest PWM a motor accepts",
    ),
    v(
        112,
        "pwm_max",
        Real,
        Parameter,
        Fixed,
        Some(100.0),
        Some("pwm"),
        "Highest PWM a motor accepts",
    ),
    bounded(
        v(
            113,
            "dead_band",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            Some("pwm"),
            "ESC dead band around u_nom",
        ),
        0.0,
        1e3,
    ),
    bounded(
        v(
            114,
            "viscous",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Viscous friction (1/s)",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            115,
            "coulomb",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Coulomb friction (deg/s^2)",
        ),
        0.0,
        1e6,
    ),
    bounded(
        v(
            116,
            "pendulum",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Pendulum term m g d / J (rad/s^2)",
        ),
        -1e6,
        1e6,
    ),
    bounded(
        v(
            117,
            "lever_arm",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            Some("m"),
            "Accelerometer offset from the pivot",
        ),
        -10.0,
        10.0,
    ),
    bounded(
        v(
            118,
            "theta0",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            Some("deg"),
            "Initial angle",
        ),
        -180.0,
        180.0,
    ),
    bounded(
        v(
            119,
            "imbalance",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Imbalance: theta'' gets -imbalance cos(theta) (deg/s^2)",
        ),
        -1e6,
        1e6,
    ),
    bounded(
        v(
            120,
            "thrust_quadratic",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Thrust curve, quadratic term in the PWM's deviation from u_nom (1/pwm)",
        ),
        -1e3,
        1e3,
    ),
    bounded(
        v(
            121,
            "thrust_cubic",
            Real,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Thrust curve, cubic term in the PWM's deviation from u_nom (1/pwm^2)",
        ),
        -1e3,
        1e3,
    ),
    bounded(
        v(
            122,
            "delay",
            Integer,
            Parameter,
            Fixed,
            Some(0.0),
            None,
            "Input delay in communication steps (up to 1 s each): u_R, u_L act that many steps later",
        ),
        0.0,
        1000.0,
    ),
];

const UNITS: [&str; 8] = ["s", "deg", "deg/s", "pwm", "rad/s", "deg2", "m", "kg.m2"];

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(x: f64) -> String {
    format!("{x:?}")
}

fn causality(c: Causality) -> &'static str {
    match c {
        Independent => "independent",
        Input => "input",
        Output => "output",
        Parameter => "parameter",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Fixed => "fixed",
        Tunable => "tunable",
        Discrete => "discrete",
        Continuous => "continuous",
    }
}

fn start_text(x: &Var, fmi: Fmi) -> Option<String> {
    x.start.map(|s| match (x.ty, fmi) {
        (Real, _) => num(s),
        (Integer, _) => format!("{}", s as i64),
        (Boolean, Fmi::V2) | (Boolean, Fmi::V3) => (if s != 0.0 { "true" } else { "false" }).into(),
    })
}

/// The categories accepted by SetDebugLogging.
pub const LOG_CATEGORIES: [(&str, &str); 3] = [
    ("logStatusError", "Errors: refused calls and values"),
    ("logStatusWarning", "Warnings"),
    (
        "logEvents",
        "Configuration changes, filter switches and resets",
    ),
];

/// The inputs an output depends on directly (within the same instant, without a step): none
/// for either model. The controller's outputs change only at its samples inside doStep, the
/// plant's are functions of its state; so every output and initial unknown declares
/// `dependencies=""` (without the attribute, FMI 2 would mean "depends on every input", a
/// direct feedthrough that makes controller + plant an algebraic loop).
pub fn direct_inputs(_kind: Kind, _output: &Var) -> &'static [&'static Var] {
    &[]
}

/// The `dependencies` attribute of `output`: FMI 2 lists 1-based indices, FMI 3 value
/// references.
fn dependencies(kind: Kind, fmi: Fmi, output: &Var) -> String {
    let vars = kind.vars();
    let list: Vec<String> = direct_inputs(kind, output)
        .iter()
        .map(|d| match fmi {
            Fmi::V2 => (vars.iter().position(|v| v.vr == d.vr).unwrap_or(0) + 1).to_string(),
            Fmi::V3 => d.vr.to_string(),
        })
        .collect();
    list.join(" ")
}

/// modelDescription.xml with `token` as the GUID / instantiation token.
fn body(kind: Kind, fmi: Fmi, token: &str) -> String {
    let mut x = String::new();
    header(&mut x, kind, fmi, token);
    model_variables(&mut x, kind, fmi);
    model_structure(&mut x, kind, fmi);
    x
}

/// The root element, the co-simulation capabilities, units, log categories and the default
/// experiment.
fn header(x: &mut String, kind: Kind, fmi: Fmi, token: &str) {
    let id = kind.id();
    let (ver, tok) = match fmi {
        Fmi::V2 => ("2.0", "guid"),
        Fmi::V3 => ("3.0", "instantiationToken"),
    };
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = write!(
        x,
        r#"<fmiModelDescription fmiVersion="{ver}" modelName="{id}" {tok}="{token}" description="{}" author="tworotor" version="{}" generationTool="tworotor-fmu {}" variableNamingConvention="flat""#,
        xml_escape(kind.description()),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    if fmi == Fmi::V2 {
        x.push_str(r#" numberOfEventIndicators="0""#);
    }
    x.push_str(">\n");
    match fmi {
        Fmi::V2 => {
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{id}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#
            );
        }
        Fmi::V3 => {
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{id}" canHandleVariableCommunicationStepSize="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" hasEventMode="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>"#
            );
        }
    }
    x.push_str("  <UnitDefinitions>\n");
    for u in UNITS {
        let _ = writeln!(x, r#"    <Unit name="{u}"/>"#);
    }
    x.push_str("  </UnitDefinitions>\n  <LogCategories>\n");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(x, r#"    <Category name="{n}" description="{d}"/>"#);
    }
    x.push_str("  </LogCategories>\n");
    let stop = match kind {
        Kind::Controller => 50.0,
        Kind::Plant => 10.0,
    };
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{stop:?}" stepSize="{:?}"/>"#,
        paper::TS
    );
}

/// `<ModelVariables>`: every variable of the table.
fn model_variables(x: &mut String, kind: Kind, fmi: Fmi) {
    x.push_str("  <ModelVariables>\n");
    let vars = kind.vars();
    for var in vars {
        let mut attrs = format!(
            r#"name="{}" valueReference="{}" description="{}" causality="{}" variability="{}""#,
            var.name,
            var.vr,
            xml_escape(var.desc),
            causality(var.causality),
            variability(var.variability)
        );
        if var.causality == Parameter {
            attrs.push_str(r#" initial="exact""#);
        }
        let mut type_attrs = String::new();
        if let Some(s) = start_text(var, fmi) {
            let _ = write!(type_attrs, r#" start="{s}""#);
        }
        if let Some(u) = var.unit {
            let _ = write!(type_attrs, r#" unit="{u}""#);
        }
        if var.ty != Boolean {
            let fmt = |b: f64| {
                if var.ty == Integer {
                    format!("{}", b as i64)
                } else {
                    num(b)
                }
            };
            if let Some(m) = var.min {
                let _ = write!(type_attrs, r#" min="{}""#, fmt(m));
            }
            if let Some(m) = var.max {
                let _ = write!(type_attrs, r#" max="{}""#, fmt(m));
            }
        }
        match fmi {
            Fmi::V2 => {
                let t = match var.ty {
                    Real => "Real",
                    Integer => "Integer",
                    Boolean => "Boolean",
                };
                let _ = writeln!(
                    x,
                    "    <ScalarVariable {attrs}>\n      <{t}{type_attrs}/>\n    </ScalarVariable>"
                );
            }
            Fmi::V3 => {
                let t = match var.ty {
                    Real => "Float64",
                    Integer => "Int32",
                    Boolean => "Boolean",
                };
                let _ = writeln!(x, "    <{t} {attrs}{type_attrs}/>");
            }
        }
    }
    x.push_str("  </ModelVariables>\n");
}

/// `<ModelStructure>`: the outputs and initial unknowns with their dependencies.
fn model_structure(x: &mut String, kind: Kind, fmi: Fmi) {
    x.push_str("  <ModelStructure>\n");
    let vars = kind.vars();
    let outputs: Vec<(usize, &Var)> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Output)
        .collect();
    match fmi {
        Fmi::V2 => {
            for list in ["Outputs", "InitialUnknowns"] {
                let _ = writeln!(x, "    <{list}>");
                for (i, v) in &outputs {
                    let d = dependencies(kind, fmi, v);
                    let _ = writeln!(
                        x,
                        r#"      <Unknown index="{}" dependencies="{d}"/>"#,
                        i + 1
                    );
                }
                let _ = writeln!(x, "    </{list}>");
            }
        }
        Fmi::V3 => {
            for tag in ["Output", "InitialUnknown"] {
                for (_, v) in &outputs {
                    let d = dependencies(kind, fmi, v);
                    let _ = writeln!(
                        x,
                        r#"    <{tag} valueReference="{}" dependencies="{d}"/>"#,
                        v.vr
                    );
                }
            }
        }
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
}

/// The GUID (FMI 2) or instantiation token (FMI 3): the SHA-256 of the model description with
/// an empty token, written as a braced UUID. Any change to the table changes it.
pub fn token(kind: Kind, fmi: Fmi) -> String {
    let h = Sha256::digest(body(kind, fmi, "").as_bytes());
    let b: Vec<String> = h.iter().take(16).map(|x| format!("{x:02x}")).collect();
    let s = b.concat();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &s[0..8],
        &s[8..12],
        &s[12..16],
        &s[16..20],
        &s[20..32]
    )
}

/// modelDescription.xml.
pub fn model_description(kind: Kind, fmi: Fmi) -> String {
    body(kind, fmi, &token(kind, fmi))
}

/// documentation/index.html: the variable table.
pub fn documentation(kind: Kind, fmi: Fmi) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{id}</title></head><body>\n<h1>{id} (FMI {v})</h1>\n<p>{}</p>\n",
        xml_escape(kind.description()),
        id = kind.id(),
        v = if fmi == Fmi::V2 { "2.0" } else { "3.0" }
    );
    h.push_str(match kind {
        Kind::Controller => "<p>Sampled-data controller: at every sample instant t_k = t_start + k Ts inside a communication step [t, t+h) it reads the inputs, runs the estimator and the controller, and holds the outputs until the next instant. With h = Ts the outputs after doStep(t_k, Ts) are the command computed from the inputs at t_k. Parameters marked tunable may be changed between steps; filter and gain changes are bumpless. Non-finite inputs and out-of-range parameters are refused with an error status.</p>\n",
        Kind::Plant => "<p>Inputs are held over each communication step; the linear part is integrated exactly (zero-order hold), with RK4 on 1 ms sub-steps when Coulomb friction or the pendulum term is on. Sensor outputs are sampled at each communication point. Starts at rest at theta0 with both rotors at u_nom. Noise is off by default.</p>\n",
    });
    h.push_str("<table border=\"1\"><tr><th>name</th><th>vr</th><th>causality</th><th>variability</th><th>start</th><th>unit</th><th>description</th></tr>\n");
    for v in kind.vars() {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            v.name,
            v.vr,
            causality(v.causality),
            variability(v.variability),
            start_text(v, fmi).unwrap_or_default(),
            v.unit.unwrap_or(""),
            xml_escape(v.desc)
        );
    }
    h.push_str("</table>\n</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_have_unique_references_and_names() {
        for k in Kind::ALL {
            let vars = k.vars();
            for (i, a) in vars.iter().enumerate() {
                for b in &vars[i + 1..] {
                    assert_ne!(a.vr, b.vr, "{}", a.name);
                    assert_ne!(a.name, b.name);
                }
            }
        }
    }

    #[test]
    fn token_tracks_content_and_differs_between_models() {
        let a = token(Kind::Controller, Fmi::V2);
        assert_eq!(a, token(Kind::Controller, Fmi::V2));
        assert_ne!(a, token(Kind::Plant, Fmi::V2));
        assert_ne!(a, token(Kind::Controller, Fmi::V3));
        assert!(model_description(Kind::Controller, Fmi::V2).contains(&a));
    }
}
