//! Reading thrust-test records (`tworotor identify`): header `t_s,pwm_r,pwm_l,theta_deg,y_g_dps`
//! and optionally `thrust_r`, `thrust_l`, the format the `Motors.RunThrustTest` stream and
//! `tworotor-client thrust-test` write. Columns are found by name in any order; other columns
//! are ignored; `y_g_dps` may be absent (the fit does not need the gyro).
//!
//! A malformed, missing or non-finite value is an error naming the file, the line and the
//! column, as in [`super::csv`]. Records are a few hundred rows, so this reader splits lines
//! plainly instead of using the sensor-log reader's chunked byte parser.

use super::csv::CsvError;
use std::path::Path;
use tworotor_core::ident::Record;

/// Columns every record must have.
pub const REQUIRED: [&str; 4] = ["t_s", "pwm_r", "pwm_l", "theta_deg"];
/// Columns read when present.
pub const OPTIONAL: [&str; 3] = ["y_g_dps", "thrust_r", "thrust_l"];

/// A parsed record with the file line (1-based) of each data row, so that an error about a
/// row can name its line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ThrustLog {
    /// The record.
    pub record: Record,
    /// File line of each data row.
    pub lines: Vec<usize>,
}

/// Parses a thrust-test record from text. `path` is only used in messages.
pub fn parse_thrust_test(text: &str, path: &Path) -> Result<ThrustLog, CsvError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let bad = |line: usize, msg: String| CsvError::Bad {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
        .filter(|(_, l)| !l.trim().is_empty());
    let (hline, header) = lines.next().ok_or_else(|| {
        bad(
            1,
            format!(
                "empty file: expected a header {}",
                REQUIRED.join(",") + ",y_g_dps"
            ),
        )
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    for (i, n) in names.iter().enumerate() {
        if !n.is_empty() && names[..i].contains(n) {
            return Err(bad(hline, format!("header names column '{n}' twice")));
        }
    }
    let find = |want: &str| names.iter().position(|n| *n == want);
    let mut idx = Vec::new();
    for want in REQUIRED {
        let i = find(want).ok_or_else(|| {
            bad(
                hline,
                format!(
                    "header has no column '{want}' (need {}; got {header})",
                    REQUIRED.join(",")
                ),
            )
        })?;
        idx.push((want, i));
    }
    for want in OPTIONAL {
        if let Some(i) = find(want) {
            idx.push((want, i));
        }
    }
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); idx.len()];
    let mut rows = Vec::new();
    for (line, l) in lines {
        let fields: Vec<&str> = l.split(',').collect();
        if fields.len() != names.len() {
            return Err(bad(
                line,
                format!(
                    "expected {} fields as in the header, found {}",
                    names.len(),
                    fields.len()
                ),
            ));
        }
        for (k, &(name, i)) in idx.iter().enumerate() {
            let s = fields[i].trim();
            let v: f64 = s
                .parse()
                .map_err(|_| bad(line, format!("column '{name}': '{s}' is not a number")))?;
            if !v.is_finite() {
                return Err(bad(
                    line,
                    format!("column '{name}': '{s}' is not a finite number"),
                ));
            }
            cols[k].push(v);
        }
        rows.push(line);
    }
    if rows.is_empty() {
        return Err(bad(hline, "no data rows after the header".into()));
    }
    let mut rec = Record::default();
    for ((name, _), c) in idx.into_iter().zip(cols) {
        match name {
            "t_s" => rec.t = c,
            "pwm_r" => rec.pwm_r = c,
            "pwm_l" => rec.pwm_l = c,
            "theta_deg" => rec.theta = c,
            "y_g_dps" => rec.gyro = Some(c),
            "thrust_r" => rec.thrust_r = Some(c),
            _ => rec.thrust_l = Some(c),
        }
    }
    Ok(ThrustLog {
        record: rec,
        lines: rows,
    })
}

/// Reads a thrust-test record from a file.
pub fn read_thrust_test(path: &Path) -> Result<ThrustLog, CsvError> {
    let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_thrust_test(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<ThrustLog, CsvError> {
        parse_thrust_test(s, Path::new("tt.csv"))
    }

    #[test]
    fn ident_csv_reads_columns_by_name_in_any_order() {
        let log = parse(
            "theta_deg,note,t_s,pwm_l,pwm_r,thrust_l\n\
             1.5,x,0,50,55,3\n\
             \n\
             2.5,y,0.0243,50,55,4\r\n",
        )
        .expect("log");
        let r = &log.record;
        assert_eq!(r.t, vec![0.0, 0.0243]);
        assert_eq!(r.pwm_r, vec![55.0, 55.0]);
        assert_eq!(r.pwm_l, vec![50.0, 50.0]);
        assert_eq!(r.theta, vec![1.5, 2.5]);
        assert_eq!(r.thrust_l, Some(vec![3.0, 4.0]));
        assert_eq!((r.gyro.as_ref(), r.thrust_r.as_ref()), (None, None));
        assert_eq!(log.lines, vec![2, 4]);
    }

    #[test]
    fn ident_csv_errors_name_line_and_column() {
        let h = "t_s,pwm_r,pwm_l,theta_deg,y_g_dps\n";
        let e = |s: &str| parse(s).unwrap_err().to_string();
        assert_eq!(
            e(&format!("{h}0,50,50,0,0\n1,50,abc,0,0\n")),
            "tt.csv:3: column 'pwm_l': 'abc' is not a number"
        );
        assert_eq!(
            e(&format!("{h}0,50,50,NaN,0\n")),
            "tt.csv:2: column 'theta_deg': 'NaN' is not a finite number"
        );
        assert!(e(&format!("{h}0,50,50,,0\n")).contains("column 'theta_deg': '' is not"));
        assert!(e(&format!("{h}0,50,50,0\n")).contains("tt.csv:2: expected 5 fields"));
        assert!(e("t_s,pwm_r,theta_deg\n0,1,2\n").contains("no column 'pwm_l'"));
        assert!(e("t_s,pwm_r,pwm_l,theta_deg,t_s\n").contains("'t_s' twice"));
        assert!(e(h).contains("no data rows"));
        assert!(e("").contains("empty file"));
    }
}
