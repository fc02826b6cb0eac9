//! modelDescription.xml of FMI 2.0 and 3.0: the variables, their types and the co-simulation
//! capabilities a master needs (quick-xml).

use super::{FmiError, Version};
use std::collections::HashMap;
use std::path::Path;

/// A variable's type. FMI 2 has Real, Integer, Boolean, String and Enumeration; FMI 3 every
/// one (Real is Float64, Integer is Int32).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// Real / Float64.
    Real,
    /// Integer / Int32.
    Integer,
    Boolean,
    String,
    Enumeration,
    Float32,
    Int8,
    UInt8,
    Int16,
    UInt16,
    UInt32,
    Int64,
    UInt64,
    Binary,
    /// Listed, never set or recorded (Clocks are out of scope for this master).
    Clock,
    /// Anything else: listed, not settable here.
    Other,
}

/// One model variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub vr: u32,
    pub ty: VarType,
    pub causality: String,
    pub variability: String,
    pub start: Option<String>,
    pub unit: Option<String>,
}

/// The parts of modelDescription.xml a co-simulation master needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    pub version: Version,
    pub model_name: String,
    /// GUID (FMI 2) or instantiationToken (FMI 3).
    pub token: String,
    /// CoSimulation modelIdentifier.
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    pub can_get_and_set_state: bool,
    pub variables: Vec<Variable>,
    /// (startTime, stopTime, stepSize) where given.
    pub default_experiment: (Option<f64>, Option<f64>, Option<f64>),
}

impl ModelDescription {
    /// A variable by name.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Variables of one causality.
    pub fn with_causality<'a>(&'a self, c: &'a str) -> impl Iterator<Item = &'a Variable> + 'a {
        self.variables.iter().filter(move |v| v.causality == c)
    }
}

pub(super) fn attrs(e: &quick_xml::events::BytesStart<'_>) -> HashMap<String, String> {
    e.attributes()
        .filter_map(|a| a.ok())
        .map(|a| {
            let k = a.key.as_ref().to_string();
            let v = a
                .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .map(|v| v.into_owned())
                .unwrap_or_default();
            (k, v)
        })
        .collect()
}

/// Parses modelDescription.xml (FMI 2.0 or 3.0). `path` is only used in messages.
pub fn parse_model_description(xml: &str, path: &Path) -> Result<ModelDescription, FmiError> {
    use quick_xml::events::Event;
    let bad = |msg: String| FmiError::Xml {
        path: path.to_path_buf(),
        msg,
    };
    let mut r = quick_xml::Reader::from_str(xml);
    let mut md: Option<ModelDescription> = None;
    let mut in_vars = false;
    let mut pending: Option<Variable> = None;
    let mut saw_cs = false;
    loop {
        let ev = r.read_event().map_err(|e| {
            bad(format!(
                "malformed XML at byte {}: {e}",
                r.buffer_position()
            ))
        })?;
        let (e, empty) = match &ev {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                match e.name().as_ref() {
                    "ModelVariables" => in_vars = false,
                    "ScalarVariable" => {
                        if let (Some(v), Some(m)) = (pending.take(), md.as_mut()) {
                            m.variables.push(v);
                        }
                    }
                    _ => {}
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let name = e.name();
        let a = attrs(e);
        match name.as_ref() {
            "fmiModelDescription" => {
                let version = match a.get("fmiVersion").map(String::as_str) {
                    Some(v) if v.starts_with("2.") => Version::V2,
                    Some(v) if v.starts_with("3.") => Version::V3,
                    other => return Err(bad(format!("fmiVersion {other:?} is not 2.0 or 3.0"))),
                };
                let token = a
                    .get(if version == Version::V2 {
                        "guid"
                    } else {
                        "instantiationToken"
                    })
                    .cloned()
                    .ok_or_else(|| bad("no guid / instantiationToken".into()))?;
                md = Some(ModelDescription {
                    version,
                    model_name: a.get("modelName").cloned().unwrap_or_default(),
                    token,
                    model_identifier: String::new(),
                    can_handle_variable_step: false,
                    can_get_and_set_state: false,
                    variables: Vec::new(),
                    default_experiment: (None, None, None),
                });
            }
            "CoSimulation" => {
                let m = md
                    .as_mut()
                    .ok_or_else(|| bad("CoSimulation before fmiModelDescription".into()))?;
                saw_cs = true;
                m.model_identifier = a
                    .get("modelIdentifier")
                    .cloned()
                    .ok_or_else(|| bad("CoSimulation has no modelIdentifier".into()))?;
                m.can_handle_variable_step = a
                    .get("canHandleVariableCommunicationStepSize")
                    .is_some_and(|v| v == "true");
                m.can_get_and_set_state = a
                    .get(if m.version == Version::V2 {
                        "canGetAndSetFMUstate"
                    } else {
                        "canGetAndSetFMUState"
                    })
                    .is_some_and(|v| v == "true");
            }
            "DefaultExperiment" => {
                if let Some(m) = md.as_mut() {
                    let f = |k: &str| a.get(k).and_then(|v| v.parse().ok());
                    m.default_experiment = (f("startTime"), f("stopTime"), f("stepSize"));
                }
            }
            "ModelVariables" => in_vars = !empty,
            "ScalarVariable" if in_vars => {
                let vr = a
                    .get("valueReference")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| {
                        bad(format!(
                            "variable {:?} has no valid valueReference",
                            a.get("name")
                        ))
                    })?;
                let v = Variable {
                    name: a.get("name").cloned().unwrap_or_default(),
                    vr,
                    ty: VarType::Other,
                    causality: a
                        .get("causality")
                        .cloned()
                        .unwrap_or_else(|| "local".into()),
                    variability: a
                        .get("variability")
                        .cloned()
                        .unwrap_or_else(|| "continuous".into()),
                    start: None,
                    unit: None,
                };
                if empty {
                    if let Some(m) = md.as_mut() {
                        m.variables.push(v);
                    }
                } else {
                    pending = Some(v);
                }
            }
            t @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration")
                if pending.is_some() =>
            {
                if let Some(p) = pending.as_mut() {
                    p.ty = match t {
                        "Real" => VarType::Real,
                        "Integer" => VarType::Integer,
                        "Boolean" => VarType::Boolean,
                        "String" => VarType::String,
                        _ => VarType::Enumeration,
                    };
                    p.start = a.get("start").cloned();
                    p.unit = a.get("unit").cloned();
                }
            }
            "Dimension" if in_vars && md.as_ref().is_some_and(|m| m.version == Version::V3) => {
                let var = md
                    .as_ref()
                    .and_then(|m| m.variables.last())
                    .map_or("?", |v| v.name.as_str());
                return Err(bad(format!(
                    "variable '{var}' is an array (it has a <Dimension>): arrays are out of scope for this master"
                )));
            }
            t if in_vars && md.as_ref().is_some_and(|m| m.version == Version::V3) => {
                let ty = match t {
                    "Float64" => VarType::Real,
                    "Int32" => VarType::Integer,
                    "Boolean" => VarType::Boolean,
                    "Float32" => VarType::Float32,
                    "Int8" => VarType::Int8,
                    "UInt8" => VarType::UInt8,
                    "Int16" => VarType::Int16,
                    "UInt16" => VarType::UInt16,
                    "UInt32" => VarType::UInt32,
                    "Int64" => VarType::Int64,
                    "UInt64" => VarType::UInt64,
                    "String" => VarType::String,
                    "Binary" => VarType::Binary,
                    "Enumeration" => VarType::Enumeration,
                    "Clock" => VarType::Clock,
                    _ => continue,
                };
                let vr = a
                    .get("valueReference")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| {
                        bad(format!(
                            "variable {:?} has no valid valueReference",
                            a.get("name")
                        ))
                    })?;
                if let Some(m) = md.as_mut() {
                    m.variables.push(Variable {
                        name: a.get("name").cloned().unwrap_or_default(),
                        vr,
                        ty,
                        causality: a
                            .get("causality")
                            .cloned()
                            .unwrap_or_else(|| "local".into()),
                        variability: a
                            .get("variability")
                            .cloned()
                            .unwrap_or_else(|| "continuous".into()),
                        start: a.get("start").cloned(),
                        unit: a.get("unit").cloned(),
                    });
                }
            }
            _ => {}
        }
    }
    let m = md.ok_or_else(|| bad("no fmiModelDescription element".into()))?;
    if !saw_cs {
        return Err(bad("the FMU has no CoSimulation interface".into()));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_fmi3_array_variable_is_refused_by_name() {
        let xml = |body: &str| {
            format!(
                r#"<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="t">
                <CoSimulation modelIdentifier="m"/><ModelVariables>
                <Float64 name="x" valueReference="1" causality="output"/>{body}
                </ModelVariables></fmiModelDescription>"#
            )
        };
        let p = Path::new("A.fmu");
        let md = parse_model_description(&xml(""), p).expect("scalars");
        assert_eq!(md.variables.len(), 1);
        let e = parse_model_description(
            &xml(r#"<Float64 name="v" valueReference="2" causality="input"><Dimension start="3"/></Float64>"#),
            p,
        )
        .expect_err("an array");
        assert!(e.to_string().contains("variable 'v' is an array"), "{e}");
    }
}
