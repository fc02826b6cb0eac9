//! The rig model file (`rig-model.toml`) in and out: TOML with `format = 1`, the period `ts`,
//! and the sections `[linear]`, `[effects]` and `[sensors]` of
//! [`tworotor_core::rig_model::PARAMS`]. Each real parameter is `{ value = .., unit = ".." }`
//! with an optional `se` (its standard error), the unit exactly as the table states it, so that
//! a file in other units is refused instead of misread; `saturation` is a boolean. A parameter
//! the file leaves out takes Table 2's value (the effects: off). An unknown key, a wrong unit or
//! an out-of-range value is an error naming the file and the key.

use std::path::Path;
use tworotor_core::rig_model::{FORMAT, PARAMS, ParamKind, ParamSpec, RigModel, Section};

/// A model file that cannot be read or written; the message names the file and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {msg}")]
pub struct ModelFileError {
    /// The file.
    pub path: String,
    /// What is wrong.
    pub msg: String,
}

fn key(p: &ParamSpec) -> String {
    match p.section {
        Section::Top => p.name.to_string(),
        s => format!("{}.{}", s.name(), p.name),
    }
}

/// Parses a model file's text (`path` only names it in messages).
pub fn parse(text: &str, path: &Path) -> Result<RigModel, ModelFileError> {
    let err = |msg: String| ModelFileError {
        path: path.display().to_string(),
        msg,
    };
    let doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| err(format!("not valid TOML: {}", e.message())))?;
    match doc.get("format") {
        Some(toml::Value::Integer(v)) if *v == i64::from(FORMAT) => {}
        Some(v) => {
            return Err(err(format!(
                "format = {v}: this tworotor reads rig model format {FORMAT}"
            )));
        }
        None => {
            return Err(err(format!(
                "no 'format' key: a rig model file starts with format = {FORMAT}"
            )));
        }
    }
    let mut m = RigModel {
        source: String::new(),
        ..RigModel::default()
    };
    for (k, v) in &doc {
        match k.as_str() {
            "format" => {}
            "source" => {
                m.source = v
                    .as_str()
                    .ok_or_else(|| err("source: must be a string".into()))?
                    .to_string();
            }
            "linear" | "effects" | "sensors" => {
                let t = v
                    .as_table()
                    .ok_or_else(|| err(format!("[{k}] must be a table")))?;
                for (name, val) in t {
                    let p = PARAMS
                        .iter()
                        .find(|p| p.name == name && p.section.name() == k)
                        .ok_or_else(|| err(format!("unknown parameter '{k}.{name}'")))?;
                    read_one(p, val, &mut m).map_err(|e| err(format!("{}: {e}", key(p))))?;
                }
            }
            other => {
                let p = PARAMS
                    .iter()
                    .find(|p| p.name == other && p.section == Section::Top)
                    .ok_or_else(|| err(format!("unknown key '{other}'")))?;
                read_one(p, v, &mut m).map_err(|e| err(format!("{}: {e}", key(p))))?;
            }
        }
    }
    m.validate().map_err(|e| err(e.to_string()))?;
    Ok(m)
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn read_one(p: &ParamSpec, v: &toml::Value, m: &mut RigModel) -> Result<(), String> {
    if p.kind == ParamKind::Flag {
        let b = v
            .as_bool()
            .ok_or_else(|| format!("must be true or false, got {v}"))?;
        (p.set)(m, f64::from(u8::from(b)));
        return Ok(());
    }
    let t = v
        .as_table()
        .ok_or_else(|| format!("must be {{ value = .., unit = \"{}\" }}, got {v}", p.unit))?;
    for k in t.keys() {
        if !matches!(k.as_str(), "value" | "unit" | "se") {
            return Err(format!("unknown field '{k}' (expected value, unit, se)"));
        }
    }
    let unit = t
        .get("unit")
        .and_then(toml::Value::as_str)
        .ok_or_else(|| format!("give its unit: unit = \"{}\"", p.unit))?;
    if unit != p.unit {
        return Err(format!(
            "unit \"{unit}\", expected \"{}\" (convert the value)",
            p.unit
        ));
    }
    let value = t
        .get("value")
        .and_then(number)
        .ok_or_else(|| "value: must be a number".to_string())?;
    if !value.is_finite() {
        return Err(format!("value {value} is not a finite number"));
    }
    if p.kind == ParamKind::Count && (value < 0.0 || value.fract() != 0.0 || value > 1e6) {
        return Err(format!(
            "value {value} must be a whole number of {}",
            p.unit
        ));
    }
    (p.set)(m, value);
    if let Some(se) = t.get("se") {
        let se = number(se)
            .filter(|s| s.is_finite() && *s >= 0.0)
            .ok_or_else(|| format!("se = {se}: must be a finite number >= 0"))?;
        m.se.insert(p.name.to_string(), se);
    }
    Ok(())
}

/// Reads a model file.
pub fn read(path: &Path) -> Result<RigModel, ModelFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelFileError {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    parse(&text, path)
}

fn value(v: f64, kind: ParamKind) -> String {
    match kind {
        ParamKind::Count => format!("{}", v as u64),
        // Debug is the shortest round trip and always a TOML float (1.0, 1e-7, 2.5e20).
        _ => format!("{v:?}"),
    }
}

/// The file's text for a model: every parameter, with its unit, its standard error where the
/// model has one, and its meaning as a comment.
pub fn to_toml(m: &RigModel) -> String {
    let mut out = String::new();
    out.push_str(
        "# tworotor rig model: eq. (4)'s linear part, G(s) = gain / (s^2 (s + motor_pole)), and\n\
         # the effects beyond it, each off at 0. Every parameter: { value, unit[, se] }.\n",
    );
    out.push_str(&format!("format = {FORMAT}\n"));
    if !m.source.is_empty() {
        out.push_str(&format!(
            "source = {}\n",
            toml::Value::String(m.source.clone())
        ));
    }
    let mut section = Section::Top;
    for p in PARAMS.iter() {
        if p.section != section {
            section = p.section;
            out.push_str(&format!("\n[{}]\n", section.name()));
        }
        let v = (p.get)(m);
        let line = match p.kind {
            ParamKind::Flag => format!("{} = {}", p.name, v != 0.0),
            _ => {
                let se =
                    m.se.get(p.name)
                        .map_or(String::new(), |s| format!(", se = {s:?}"));
                format!(
                    "{} = {{ value = {}, unit = \"{}\"{se} }}",
                    p.name,
                    value(v, p.kind),
                    p.unit
                )
            }
        };
        out.push_str(&format!("{line:<64} # {}\n", p.doc));
    }
    out
}

/// Writes a model file (to a temporary file first, then renamed over `path`).
pub fn write(path: &Path, m: &RigModel) -> Result<(), ModelFileError> {
    let err = |e: std::io::Error| ModelFileError {
        path: path.display().to_string(),
        msg: e.to_string(),
    };
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, to_toml(m)).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_round_trips_bit_for_bit() {
        let mut m = RigModel {
            gain: 285.388_127_853_881_3,
            motor_pole: 11.43,
            viscous: 0.5,
            coulomb: 6.0,
            imbalance: -4.25,
            thrust_cubic: 3e-3,
            dead_band: 0.4,
            saturation: true,
            delay: 2,
            gyro_bias: 1.5,
            source: "identify: a \"quoted\" name".into(),
            ..Default::default()
        };
        m.se.insert("gain".into(), 0.42);
        let text = to_toml(&m);
        let back = parse(&text, Path::new("m.toml")).expect("parse");
        assert_eq!(back, m, "{text}");
    }

    #[test]
    fn bad_files_name_the_key() {
        let p = Path::new("m.toml");
        let e = |t: &str| parse(t, p).unwrap_err().to_string();
        assert!(e("").contains("no 'format' key"));
        assert!(e("format = 2").contains("format = 2"));
        assert!(
            e("format = 1\n[effects]\nvisocus = { value = 1, unit = \"1/s\" }")
                .contains("unknown parameter 'effects.visocus'")
        );
        assert!(
            e("format = 1\n[effects]\nviscous = { value = 1, unit = \"1/min\" }")
                .contains("effects.viscous: unit \"1/min\", expected \"1/s\"")
        );
        assert!(e("format = 1\n[effects]\nviscous = 1").contains("effects.viscous: must be"));
        assert!(
            e("format = 1\n[effects]\nviscous = { value = -1, unit = \"1/s\" }")
                .contains("viscous = -1 is out of range")
        );
        assert!(
            e("format = 1\n[effects]\ndelay = { value = 1.5, unit = \"periods\" }")
                .contains("whole number")
        );
        // Left out: Table 2.
        let m = parse("format = 1", p).expect("minimal");
        assert_eq!(m.rig_params().b, RigModel::default().rig_params().b);
    }
}
