//! The parameters of a sweep: which FMU variables a name sets, and a grid value typed as that
//! variable's FMI type (the master's `Value` rules, as `--set` applies them).
//!
//! A bare name (`kp`, `r_a`) sets the parameter of that name in every FMU that has one; a
//! prefixed name (`controller.kp`, `plant.r_a`) sets it in that FMU only.

use pyo3::prelude::*;
use tworotor_fmi::{Fmu, Value, VarType};

/// A grid value as Python gives it (a bool before an int: Python's bool is an int).
#[derive(Debug, Clone, FromPyObject)]
pub enum GridValue {
    Bool(bool),
    Int(i64),
    Float(f64),
    Text(String),
}

/// One variable a parameter sets.
#[derive(Debug, Clone)]
pub struct Target {
    /// Index of the parameter in the sweep's list of names.
    pub param: usize,
    /// Index of the FMU (in the order the components were given).
    pub comp: usize,
    pub variable: String,
    pub vr: u32,
    pub ty: VarType,
}

/// The variables that the parameters `names` set in the FMUs `comps` (instance name, FMU), in
/// the order of `names`; an error names a parameter that sets nothing or a variable that is
/// not a parameter.
pub fn resolve(names: &[String], comps: &[(&str, &Fmu)]) -> Result<Vec<Target>, String> {
    let mut out = Vec::new();
    for (param, name) in names.iter().enumerate() {
        let (only, var) = match name.split_once('.') {
            Some((inst, var)) => {
                if !comps.iter().any(|(n, _)| *n == inst) {
                    let known: Vec<&str> = comps.iter().map(|(n, _)| *n).collect();
                    return Err(format!(
                        "parameter {name}: unknown instance '{inst}' (expected {})",
                        known.join(" or ")
                    ));
                }
                (Some(inst), var)
            }
            None => (None, name.as_str()),
        };
        let before = out.len();
        for (comp, (inst, fmu)) in comps.iter().enumerate() {
            if only.is_some_and(|o| o != *inst) {
                continue;
            }
            let Some(v) = fmu.md.variable(var) else {
                continue;
            };
            if v.causality != "parameter" {
                return Err(format!(
                    "{inst}.{var} is a {} variable, not a parameter",
                    v.causality
                ));
            }
            out.push(Target {
                param,
                comp,
                variable: var.to_string(),
                vr: v.vr,
                ty: v.ty,
            });
        }
        if out.len() == before {
            return Err(format!("unknown parameter '{name}'"));
        }
    }
    Ok(out)
}

/// `v` as a value of the variable type `ty` of an FMU of `version`: a number is taken as the
/// type's number (an Integer must be whole, a Boolean 0 or 1), text is parsed as `--set` parses
/// it.
pub fn typed(ty: VarType, version: tworotor_fmi::Version, v: &GridValue) -> Result<Value, String> {
    let value = match v {
        GridValue::Float(x) if matches!(ty, VarType::Real | VarType::Float32) => Value::F64(*x),
        // A whole float is that integer (a grid of 0, 1 gives 0.0, 1.0): 1.0 is a Boolean 1.
        GridValue::Float(x) if x.is_finite() && x.fract() == 0.0 && x.abs() < 9e15 => {
            Value::parse(ty, &format!("{}", *x as i64))?
        }
        GridValue::Float(x) => Value::parse(ty, &x.to_string())?,
        GridValue::Int(i) => Value::parse(ty, &i.to_string())?,
        GridValue::Bool(b) => Value::parse(ty, if *b { "1" } else { "0" })?,
        GridValue::Text(s) => Value::parse(ty, s)?,
    };
    value.fits(ty, version)?;
    Ok(value)
}

/// The grid values of one point typed for each target, or an error naming the parameter.
pub fn point_values(
    names: &[String],
    targets: &[Target],
    fmus: &[&Fmu],
    point: &[GridValue],
) -> Result<Vec<Value>, String> {
    if point.len() != names.len() {
        return Err(format!(
            "a point has {} values for {} parameters ({})",
            point.len(),
            names.len(),
            names.join(", ")
        ));
    }
    targets
        .iter()
        .map(|t| {
            let version = fmus[t.comp].md.version;
            typed(t.ty, version, &point[t.param]).map_err(|msg| {
                format!(
                    "parameter {} ({}): {msg}",
                    names[t.param],
                    t.ty.fmi_name(version)
                )
            })
        })
        .collect()
}
