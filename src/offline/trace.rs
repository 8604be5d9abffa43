//! A closed-loop trace: time, set point, speed, command and disturbance, as CSV
//! with the header `t,r,y,u,d` (seconds, m/s, m/s, plant units, disturbance units).

use std::io::{BufRead, Write};
use std::path::Path;

/// One closed-loop run, sampled.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// A name for legends (the file stem, or what the user gave).
    pub label: String,
    /// Time, s.
    pub t: Vec<f64>,
    /// Set point, m/s.
    pub r: Vec<f64>,
    /// Speed, m/s.
    pub y: Vec<f64>,
    /// Controller output before any disturbance is added, plant units.
    pub u: Vec<f64>,
    /// Disturbance (input: plant units; output: m/s).
    pub d: Vec<f64>,
}

/// Why a trace could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// I/O failed; the path is named.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The content is not a trace CSV; the line is named.
    #[error("{path}:{line}: {what}")]
    Format {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        what: String,
    },
}

/// The CSV header.
pub const HEADER: &str = "t,r,y,u,d";

impl Trace {
    /// Appends one sample.
    pub fn push(&mut self, t: f64, r: f64, y: f64, u: f64, d: f64) {
        self.t.push(t);
        self.r.push(r);
        self.y.push(y);
        self.u.push(u);
        self.d.push(d);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Writes the CSV (header, then one row per sample, full f64 precision).
    pub fn write_csv(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "{HEADER}")?;
        for k in 0..self.len() {
            write_row(
                &mut w, self.t[k], self.r[k], self.y[k], self.u[k], self.d[k],
            )?;
        }
        w.flush()
    }

    /// Writes the CSV to `path`.
    pub fn save(&self, path: &Path) -> Result<(), TraceError> {
        let io = |source| TraceError::Io {
            path: path.display().to_string(),
            source,
        };
        let f = std::fs::File::create(path).map_err(io)?;
        self.write_csv(std::io::BufWriter::new(f)).map_err(io)
    }

    /// Reads a CSV with at least the columns t, y (r, u, d optional, in any order).
    pub fn read_csv(r: impl BufRead, path: &str) -> Result<Trace, TraceError> {
        let fmt = |line: usize, what: String| TraceError::Format {
            path: path.to_string(),
            line,
            what,
        };
        let mut lines = r.lines();
        let header = match lines.next() {
            Some(h) => h.map_err(|source| TraceError::Io {
                path: path.to_string(),
                source,
            })?,
            None => {
                return Err(fmt(
                    1,
                    "empty file, expected a header like t,r,y,u,d".into(),
                ))
            }
        };
        let cols: Vec<&str> = header.trim().split(',').map(str::trim).collect();
        let find = |name: &str| cols.iter().position(|c| *c == name);
        let (Some(it), Some(iy)) = (find("t"), find("y")) else {
            return Err(fmt(
                1,
                format!("header '{}' lacks the columns t and y", header.trim()),
            ));
        };
        let (ir, iu, id) = (find("r"), find("u"), find("d"));
        let mut tr = Trace {
            label: Path::new(path)
                .file_stem()
                .map_or_else(|| path.to_string(), |s| s.to_string_lossy().into_owned()),
            ..Trace::default()
        };
        for (k, line) in lines.enumerate() {
            let line = line.map_err(|source| TraceError::Io {
                path: path.to_string(),
                source,
            })?;
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != cols.len() {
                return Err(fmt(
                    k + 2,
                    format!("{} cells, the header has {}", cells.len(), cols.len()),
                ));
            }
            let num = |i: Option<usize>| -> Result<f64, TraceError> {
                match i {
                    None => Ok(f64::NAN),
                    Some(i) => cells[i].trim().parse::<f64>().map_err(|_| {
                        fmt(
                            k + 2,
                            format!(
                                "'{}' in column {} is not a number",
                                cells[i].trim(),
                                cols[i]
                            ),
                        )
                    }),
                }
            };
            tr.push(num(Some(it))?, num(ir)?, num(Some(iy))?, num(iu)?, num(id)?);
        }
        Ok(tr)
    }

    /// Reads a trace CSV file.
    pub fn load(path: &Path) -> Result<Trace, TraceError> {
        let f = std::fs::File::open(path).map_err(|source| TraceError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Trace::read_csv(std::io::BufReader::new(f), &path.display().to_string())
    }
}

fn write_row(w: &mut impl Write, t: f64, r: f64, y: f64, u: f64, d: f64) -> std::io::Result<()> {
    writeln!(w, "{t},{r},{y},{u},{d}")
}

/// A trace CSV written a row at a time, so a run of any length needs no memory for its
/// samples. The rows are those [`Trace::write_csv`] writes.
pub struct CsvWriter {
    path: String,
    w: std::io::BufWriter<std::fs::File>,
}

impl CsvWriter {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path) -> Result<CsvWriter, TraceError> {
        let name = path.display().to_string();
        let f = std::fs::File::create(path).map_err(|source| TraceError::Io {
            path: name.clone(),
            source,
        })?;
        let mut w = CsvWriter {
            path: name,
            w: std::io::BufWriter::new(f),
        };
        let r = writeln!(w.w, "{HEADER}");
        r.map_err(|e| w.io(e))?;
        Ok(w)
    }

    fn io(&self, source: std::io::Error) -> TraceError {
        TraceError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Appends one sample.
    pub fn push(&mut self, t: f64, r: f64, y: f64, u: f64, d: f64) -> Result<(), TraceError> {
        write_row(&mut self.w, t, r, y, u, d).map_err(|e| self.io(e))
    }

    /// Flushes the file; a write error that the buffer held back shows here.
    pub fn finish(mut self) -> Result<(), TraceError> {
        let r = self.w.flush();
        r.map_err(|e| self.io(e))
    }
}

impl Trace {
    /// A trace from a simulation run.
    pub fn from_sim(o: &crate::imc::simulate::SimOutput, label: &str) -> Trace {
        Trace {
            label: label.to_string(),
            t: o.t.clone(),
            r: o.r.clone(),
            y: o.y.clone(),
            u: o.u.clone(),
            d: o.d.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let mut t = Trace::default();
        t.push(0.0, 1.0, 0.1, -0.458, 0.0);
        t.push(0.01, 1.0, 1.0 / 3.0, 1e-17, 1.0);
        let mut buf = Vec::new();
        t.write_csv(&mut buf).unwrap();
        let back = Trace::read_csv(&buf[..], "x.csv").unwrap();
        assert_eq!(back.y, t.y);
        assert_eq!(back.u, t.u);
        assert_eq!(back.label, "x");
    }

    #[test]
    fn the_streamed_csv_is_the_stored_one() {
        let mut t = Trace::default();
        t.push(0.0, 1.0, 0.1, -0.458, 0.0);
        t.push(0.01, 1.0, 1.0 / 3.0, 1e-17, f64::NAN);
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
        t.save(&a).unwrap();
        let mut w = CsvWriter::create(&b).unwrap();
        for k in 0..t.len() {
            w.push(t.t[k], t.r[k], t.y[k], t.u[k], t.d[k]).unwrap();
        }
        w.finish().unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let e = CsvWriter::create(Path::new("/nonexistent/x.csv"))
            .err()
            .unwrap();
        assert!(e.to_string().starts_with("/nonexistent/x.csv: "), "{e}");
    }

    #[test]
    fn bad_rows_name_the_line() {
        let e = Trace::read_csv(&b"t,y\n0,1\n0.1,zz\n"[..], "a.csv").unwrap_err();
        assert_eq!(e.to_string(), "a.csv:3: 'zz' in column y is not a number");
        let e = Trace::read_csv(&b"a,b\n"[..], "a.csv").unwrap_err();
        assert!(e.to_string().contains("lacks the columns t and y"));
    }
}
