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
    let mut p = Parser {
        path,
        md: None,
        in_vars: false,
        pending: None,
        saw_cs: false,
    };
    let mut r = quick_xml::Reader::from_str(xml);
    loop {
        let ev = r.read_event().map_err(|e| {
            p.bad(format!(
                "malformed XML at byte {}: {e}",
                r.buffer_position()
            ))
        })?;
        match &ev {
            Event::Start(e) => p.start(e.name().as_ref(), &attrs(e), false)?,
            Event::Empty(e) => p.start(e.name().as_ref(), &attrs(e), true)?,
            Event::End(e) => p.end(e.name().as_ref()),
            Event::Eof => break,
            _ => {}
        }
    }
    let m =
        p.md.take()
            .ok_or_else(|| p.bad("no fmiModelDescription element".into()))?;
    if !p.saw_cs {
        return Err(p.bad("the FMU has no CoSimulation interface".into()));
    }
    Ok(m)
}

/// The parse so far: the description once its root element is read, whether the reader is
/// inside `<ModelVariables>`, and an FMI 2 `<ScalarVariable>` waiting for its type element.
struct Parser<'a> {
    path: &'a Path,
    md: Option<ModelDescription>,
    in_vars: bool,
    pending: Option<Variable>,
    saw_cs: bool,
}

type Attrs = HashMap<String, String>;

impl Parser<'_> {
    fn bad(&self, msg: String) -> FmiError {
        FmiError::Xml {
            path: self.path.to_path_buf(),
            msg,
        }
    }

    fn fmi3(&self) -> bool {
        self.md.as_ref().is_some_and(|m| m.version == Version::V3)
    }

    /// A start (or empty) element.
    fn start(&mut self, name: &str, a: &Attrs, empty: bool) -> Result<(), FmiError> {
        match name {
            "fmiModelDescription" => self.root(a),
            "CoSimulation" => self.co_simulation(a),
            "DefaultExperiment" => {
                if let Some(m) = self.md.as_mut() {
                    let f = |k: &str| a.get(k).and_then(|v| v.parse().ok());
                    m.default_experiment = (f("startTime"), f("stopTime"), f("stepSize"));
                }
                Ok(())
            }
            "ModelVariables" => {
                self.in_vars = !empty;
                Ok(())
            }
            "ScalarVariable" if self.in_vars => self.scalar_variable(a, empty),
            t @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration")
                if self.pending.is_some() =>
            {
                self.fmi2_type(t, a);
                Ok(())
            }
            "Dimension" if self.in_vars && self.fmi3() => {
                let var = self
                    .md
                    .as_ref()
                    .and_then(|m| m.variables.last())
                    .map_or("?", |v| v.name.as_str());
                Err(self.bad(format!(
                    "variable '{var}' is an array (it has a <Dimension>): arrays are out of scope for this master"
                )))
            }
            t if self.in_vars && self.fmi3() => self.fmi3_variable(t, a),
            _ => Ok(()),
        }
    }

    /// An end element: the end of the variables, or of an FMI 2 variable.
    fn end(&mut self, name: &str) {
        match name {
            "ModelVariables" => self.in_vars = false,
            "ScalarVariable" => {
                if let (Some(v), Some(m)) = (self.pending.take(), self.md.as_mut()) {
                    m.variables.push(v);
                }
            }
            _ => {}
        }
    }

    /// `<fmiModelDescription>`: the version and the GUID or instantiation token.
    fn root(&mut self, a: &Attrs) -> Result<(), FmiError> {
        let version = match a.get("fmiVersion").map(String::as_str) {
            Some(v) if v.starts_with("2.") => Version::V2,
            Some(v) if v.starts_with("3.") => Version::V3,
            other => return Err(self.bad(format!("fmiVersion {other:?} is not 2.0 or 3.0"))),
        };
        let key = match version {
            Version::V2 => "guid",
            Version::V3 => "instantiationToken",
        };
        let token = a
            .get(key)
            .cloned()
            .ok_or_else(|| self.bad("no guid / instantiationToken".into()))?;
        self.md = Some(ModelDescription {
            version,
            model_name: a.get("modelName").cloned().unwrap_or_default(),
            token,
            model_identifier: String::new(),
            can_handle_variable_step: false,
            can_get_and_set_state: false,
            variables: Vec::new(),
            default_experiment: (None, None, None),
        });
        Ok(())
    }

    /// `<CoSimulation>`: the model identifier and the capabilities the master uses.
    fn co_simulation(&mut self, a: &Attrs) -> Result<(), FmiError> {
        let id = a
            .get("modelIdentifier")
            .cloned()
            .ok_or_else(|| self.bad("CoSimulation has no modelIdentifier".into()));
        let Some(m) = self.md.as_mut() else {
            return Err(self.bad("CoSimulation before fmiModelDescription".into()));
        };
        self.saw_cs = true;
        m.model_identifier = id?;
        m.can_handle_variable_step = a
            .get("canHandleVariableCommunicationStepSize")
            .is_some_and(|v| v == "true");
        let state = match m.version {
            Version::V2 => "canGetAndSetFMUstate",
            Version::V3 => "canGetAndSetFMUState",
        };
        m.can_get_and_set_state = a.get(state).is_some_and(|v| v == "true");
        Ok(())
    }

    /// A variable's name, value reference, causality and variability (the attributes both
    /// standards share).
    fn variable(&self, a: &Attrs, ty: VarType) -> Result<Variable, FmiError> {
        let vr = a
            .get("valueReference")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| {
                self.bad(format!(
                    "variable {:?} has no valid valueReference",
                    a.get("name")
                ))
            })?;
        Ok(Variable {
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
            start: None,
            unit: None,
        })
    }

    /// FMI 2's `<ScalarVariable>`: its type and start come in the element inside it.
    fn scalar_variable(&mut self, a: &Attrs, empty: bool) -> Result<(), FmiError> {
        let v = self.variable(a, VarType::Other)?;
        if empty {
            if let Some(m) = self.md.as_mut() {
                m.variables.push(v);
            }
        } else {
            self.pending = Some(v);
        }
        Ok(())
    }

    /// FMI 2's type element inside a `<ScalarVariable>`.
    fn fmi2_type(&mut self, t: &str, a: &Attrs) {
        if let Some(p) = self.pending.as_mut() {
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

    /// An FMI 3 variable element (`<Float64>`, `<Int32>`, ...); other elements are skipped.
    fn fmi3_variable(&mut self, t: &str, a: &Attrs) -> Result<(), FmiError> {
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
            _ => return Ok(()),
        };
        let mut v = self.variable(a, ty)?;
        v.start = a.get("start").cloned();
        v.unit = a.get("unit").cloned();
        if let Some(m) = self.md.as_mut() {
            m.variables.push(v);
        }
        Ok(())
    }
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
