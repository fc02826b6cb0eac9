//! Reading and writing the CSV logs: sensor logs with header `t,theta,y_a,y_g` (extra columns
//! are allowed, columns are found by name) and simulation runs.
//!
//! A malformed, missing or non-finite value is an error that names the file, the line and the
//! column; it is never read as zero.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use tworotor_core::sim::Sample;

/// A CSV problem, with its place.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {msg}")]
    Bad {
        path: PathBuf,
        line: usize,
        msg: String,
    },
}

/// A sensor log: encoder truth and the two sensors, sampled at a fixed period.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensorLog {
    /// Time (s).
    pub t: Vec<f64>,
    /// Encoder angle (deg).
    pub theta: Vec<f64>,
    /// Accelerometer inclination (deg).
    pub y_a: Vec<f64>,
    /// Gyro (deg/s).
    pub y_g: Vec<f64>,
}

impl SensorLog {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The mean sample period, (t_last - t_first)/(n - 1).
    pub fn mean_period(&self) -> Option<f64> {
        let n = self.t.len();
        (n >= 2).then(|| (self.t[n - 1] - self.t[0]) / (n - 1) as f64)
    }
}

/// Parses a sensor log from text. `path` is only used in messages.
pub fn parse_sensor_log(text: &str, path: &Path) -> Result<SensorLog, CsvError> {
    // A UTF-8 byte-order mark (spreadsheet exports) is not part of the first column's name.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let bad = |line: usize, msg: String| CsvError::Bad {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let mut lines = text.lines().enumerate();
    // (line number, text) of the first non-blank line.
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((i, l)) => break (i + 1, l),
            None => {
                return Err(bad(
                    1,
                    "empty file: expected a header t,theta,y_a,y_g".into(),
                ));
            }
        }
    };
    let names: Vec<&str> = header.1.split(',').map(|s| s.trim()).collect();
    let col = |want: &str| {
        names.iter().position(|n| *n == want).ok_or_else(|| {
            bad(
                header.0,
                format!(
                    "header has no column '{want}' (need t,theta,y_a,y_g; got {})",
                    header.1
                ),
            )
        })
    };
    let idx = [col("t")?, col("theta")?, col("y_a")?, col("y_g")?];
    // Which of the four values each column feeds, if any.
    let ncols = names.len();
    let mut slot = vec![usize::MAX; ncols];
    for (k, &c) in idx.iter().enumerate() {
        slot[c] = k;
    }
    let bytes = text.as_bytes();
    let body_start = text
        .split_inclusive('\n')
        .take(header.0)
        .map(str::len)
        .sum::<usize>();
    // Large logs are cut at line boundaries into one chunk per core and parsed in parallel.
    let threads = if bytes.len() - body_start > 4 << 20 {
        std::thread::available_parallelism().map_or(1, |n| n.get().min(8))
    } else {
        1
    };
    let mut cuts = vec![body_start];
    for k in 1..threads {
        let want = body_start + (bytes.len() - body_start) * k / threads;
        let prev = *cuts.last().unwrap_or(&body_start);
        let at = memchr::memchr(b'\n', &bytes[want.max(prev)..])
            .map_or(bytes.len(), |n| want.max(prev) + n + 1);
        cuts.push(at);
    }
    cuts.push(bytes.len());
    let chunks: Vec<&[u8]> = cuts.windows(2).map(|w| &bytes[w[0]..w[1]]).collect();
    let results: Vec<Result<SensorLog, (usize, String)>> = if chunks.len() == 1 {
        vec![parse_rows(chunks[0], &slot)]
    } else {
        std::thread::scope(|sc| {
            let hs: Vec<_> = chunks
                .iter()
                .map(|c| sc.spawn(|| parse_rows(c, &slot)))
                .collect();
            hs.into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err((0, "the CSV parser thread panicked".into())))
                })
                .collect()
        })
    };
    let mut log = SensorLog::default();
    let mut line_base = header.0;
    for (k, r) in results.into_iter().enumerate() {
        match r {
            Ok(mut part) => {
                if let (Some(&prev), Some(&first)) = (log.t.last(), part.t.first())
                    && first <= prev
                {
                    let line = line_base + 1 + first_data_line(chunks[k]);
                    return Err(bad(
                        line,
                        format!("column 't': {first} does not follow {prev} (time must increase)"),
                    ));
                }
                log.t.append(&mut part.t);
                log.theta.append(&mut part.theta);
                log.y_a.append(&mut part.y_a);
                log.y_g.append(&mut part.y_g);
            }
            Err((line, msg)) => return Err(bad(line_base + line, msg)),
        }
        line_base += memchr::memchr_iter(b'\n', chunks[k]).count();
    }
    if log.is_empty() {
        return Err(bad(header.0, "no data rows after the header".into()));
    }
    Ok(log)
}

/// Index (0-based) of the first non-blank line of a chunk.
fn first_data_line(chunk: &[u8]) -> usize {
    chunk
        .split(|&c| c == b'\n')
        .position(|l| l.iter().any(|&c| !matches!(c, b' ' | b'\t' | b'\r')))
        .unwrap_or(0)
}

/// Parses data rows; `slot[col]` says which of t, theta, y_a, y_g a column feeds. Errors carry
/// the 1-based line number within `bytes`.
fn parse_rows(bytes: &[u8], slot: &[usize]) -> Result<SensorLog, (usize, String)> {
    let want = ["t", "theta", "y_a", "y_g"];
    let ncols = slot.len();
    let mut log = SensorLog::default();
    let guess = bytes.len() / 40;
    for v in [&mut log.t, &mut log.theta, &mut log.y_a, &mut log.y_g] {
        v.reserve(guess);
    }
    let mut last_t = f64::NEG_INFINITY;
    let is_blank = |c: u8| c == b' ' || c == b'\t';
    let mut pos = 0usize;
    let mut line = 0usize;
    // One pass over the bytes: numbers are parsed in place (no per-line splitting).
    while pos < bytes.len() {
        line += 1;
        let bad = |msg: String| (line, msg);
        let eol = memchr::memchr(b'\n', &bytes[pos..]).map_or(bytes.len(), |n| pos + n);
        let mut row = &bytes[pos..eol];
        pos = eol + 1;
        if let Some((&b'\r', rest)) = row.split_last() {
            row = rest;
        }
        if row.iter().all(|&c| is_blank(c)) {
            continue;
        }
        let mut v = [0.0; 4];
        let mut col = 0usize;
        let mut i = 0usize;
        loop {
            if col >= ncols {
                return Err(bad(format!(
                    "expected {ncols} fields as in the header, found more"
                )));
            }
            while i < row.len() && is_blank(row[i]) {
                i += 1;
            }
            let k = slot[col];
            let field_end = if k == usize::MAX {
                memchr::memchr(b',', &row[i..]).map_or(row.len(), |n| i + n)
            } else {
                // Parse in place; the number must run up to blanks and the next comma.
                // fast-float2 parses the grammar of `str::parse` at several times its speed.
                let parsed = fast_float2::parse_partial::<f64, _>(&row[i..]);
                let mut end = i + parsed.as_ref().map_or(0, |p| p.1);
                let num_end = end;
                while end < row.len() && is_blank(row[end]) {
                    end += 1;
                }
                let clean = end == row.len() || row[end] == b',';
                let field_end = if clean {
                    end
                } else {
                    memchr::memchr(b',', &row[i..]).map_or(row.len(), |n| i + n)
                };
                let shown = || {
                    String::from_utf8_lossy(&row[i..field_end])
                        .trim()
                        .to_string()
                };
                let x = match parsed {
                    Ok((x, _)) if clean && num_end > i => x,
                    _ => {
                        return Err(bad(format!(
                            "column '{}': '{}' is not a number",
                            want[k],
                            shown()
                        )));
                    }
                };
                if !x.is_finite() {
                    return Err(bad(format!(
                        "column '{}': '{}' is not a finite number",
                        want[k],
                        shown()
                    )));
                }
                v[k] = x;
                field_end
            };
            col += 1;
            if field_end >= row.len() {
                break;
            }
            i = field_end + 1;
        }
        if col != ncols {
            return Err(bad(format!(
                "expected {ncols} fields as in the header, found {col}"
            )));
        }
        if v[0] <= last_t {
            return Err(bad(format!(
                "column 't': {} does not follow {} (time must increase)",
                v[0], last_t
            )));
        }
        last_t = v[0];
        log.t.push(v[0]);
        log.theta.push(v[1]);
        log.y_a.push(v[2]);
        log.y_g.push(v[3]);
    }
    Ok(log)
}

/// Reads a sensor log from a file.
pub fn read_sensor_log(path: &Path) -> Result<SensorLog, CsvError> {
    let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_sensor_log(&text, path)
}

fn create(path: &Path) -> Result<std::io::BufWriter<std::fs::File>, CsvError> {
    std::fs::File::create(path)
        .map(|f| std::io::BufWriter::with_capacity(1 << 16, f))
        .map_err(|source| CsvError::Io {
            path: path.to_path_buf(),
            source,
        })
}

/// Writes a table: a header and rows of numbers, shortest round-trip formatting.
pub fn write_table<'a>(
    path: &Path,
    header: &[&str],
    rows: impl Iterator<Item = &'a [f64]>,
) -> Result<(), CsvError> {
    let io = |source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut w = create(path)?;
    let mut line = String::with_capacity(256);
    line.push_str(&header.join(","));
    line.push('\n');
    for row in rows {
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            let _ = write!(line, "{v}");
        }
        line.push('\n');
        if line.len() > 1 << 15 {
            w.write_all(line.as_bytes()).map_err(io)?;
            line.clear();
        }
    }
    w.write_all(line.as_bytes()).map_err(io)?;
    w.flush().map_err(io)
}

/// The columns of a simulation run.
pub const RUN_HEADER: [&str; 9] = [
    "t",
    "theta_ref",
    "theta",
    "theta_hat",
    "y_a",
    "y_g",
    "u",
    "u_R",
    "u_L",
];

/// One sample's cells in [`RUN_HEADER`] order (the CSV's row, and the Python module's columns).
pub fn run_row(s: &Sample) -> [f64; 9] {
    [
        s.t,
        s.theta_ref,
        s.theta,
        s.theta_hat,
        s.y_a,
        s.y_g,
        s.u,
        s.u_r,
        s.u_l,
    ]
}

/// Writes a simulation run with [`RUN_HEADER`] columns.
pub fn write_run(path: &Path, samples: &[Sample]) -> Result<(), CsvError> {
    let rows: Vec<[f64; 9]> = samples.iter().map(run_row).collect();
    write_table(path, &RUN_HEADER, rows.iter().map(|r| &r[..]))
}

/// Writes a sensor log (`t,theta,y_a,y_g`).
pub fn write_sensor_log(path: &Path, samples: &[Sample]) -> Result<(), CsvError> {
    let rows: Vec<[f64; 4]> = samples
        .iter()
        .map(|s| [s.t, s.theta, s.y_a, s.y_g])
        .collect();
    write_table(
        path,
        &["t", "theta", "y_a", "y_g"],
        rows.iter().map(|r| &r[..]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<SensorLog, CsvError> {
        parse_sensor_log(s, Path::new("x.csv"))
    }

    #[test]
    fn reads_by_column_name() {
        let log = parse("y_g,t,extra,theta,y_a\n1,0,9,2,3\n4,0.5,9,5,6\n").expect("log");
        assert_eq!(log.t, vec![0.0, 0.5]);
        assert_eq!(log.theta, vec![2.0, 5.0]);
        assert_eq!(log.y_a, vec![3.0, 6.0]);
        assert_eq!(log.y_g, vec![1.0, 4.0]);
        assert_eq!(log.mean_period(), Some(0.5));
    }

    #[test]
    fn large_logs_parse_in_chunks_with_true_line_numbers() {
        let mut text = String::from("t,theta,y_a,y_g\n");
        let n = 200_000;
        for k in 0..n {
            text.push_str(&format!(
                "{},{},{},{}\n",
                k,
                k as f64 * 0.5,
                -(k as f64),
                1e-3 * k as f64
            ));
        }
        let log = parse(&text).expect("log");
        assert_eq!(log.len(), n);
        assert!(log.t.iter().enumerate().all(|(k, &t)| t == k as f64));
        assert_eq!(log.theta[n - 1], (n - 1) as f64 * 0.5);
        // A bad value near the end is reported at its own line (header is line 1).
        let bad_at = n - 10;
        let broken = text.replacen(&format!("\n{bad_at},"), &format!("\n{bad_at},x"), 1);
        let e = parse(&broken).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("x.csv:{}: column 'theta'", bad_at + 2)),
            "{e}"
        );
        // Time going backwards across any chunk boundary is caught.
        let back = text.replacen(&format!("\n{},", n / 2), "\n3,", 1);
        let e = parse(&back).unwrap_err().to_string();
        assert!(e.contains("time must increase"), "{e}");
    }

    #[test]
    fn byte_order_mark_is_ignored() {
        let log = parse("\u{feff}t,theta,y_a,y_g\n0,1,2,3\n").expect("log");
        assert_eq!(log.theta, vec![1.0]);
    }

    #[test]
    fn crlf_blank_lines_and_spaces_are_tolerated() {
        let log = parse("\n t , theta,y_a,y_g\r\n0, 1 ,2,3\r\n\r\n1,4,5, 6\r\n").expect("log");
        assert_eq!(log.t, vec![0.0, 1.0]);
        assert_eq!(log.theta, vec![1.0, 4.0]);
        assert_eq!(log.y_g, vec![3.0, 6.0]);
        let e = parse("t,theta,y_a,y_g\n0,0,0,0,9\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.csv:2: expected 4 fields"), "{e}");
        let e = parse("t,theta,y_a,y_g\n0,0,0,1e\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("'1e' is not a number"), "{e}");
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = parse("t,theta,y_a,y_g\n0,0,0,0\n1,0,abc,0\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "x.csv:3: column 'y_a': 'abc' is not a number");
        let e = parse("t,theta,y_a,y_g\n0,0,0,0\n1,0,,0\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.csv:3: column 'y_a'"), "{e}");
        let e = parse("t,theta,y_a,y_g\n0,NaN,0,0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a finite number"), "{e}");
        let e = parse("t,theta,y_a,y_g\n0,0,0\n").unwrap_err().to_string();
        assert!(e.contains("expected 4 fields"), "{e}");
        let e = parse("t,theta,y_a\n").unwrap_err().to_string();
        assert!(e.contains("no column 'y_g'"), "{e}");
        let e = parse("t,theta,y_a,y_g\n1,0,0,0\n1,0,0,0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("time must increase"), "{e}");
        assert!(parse("").is_err());
        assert!(
            parse("t,theta,y_a,y_g\n")
                .unwrap_err()
                .to_string()
                .contains("no data")
        );
    }
}
