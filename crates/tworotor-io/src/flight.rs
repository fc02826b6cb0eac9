//! Flight logs for `identify --log`, as CSV: the run CSV of `simulate --out` and of
//! `tworotor-client sequence --out` (`t,theta_ref,theta,...,y_g,u,u_R,u_L`, columns found by
//! name) and the server's recording exported by `tworotor log export --csv` (`t_s`,
//! `theta_ref_deg`, `theta_deg`, `y_g_dps`, `u_r`, `u_l`, `safety`: only the armed stretches
//! are flights). An empty cell or `NaN` (a sample the client lost) is read as NaN, so that the
//! flight's check names its line; anything else that is not a number is an error here.

use std::path::Path;
use tworotor_core::flight::Flight;

/// A flight file that cannot be read, naming the file (and the line).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}{}: {msg}", .line.map_or(String::new(), |l| format!(":{l}")))]
pub struct FlightFileError {
    /// The file.
    pub path: String,
    /// The 1-based line, if the problem has one.
    pub line: Option<usize>,
    /// What is wrong.
    pub msg: String,
}

/// The names each column goes by: the run CSV's first, the log export's second.
const COLUMNS: [(&str, [&str; 2]); 6] = [
    ("t", ["t", "t_s"]),
    ("theta_ref", ["theta_ref", "theta_ref_deg"]),
    ("theta", ["theta", "theta_deg"]),
    ("y_g", ["y_g", "y_g_dps"]),
    ("u_R", ["u_R", "u_r"]),
    ("u_L", ["u_L", "u_l"]),
];

/// A flight log as read: the whole file as one flight, and for a recording with a `safety`
/// column, which rows were armed.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightLog {
    /// Every row.
    pub flight: Flight,
    /// `safety == ARMED` per row, when the file has the column.
    pub armed: Option<Vec<bool>>,
}

impl FlightLog {
    /// The flights in the log: the armed stretches of a recording, else the whole file.
    pub fn flights(self) -> Result<Vec<Flight>, tworotor_core::flight::FlightError> {
        match &self.armed {
            Some(a) => self.flight.armed_segments(a),
            None => Ok(vec![self.flight]),
        }
    }
}

/// Parses a flight CSV (`name` names the flight and the file in messages).
pub fn parse(text: &str, name: &str) -> Result<FlightLog, FlightFileError> {
    let err = |line: Option<usize>, msg: String| FlightFileError {
        path: name.to_string(),
        line,
        msg,
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (hl, header) = lines.next().ok_or_else(|| {
        err(
            None,
            "empty file: expected a header with t,theta,y_g,u_R,u_L".into(),
        )
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut idx = [usize::MAX; 6];
    for (k, (what, aliases)) in COLUMNS.iter().enumerate() {
        match aliases
            .iter()
            .find_map(|a| names.iter().position(|n| n == a))
        {
            Some(i) => idx[k] = i,
            None if *what == "theta_ref" => {}
            None => {
                return Err(err(
                    Some(hl + 1),
                    format!(
                        "header has no column '{}' (or '{}'): a flight log needs t, theta, y_g, u_R and u_L",
                        aliases[0], aliases[1]
                    ),
                ));
            }
        }
    }
    let safety = names.iter().position(|n| *n == "safety");
    let mut cols: [Vec<f64>; 6] = Default::default();
    let mut armed = Vec::new();
    let mut line_no = Vec::new();
    for (i, l) in lines {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(err(
                Some(i + 1),
                format!("{} fields, the header has {}", cells.len(), names.len()),
            ));
        }
        for (k, c) in cols.iter_mut().enumerate() {
            if idx[k] == usize::MAX {
                continue;
            }
            let cell = cells[idx[k]];
            let v = if cell.is_empty() || cell.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                cell.parse::<f64>().map_err(|_| {
                    err(
                        Some(i + 1),
                        format!("column '{}': '{cell}' is not a number", names[idx[k]]),
                    )
                })?
            };
            c.push(v);
        }
        if let Some(s) = safety {
            armed.push(cells[s] == "ARMED");
        }
        line_no.push(i + 1);
    }
    if line_no.is_empty() {
        return Err(err(Some(hl + 1), "no data rows after the header".into()));
    }
    let [t, theta_ref, theta, y_g, u_r, u_l] = cols;
    Ok(FlightLog {
        flight: Flight {
            name: name.to_string(),
            t,
            theta_ref,
            theta,
            y_g,
            u_r,
            u_l,
            lines: line_no,
        },
        armed: safety.map(|_| armed),
    })
}

/// Reads a flight CSV.
pub fn read(path: &Path) -> Result<FlightLog, FlightFileError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| FlightFileError {
        path: name.clone(),
        line: None,
        msg: e.to_string(),
    })?;
    parse(&text, &name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_and_export_layouts_read_the_same_columns() {
        let run = "t,theta_ref,theta,theta_hat,y_a,y_g,u,u_R,u_L\n0,0,1,1,1,2,0.5,50.5,49.5\n0.0243,0,1.5,1,1,2,,50.5,49.5\n";
        let r = parse(run, "run.csv").expect("run");
        assert_eq!(r.flight.theta, vec![1.0, 1.5]);
        assert_eq!(r.flight.u_r, vec![50.5, 50.5]);
        assert!(r.armed.is_none());
        assert_eq!(r.flight.lines, vec![2, 3]);
        let exp = "t_s,seq,theta_ref_deg,theta_deg,theta_hat_deg,y_a_deg,y_g_dps,u,u_r,u_l,safety\n\
                   0,0,0,1,1,1,2,0,0,0,DISARMED\n0.0243,1,0,1,1,1,2,0.5,50.5,49.5,ARMED\n";
        let e = parse(exp, "rec.csv").expect("export");
        assert_eq!(e.armed, Some(vec![false, true]));
        assert_eq!(e.flight.u_l, vec![0.0, 49.5]);
    }

    #[test]
    fn bad_files_name_the_line() {
        let e = parse("t,theta,y_g,u_R\n", "x.csv").unwrap_err().to_string();
        assert!(e.contains("no column 'u_L'"), "{e}");
        let e = parse("t,theta,y_g,u_R,u_L\n0,1,2,x,4\n", "x.csv")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "x.csv:2: column 'u_R': 'x' is not a number");
        // A lost sample is NaN here and an error of the flight's check, with its line.
        let f = parse("t,theta,y_g,u_R,u_L\n0,1,2,NaN,4\n", "x.csv").expect("read");
        assert!(f.flight.u_r[0].is_nan());
    }
}
