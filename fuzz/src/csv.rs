//! Fuzz target `csv_reader`: the sensor-log reader (`tworotor estimate`, `io::csv`) and the
//! thrust-test reader (`tworotor identify`, `io::thrust`) on arbitrary text, and the motor
//! identification on every thrust test that parses.
//!
//! Neither reader may panic. Beyond that:
//! - The sensor-log reader parses numbers in place with its own byte scanner; it is checked
//!   against a plain reference reader written here from its documented contract (columns by
//!   name, fields split at commas, blanks around numbers, `str::parse` grammar, finite values,
//!   increasing time). Both must accept the same logs with bit-identical values, and refuse the
//!   same logs at the same line.
//! - The thrust-test reader's result must hold what `identify` relies on: equal column lengths,
//!   finite values, one increasing file line per row. Its errors name the file and a line that
//!   exists.
//! - `ident::identify` on a parsed record never panics; a fit it returns has finite a and b, and
//!   a row it names in an error is a row of the record.

use crate::bytes::costly;
use std::path::Path;
use std::sync::atomic::AtomicUsize;
use tworotor_core::ident::{self, IdentConfig};
use tworotor_io::csv::{CsvError, SensorLog, parse_sensor_log};
use tworotor_io::thrust::{OPTIONAL, REQUIRED, parse_thrust_test};

const FILE: &str = "fuzz.csv";
/// Records longer than this are not identified (the fit's cost grows with the rows).
const MAX_IDENT_ROWS: usize = 400;
/// Records long enough to be fitted that the stable driver identifies per process (a fit to
/// the angle takes 0.1 s in a debug build).
const STABLE_FITS: usize = 12;
static FITS: AtomicUsize = AtomicUsize::new(0);

pub fn run(data: &[u8]) {
    // The readers take text; bytes that are not UTF-8 reach them as the lossy conversion does.
    let lossy;
    let text = match std::str::from_utf8(data) {
        Ok(t) => t,
        Err(_) => {
            lossy = String::from_utf8_lossy(data);
            &lossy
        }
    };
    sensor_log(text);
    thrust_test(text);
}

/// Line and message of a `Bad` error; panics on any other kind (text has no I/O).
fn bad_line(e: &CsvError) -> usize {
    let shown = e.to_string();
    assert!(
        shown.starts_with(&format!("{FILE}:")),
        "error without the file: {shown}"
    );
    match e {
        CsvError::Bad { line, .. } => *line,
        CsvError::Io { .. } => panic!("I/O error from text: {shown}"),
    }
}

fn sensor_log(text: &str) {
    let got = parse_sensor_log(text, Path::new(FILE));
    let want = reference_sensor_log(text);
    match (&got, &want) {
        (Ok(g), Ok(w)) => {
            for (name, a, b) in [
                ("t", &g.t, &w.t),
                ("theta", &g.theta, &w.theta),
                ("y_a", &g.y_a, &w.y_a),
                ("y_g", &g.y_g, &w.y_g),
            ] {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(a),
                    bits(b),
                    "column {name}: {a:?} but the reference reads {b:?}"
                );
            }
            let n = g.len();
            assert!(n > 0, "an accepted log has rows");
            assert!(g.t.windows(2).all(|w| w[0] < w[1]), "time increases");
        }
        (Err(e), Err((line, why))) => {
            assert_eq!(
                bad_line(e),
                *line,
                "{e} but the reference refuses line {line}: {why}"
            );
        }
        (Ok(g), Err((line, why))) => panic!(
            "accepted {} rows that the reference refuses at line {line}: {why}",
            g.len()
        ),
        (Err(e), Ok(w)) => panic!("{e}, but the reference reads {} rows", w.len()),
    }
}

/// The sensor-log format read the plain way: split into lines and fields, parse with
/// `str::parse`. Errors are (line, reason).
fn reference_sensor_log(text: &str) -> Result<SensorLog, (usize, String)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // Lines end at '\n', with one '\r' before it dropped; a last line may lack its '\n'.
    let mut lines: Vec<&str> = text.split('\n').collect();
    if lines.last() == Some(&"") {
        lines.pop();
    }
    let lines: Vec<&str> = lines
        .iter()
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .collect();
    let Some(h) = lines.iter().position(|l| !l.trim().is_empty()) else {
        return Err((1, "empty".into()));
    };
    let names: Vec<&str> = lines[h].split(',').map(str::trim).collect();
    let mut idx = [0usize; 4];
    for (k, want) in ["t", "theta", "y_a", "y_g"].iter().enumerate() {
        idx[k] = names
            .iter()
            .position(|n| n == want)
            .ok_or((h + 1, format!("no column {want}")))?;
    }
    let mut log = SensorLog::default();
    let blank = |c: char| c == ' ' || c == '\t';
    for (i, l) in lines.iter().enumerate().skip(h + 1) {
        let line = i + 1;
        if l.chars().all(blank) {
            continue;
        }
        let fields: Vec<&str> = l.split(',').collect();
        if fields.len() != names.len() {
            return Err((line, format!("{} fields", fields.len())));
        }
        let mut v = [0.0; 4];
        for (k, &c) in idx.iter().enumerate() {
            let s = fields[c].trim_matches(blank);
            v[k] = match s.parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                _ => return Err((line, format!("'{s}' is not a finite number"))),
            };
        }
        if log.t.last().is_some_and(|&last| v[0] <= last) {
            return Err((line, "time does not increase".into()));
        }
        log.t.push(v[0]);
        log.theta.push(v[1]);
        log.y_a.push(v[2]);
        log.y_g.push(v[3]);
    }
    if log.is_empty() {
        return Err((h + 1, "no rows".into()));
    }
    Ok(log)
}

fn thrust_test(text: &str) {
    let nlines = text.lines().count().max(1);
    let log = match parse_thrust_test(text, Path::new(FILE)) {
        Ok(log) => log,
        Err(e) => {
            let line = bad_line(&e);
            assert!(
                (1..=nlines).contains(&line),
                "{e}: the text has {nlines} lines"
            );
            return;
        }
    };
    let r = &log.record;
    let n = log.lines.len();
    assert!(n > 0, "an accepted record has rows");
    assert!(
        log.lines.windows(2).all(|w| w[0] < w[1])
            && log.lines[0] >= 2
            && log.lines[n - 1] <= nlines,
        "row lines {:?} for a text of {nlines} lines",
        log.lines
    );
    let mut cols = vec![&r.t, &r.pwm_r, &r.pwm_l, &r.theta];
    cols.extend([&r.gyro, &r.thrust_r, &r.thrust_l].into_iter().flatten());
    assert!(cols.len() >= REQUIRED.len() && cols.len() <= REQUIRED.len() + OPTIONAL.len());
    for c in &cols {
        assert_eq!(c.len(), n, "every column has one value per row");
        assert!(c.iter().all(|v| v.is_finite()), "values are finite: {c:?}");
    }
    if n > MAX_IDENT_ROWS || (n >= ident::MIN_SAMPLES && !costly(&FITS, STABLE_FITS)) {
        return;
    }
    match ident::identify(r, &IdentConfig::default()) {
        Ok(f) => assert!(
            f.a.is_finite() && f.b.is_finite(),
            "identify returned a = {}, b = {}",
            f.a,
            f.b
        ),
        Err(e) => {
            if let Some(row) = e.row() {
                assert!(row < n, "error names data row {row} of {n}: {e}");
            }
        }
    }
}

/// A thrust test: a hold at base PWM, then a step of the right motor, with the angle of the
/// motor model (a = 0.0109, b = 0.0327, J = 0.0131, l = 0.26, as the default rig) integrated
/// in the text itself, so that the record is one `identify` can fit.
fn thrust_record(rows: usize, with_thrust: bool) -> String {
    let (a, b, j, l, ts) = (0.0109, 0.0327, 0.0131, 0.26, 0.0243);
    let mut s = String::from("t_s,pwm_r,pwm_l,theta_deg,y_g_dps");
    if with_thrust {
        s.push_str(",thrust_r,thrust_l");
    }
    s.push('\n');
    let (mut d, mut w, mut th) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..rows {
        let ur = if k >= rows / 4 { 60.0 } else { 50.0 };
        let t = k as f64 * ts;
        s.push_str(&format!("{t:.4},{ur},50,{th:.6},{w:.6}"));
        if with_thrust {
            s.push_str(&format!(
                ",{:.6},{:.6}",
                50.0 * b * j / a + d,
                50.0 * b * j / a
            ));
        }
        s.push('\n');
        // Euler steps of D' = -(a/J) D + b (u_R - u_L), theta'' = (l/J) D (deg units).
        for _ in 0..10 {
            let h = ts / 10.0;
            d += h * (-(a / j) * d + b * (ur - 50.0));
            w += h * (l / j) * d * 57.3;
            th += h * w;
        }
    }
    s
}

/// Valid logs and records of both formats (and a few near misses), for the corpus and the
/// stable run.
pub fn seeds() -> Vec<Vec<u8>> {
    let mut v: Vec<String> = vec![
        "t,theta,y_a,y_g\n0,0,0.1,-0.2\n0.0243,0.5,0.4,20\n0.0486,1,1.2,19.5\n".into(),
        "\u{feff}y_g, t ,extra,theta,y_a\r\n1e-3,0,x,1,2\r\n\r\n-4.5E+1,.5,,2.,3\r\n".into(),
        "\n\n t,theta,y_a,y_g\n 1 , 2 , 3 , 4 \n2,+3,-4,inf\n".into(),
        "t,theta,y_a,y_g\n0,1,2,3\n0,1,2,3\n".into(),
        "t_s,pwm_r,pwm_l,theta_deg,y_g_dps\n0,50,50,0,0\n0.0243,60,50,0.01,0.3\n".into(),
        "theta_deg,note,t_s,pwm_l,pwm_r,thrust_l\n1.5,x,0,50,55,3\n\n2.5,y,0.0243,50,55,4\r\n"
            .into(),
    ];
    v.push(thrust_record(32, false));
    v.push(thrust_record(40, true));
    v.into_iter().map(String::into_bytes).collect()
}
