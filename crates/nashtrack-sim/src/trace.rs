//! The trace CSV: `k,t,tracking_error,consensus_error`, one row per tick.
//!
//! Floats are written with Rust's shortest round-trip formatting, so a
//! trace read back gives the same bits and two traces can be compared
//! byte for byte.

use std::io::{self, BufRead, Write};

use nashtrack_core::Row;

/// The header every trace starts with.
pub const HEADER: &str = "k,t,tracking_error,consensus_error";

/// Writes rows to any sink.
#[derive(Debug)]
pub struct TraceWriter<W: Write> {
    out: W,
}

impl<W: Write> TraceWriter<W> {
    /// A writer of the trace format to `out`; writes the header.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{HEADER}")?;
        Ok(TraceWriter { out })
    }

    /// Writes one row.
    pub fn write(&mut self, r: &Row) -> io::Result<()> {
        writeln!(
            self.out,
            "{},{},{},{}",
            r.k, r.t, r.tracking_error, r.consensus_error
        )
    }

    /// Flushes and hands back the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Why a trace could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The trace cannot be read.
    #[error("io: {0}")]
    Io(#[from] io::Error),
    /// The header is not the trace format's.
    #[error("line 1: expected a header starting with `{HEADER}`")]
    Header,
    #[error("line {line}: {why}")]
    /// A line does not read.
    Line {
        /// Its number.
        line: usize,
        /// What is wrong.
        why: String,
    },
}

/// Reads a trace written by any driver (extra columns are ignored).
pub fn read(input: impl BufRead) -> Result<Vec<Row>, TraceError> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(input);
    let header = r.headers().map_err(|e| csv_error(e, 1))?;
    let want: Vec<&str> = HEADER.split(',').collect();
    if header.len() < want.len() || header.iter().zip(&want).any(|(a, b)| a != *b) {
        return Err(TraceError::Header);
    }
    let mut rows = Vec::new();
    for (n, record) in r.records().enumerate() {
        let line = n + 2;
        let record = record.map_err(|e| csv_error(e, line))?;
        if record.iter().all(|f| f.is_empty()) {
            continue;
        }
        let field = |i: usize| {
            record
                .get(i)
                .filter(|f| !f.is_empty())
                .ok_or_else(|| TraceError::Line {
                    line,
                    why: format!("missing {}", want[i]),
                })
        };
        let num = |i: usize| -> Result<f64, TraceError> {
            field(i)?.parse::<f64>().map_err(|_| TraceError::Line {
                line,
                why: format!("{} is not a number", want[i]),
            })
        };
        rows.push(Row {
            k: field(0)?.parse::<u64>().map_err(|_| TraceError::Line {
                line,
                why: "k is not an integer".into(),
            })?,
            t: num(1)?,
            tracking_error: num(2)?,
            consensus_error: num(3)?,
        });
    }
    Ok(rows)
}

fn csv_error(e: csv::Error, line: usize) -> TraceError {
    // For people: csv's Debug form (`Utf8 { pos: Some(Position { ..`)
    // is not.
    let why = match e.kind() {
        csv::ErrorKind::Utf8 { .. } => "not UTF-8 text".to_string(),
        csv::ErrorKind::UnequalLengths { .. } => "a row with too few fields".to_string(),
        _ => e.to_string(),
    };
    match e.into_kind() {
        csv::ErrorKind::Io(e) => TraceError::Io(e),
        _ => TraceError::Line { line, why },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_bit_for_bit() {
        let rows = vec![
            Row {
                k: 0,
                t: 0.0,
                tracking_error: 1.0 / 3.0,
                consensus_error: 2f64.sqrt(),
            },
            Row {
                k: 1,
                t: 0.1,
                tracking_error: 1e-300,
                consensus_error: 12345.678,
            },
        ];
        let mut w = TraceWriter::new(Vec::new()).unwrap();
        for r in &rows {
            w.write(r).unwrap();
        }
        let bytes = w.finish().unwrap();
        assert!(bytes.starts_with(b"k,t,tracking_error,consensus_error\n"));
        let back = read(&bytes[..]).unwrap();
        assert_eq!(back, rows);
    }

    #[test]
    fn malformed_traces_name_the_line() {
        assert!(matches!(read(&b"a,b\n"[..]), Err(TraceError::Header)));
        let e = read(&b"k,t,tracking_error,consensus_error\n0,0,1,1\n1,x,1,1\n"[..]).unwrap_err();
        assert_eq!(e.to_string(), "line 3: t is not a number");
    }
}
