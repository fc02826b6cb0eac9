//! The signals a run drives its inputs with: a core scenario, or a table (from a CSV file, or
//! built by a caller such as the Python module), sampled and held between rows.

use crate::{FmiError, Value, VarType};
use std::path::Path;
use tworotor_core::scenario::Scenario;

/// The reference signal of a run.
#[derive(Debug, Clone)]
pub enum Inputs {
    /// A core scenario (`step:X`, `paper-steps`): its reference drives every `theta_ref` input
    /// that is not connected (and every SSP system input of that name).
    Scenario(Scenario),
    /// A table: column `t`, then columns named `<instance>.<variable>` or `<variable>`, held
    /// (sample-and-hold) between rows.
    Table {
        names: Vec<String>,
        rows: Vec<Vec<f64>>,
    },
    /// A CSV table with cells that are not numbers (String or Binary inputs): as `Table`, each
    /// cell parsed by the type of the input it drives.
    Text {
        names: Vec<String>,
        times: Vec<f64>,
        rows: Vec<Vec<String>>,
    },
}

/// Whether `s` names a built-in reference scenario rather than a CSV file.
pub fn is_scenario_name(s: &str) -> bool {
    s == "paper-steps" || s.starts_with("step:")
}

impl Inputs {
    /// No signals at all (a run with nothing to drive).
    pub fn none() -> Inputs {
        Inputs::Table {
            names: Vec::new(),
            rows: Vec::new(),
        }
    }

    /// A scenario name (`step:X`, `paper-steps`; an error of its value is `Other`) or the path
    /// of a CSV table (its errors are `File`, naming it).
    pub fn named(s: &str) -> Result<Inputs, FmiError> {
        if is_scenario_name(s) {
            return Scenario::parse(s, 1)
                .map(Inputs::Scenario)
                .map_err(|e| FmiError::Other(e.to_string()));
        }
        Inputs::read_csv(Path::new(s))
    }

    /// A numeric table, checked: every row has `t` and one finite value per name.
    pub fn table(names: Vec<String>, rows: Vec<Vec<f64>>) -> Result<Inputs, String> {
        if let Some((i, r)) = rows
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != names.len() + 1 || r.iter().any(|v| !v.is_finite()))
        {
            return Err(format!(
                "scenario table row {i}: {} values, expected {} finite numbers (t and {})",
                r.len(),
                names.len() + 1,
                names.join(", ")
            ));
        }
        Ok(Inputs::Table { names, rows })
    }

    /// A CSV file with header `t,<input>,...`. Cells stay text until every one is known to be a
    /// finite number: a table with String or Binary inputs is parsed by the master, cell by cell,
    /// as the types of the inputs it drives.
    pub fn read_csv(path: &Path) -> Result<Inputs, FmiError> {
        let bad = |msg: String| FmiError::File {
            path: path.into(),
            msg,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| bad("empty scenario CSV".into()))?;
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        if cols.first().map(String::as_str) != Some("t") || cols.len() < 2 {
            return Err(bad(format!("header must be t,<input>,...; got {header}")));
        }
        let mut cells: Vec<(usize, Vec<String>)> = Vec::new();
        for (i, l) in lines {
            let v: Vec<String> = l.split(',').map(|x| x.trim().to_string()).collect();
            if v.len() != cols.len() {
                return Err(bad(format!(
                    "line {}: {} fields, the header has {}",
                    i + 1,
                    v.len(),
                    cols.len()
                )));
            }
            cells.push((i, v));
        }
        let number = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite());
        let mut times = Vec::with_capacity(cells.len());
        for (i, v) in &cells {
            times.push(number(&v[0]).ok_or_else(|| {
                bad(format!(
                    "line {}: t = '{}' is not a finite number",
                    i + 1,
                    v[0]
                ))
            })?);
        }
        // An integer beyond 2^53 is not exact as f64: such a table stays text too, so that Int64
        // and UInt64 inputs get their exact values.
        let exact = |x: &str| {
            x.parse::<i128>()
                .map_or(true, |i| i.unsigned_abs() <= 1 << 53)
        };
        let names = cols[1..].to_vec();
        if cells
            .iter()
            .all(|(_, v)| v[1..].iter().all(|x| number(x).is_some() && exact(x)))
        {
            let rows = cells
                .iter()
                .map(|(_, v)| v.iter().filter_map(|x| number(x)).collect())
                .collect();
            return Ok(Inputs::Table { names, rows });
        }
        Ok(Inputs::Text {
            names,
            times,
            rows: cells.into_iter().map(|(_, mut v)| v.split_off(1)).collect(),
        })
    }

    /// The signals these inputs have: `theta_ref` for a scenario, a table's columns.
    pub fn signal_names(&self) -> Vec<String> {
        match self {
            Inputs::Scenario(_) => vec!["theta_ref".into()],
            Inputs::Table { names, .. } | Inputs::Text { names, .. } => names.clone(),
        }
    }

    /// Signal `name` at time t as a number, advancing `cursor` (the row last used).
    pub(super) fn signal(&self, name: &str, t: f64, cursor: &mut usize) -> Option<f64> {
        match self {
            Inputs::Scenario(s) => (name == "theta_ref").then(|| s.reference(t)),
            Inputs::Table { names, rows } => {
                let col = names.iter().position(|n| n == name)?;
                let r = row_at(|k| rows[k][0], rows.len(), t, cursor);
                rows.get(r).map(|r| r[col + 1])
            }
            Inputs::Text { names, times, rows } => {
                let col = names.iter().position(|n| n == name)?;
                let r = row_at(|k| times[k], times.len(), t, cursor);
                rows.get(r).and_then(|r| r[col].trim().parse().ok())
            }
        }
    }

    /// Signal `name` at time t as a value of type `ty`, or an error naming the signal and the
    /// time.
    pub(super) fn value(
        &self,
        name: &str,
        ty: VarType,
        t: f64,
        cursor: &mut usize,
    ) -> Result<Option<Value>, FmiError> {
        let bad = |msg: String| FmiError::Other(format!("scenario '{name}' at t = {t}: {msg}"));
        match self {
            Inputs::Text { names, times, rows } => {
                let Some(col) = names.iter().position(|n| n == name) else {
                    return Ok(None);
                };
                let r = row_at(|k| times[k], times.len(), t, cursor);
                match rows.get(r) {
                    Some(row) => Value::parse(ty, &row[col]).map(Some).map_err(bad),
                    None => Ok(None),
                }
            }
            _ => match self.signal(name, t, cursor) {
                Some(v) => Value::from_f64(ty, v).map(Some).map_err(bad),
                None => Ok(None),
            },
        }
    }

    /// Checks that every cell of a text table parses as the type `ty` of an input that column
    /// `sig` drives (numbers for Real inputs), naming the column, the data row and the cell.
    pub(super) fn check_column(&self, sig: &str, ty: VarType) -> Result<(), String> {
        let Inputs::Text { names, rows, .. } = self else {
            return Ok(());
        };
        let Some(col) = names.iter().position(|n| n == sig) else {
            return Ok(());
        };
        for (k, r) in rows.iter().enumerate() {
            let ok = match ty {
                VarType::Real => r[col].trim().parse::<f64>().is_ok_and(f64::is_finite),
                _ => Value::parse(ty, &r[col]).is_ok(),
            };
            if !ok {
                return Err(format!(
                    "column '{sig}', data row {}: '{}' is not a valid {ty:?}",
                    k + 1,
                    r[col]
                ));
            }
        }
        Ok(())
    }
}

/// The row of a table at time t (sample and hold), advancing `cursor`.
fn row_at(times: impl Fn(usize) -> f64, len: usize, t: f64, cursor: &mut usize) -> usize {
    while *cursor + 1 < len && times(*cursor + 1) <= t + 1e-12 {
        *cursor += 1;
    }
    *cursor
}
