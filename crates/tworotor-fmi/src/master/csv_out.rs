//! The run's CSV: a writer thread formats the rows while the master steps.

use crate::FmiError;
use std::io::Write;
use std::path::Path;

/// A CSV field: as is, or quoted (RFC 4180) when it holds a comma, a quote or a line break.
fn csv_cell(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

/// Rows per chunk handed to the formatting thread.
const CSV_CHUNK_ROWS: usize = 2048;

/// A CSV of the run: `time` and one column per output, numbers in shortest round-trip form.
///
/// The stepping thread only copies each row's numbers into a chunk; a second thread formats the
/// chunks (zmij: shortest round trip, like ryu but faster) and writes them, so formatting overlaps the stepping. A write error stops the
/// writer and is returned by the next `row` or by `finish`; nothing is dropped silently.
#[derive(Debug)]
pub struct CsvOut {
    tx: Option<std::sync::mpsc::SyncSender<(Vec<f64>, Vec<String>)>>,
    back: std::sync::mpsc::Receiver<Vec<f64>>,
    chunk: Vec<f64>,
    /// The text cells of the chunk's rows, `n_text` per row.
    texts: Vec<String>,
    n_text: usize,
    width: usize,
    writer: Option<std::thread::JoinHandle<Result<(), FmiError>>>,
    path: std::path::PathBuf,
}

impl CsvOut {
    /// Creates the file, writes the header (`time`, the numeric columns, then the text columns,
    /// CSV-quoted where needed) and starts the writer thread.
    pub fn create(path: &Path, names: &[String], text_names: &[String]) -> Result<Self, FmiError> {
        let err = |e: std::io::Error| FmiError::File {
            path: path.to_path_buf(),
            msg: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(err)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        let mut h = String::from("time");
        for n in names.iter().chain(text_names) {
            h.push(',');
            h.push_str(&csv_cell(n));
        }
        h.push('\n');
        w.write_all(h.as_bytes()).map_err(err)?;
        let width = names.len() + 1;
        let n_text = text_names.len();
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<f64>, Vec<String>)>(4);
        let (back_tx, back) = std::sync::mpsc::sync_channel::<Vec<f64>>(6);
        let p = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("csv-writer".into())
            .spawn(move || {
                let err = |e: std::io::Error| FmiError::File {
                    path: p.clone(),
                    msg: e.to_string(),
                };
                let mut text: Vec<u8> = Vec::with_capacity(CSV_CHUNK_ROWS * width * 20);
                let mut b = zmij::Buffer::new();
                for (chunk, cells) in rx {
                    text.clear();
                    for (k, row) in chunk.chunks_exact(width).enumerate() {
                        for (j, v) in row.iter().enumerate() {
                            if j > 0 {
                                text.push(b',');
                            }
                            text.extend_from_slice(b.format(*v).as_bytes());
                        }
                        for c in cells.iter().skip(k * n_text).take(n_text) {
                            text.push(b',');
                            text.extend_from_slice(csv_cell(c).as_bytes());
                        }
                        text.push(b'\n');
                    }
                    w.write_all(&text).map_err(err)?;
                    let _ = back_tx.try_send(chunk);
                }
                // Flushed and closed, not fsynced: a full disk shows at write time (the file
                // system reserves the space then), and an OS crash is not this file's concern.
                w.flush().map_err(err)
            })
            .map_err(|e| FmiError::Other(format!("cannot start the CSV writer: {e}")))?;
        Ok(CsvOut {
            tx: Some(tx),
            back,
            chunk: Vec::with_capacity(CSV_CHUNK_ROWS * width),
            texts: Vec::new(),
            n_text,
            width,
            writer: Some(writer),
            path: path.to_path_buf(),
        })
    }

    /// The writer's error after it stopped (or a generic one if it panicked).
    fn writer_error(&mut self) -> FmiError {
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            _ => FmiError::File {
                path: self.path.clone(),
                msg: "the CSV writer stopped".into(),
            },
        }
    }

    fn send(&mut self) -> Result<(), FmiError> {
        let next = self
            .back
            .try_recv()
            .map(|mut v| {
                v.clear();
                v
            })
            .unwrap_or_else(|_| Vec::with_capacity(CSV_CHUNK_ROWS * self.width));
        let full = std::mem::replace(&mut self.chunk, next);
        let cells = std::mem::take(&mut self.texts);
        let sent = self
            .tx
            .as_ref()
            .is_some_and(|tx| tx.send((full, cells)).is_ok());
        if sent {
            Ok(())
        } else {
            Err(self.writer_error())
        }
    }

    /// Appends one row: its time, numbers and text cells.
    pub fn row(&mut self, t: f64, vals: &[f64], cells: &[String]) -> Result<(), FmiError> {
        if vals.len() + 1 != self.width || cells.len() != self.n_text {
            return Err(FmiError::Other(format!(
                "CSV row of {} values and {} texts for {} numeric and {} text columns",
                vals.len() + 1,
                cells.len(),
                self.width,
                self.n_text
            )));
        }
        self.texts.extend_from_slice(cells);
        self.chunk.push(t);
        self.chunk.extend_from_slice(vals);
        if self.chunk.len() >= CSV_CHUNK_ROWS * self.width {
            self.send()?;
        }
        Ok(())
    }

    /// Writes what is left and flushes the file; a failure here (a full disk) is an error, not
    /// silently dropped.
    pub fn finish(mut self) -> Result<(), FmiError> {
        if !self.chunk.is_empty() {
            self.send()?;
        }
        self.tx = None;
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r,
            _ => Err(FmiError::File {
                path: self.path.clone(),
                msg: "the CSV writer panicked".into(),
            }),
        }
    }
}

impl Drop for CsvOut {
    fn drop(&mut self) {
        // Not finished (an error elsewhere): the rows of the last, partial chunk go to the
        // writer too, which writes everything it has and stops.
        if !self.chunk.is_empty() {
            let last = (
                std::mem::take(&mut self.chunk),
                std::mem::take(&mut self.texts),
            );
            if let Some(tx) = &self.tx {
                let _ = tx.send(last);
            }
        }
        self.tx = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_written_in_order_with_shortest_round_trip_numbers() {
        let p = std::env::temp_dir().join(format!("tworotor-csvout-{}.csv", std::process::id()));
        let names = vec!["a.x".to_string(), "b.y".to_string()];
        let mut c = CsvOut::create(&p, &names, &[]).expect("create");
        let n = 3 * CSV_CHUNK_ROWS + 17;
        for k in 0..n {
            let t = k as f64 * 0.0243;
            c.row(t, &[t.sin(), -1.0 / (k as f64 + 1.0)], &[])
                .expect("row");
        }
        c.finish().expect("finish");
        let text = std::fs::read_to_string(&p).expect("read");
        let _ = std::fs::remove_file(&p);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("time,a.x,b.y"));
        let mut count = 0;
        for (k, l) in lines.enumerate() {
            let v: Vec<f64> = l.split(',').map(|s| s.parse().expect("number")).collect();
            let t = k as f64 * 0.0243;
            assert_eq!(v, vec![t, t.sin(), -1.0 / (k as f64 + 1.0)], "row {k}");
            count += 1;
        }
        assert_eq!(count, n);
    }

    #[test]
    fn a_dropped_writer_keeps_every_row_of_its_last_chunk() {
        // An error elsewhere drops the CsvOut unfinished: the partial chunk is written too.
        let p = std::env::temp_dir().join(format!("tworotor-csvdrop-{}.csv", std::process::id()));
        let n = CSV_CHUNK_ROWS + 123;
        {
            let mut c = CsvOut::create(&p, &["x".to_string()], &[]).expect("create");
            for k in 0..n {
                c.row(k as f64, &[2.0 * k as f64], &[]).expect("row");
            }
        }
        let text = std::fs::read_to_string(&p).expect("read");
        let _ = std::fs::remove_file(&p);
        let rows: Vec<&str> = text.lines().skip(1).collect();
        assert_eq!(rows.len(), n);
        let last: Vec<f64> = rows[n - 1]
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        assert_eq!(last, [(n - 1) as f64, 2.0 * (n - 1) as f64]);
    }

    #[test]
    fn a_full_disk_is_an_error_naming_the_file() {
        let p = Path::new("/dev/full");
        if !p.exists() {
            return;
        }
        let mut c = match CsvOut::create(p, &["x".to_string()], &[]) {
            Ok(c) => c,
            Err(e) => {
                assert!(e.to_string().contains("/dev/full"), "{e}");
                return;
            }
        };
        let mut failed = None;
        for k in 0..20 * CSV_CHUNK_ROWS {
            if let Err(e) = c.row(k as f64, &[1.5], &[]) {
                failed = Some(e);
                break;
            }
        }
        let e = match failed {
            Some(e) => e,
            None => c.finish().expect_err("a full disk fails"),
        };
        assert!(e.to_string().contains("/dev/full"), "{e}");
    }

    #[test]
    fn a_row_of_the_wrong_width_is_refused() {
        let p = std::env::temp_dir().join(format!("tworotor-csvw-{}.csv", std::process::id()));
        let mut c = CsvOut::create(&p, &["x".to_string()], &[]).expect("create");
        assert!(c.row(0.0, &[1.0, 2.0], &[]).is_err());
        drop(c);
        let _ = std::fs::remove_file(&p);
    }
}
