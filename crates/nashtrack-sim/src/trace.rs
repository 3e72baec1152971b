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
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{HEADER}")?;
        Ok(TraceWriter { out })
    }

    pub fn write(&mut self, r: &Row) -> io::Result<()> {
        writeln!(
            self.out,
            "{},{},{},{}",
            r.k, r.t, r.tracking_error, r.consensus_error
        )
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Why a trace could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("io: {0}")]
    Io(#[from] io::Error),
    #[error("line 1: expected a header starting with `{HEADER}`")]
    Header,
    #[error("line {line}: {why}")]
    Line { line: usize, why: String },
}

/// Reads a trace written by any driver (extra columns are ignored).
pub fn read(input: impl BufRead) -> Result<Vec<Row>, TraceError> {
    let mut lines = input.lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    if !header.starts_with(HEADER) {
        return Err(TraceError::Header);
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |why: &str| TraceError::Line {
            line: n + 2,
            why: why.to_string(),
        };
        let mut f = line.split(',');
        let mut next = |name: &str| f.next().ok_or_else(|| bad(&format!("missing {name}")));
        let k = next("k")?
            .trim()
            .parse::<u64>()
            .map_err(|_| bad("k is not an integer"))?;
        let mut num = |name: &str| -> Result<f64, TraceError> {
            next(name)?
                .trim()
                .parse::<f64>()
                .map_err(|_| bad(&format!("{name} is not a number")))
        };
        let t = num("t")?;
        let tracking_error = num("tracking_error")?;
        let consensus_error = num("consensus_error")?;
        rows.push(Row {
            k,
            t,
            tracking_error,
            consensus_error,
        });
    }
    Ok(rows)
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
