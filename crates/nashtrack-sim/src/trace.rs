//! The trace CSV: `k,t,tracking_error,consensus_error`, one row per tick,
//! then `violation` for a constrained game, then with `--trace-strategies`
//! `xstar_<i>_<c>` (the referee's `x*(t_k)`, player `i`, coordinate `c`)
//! and `x_<i>_<c>` (player `i`'s own block of its own report) for every
//! player and coordinate.
//!
//! Floats are written with Rust's shortest round-trip formatting, so a
//! trace read back gives the same bits and two traces can be compared
//! byte for byte.

use std::io::{self, BufRead, Write};

use nashtrack_core::{Row, Shape};

/// The header every trace starts with.
pub const HEADER: &str = "k,t,tracking_error,consensus_error";

/// The trace's optional columns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Columns {
    /// A `violation` column (constrained games).
    pub violation: bool,
    /// `xstar_<i>_<c>` and `x_<i>_<c>` columns for a game of this shape.
    pub strategies: Option<Shape>,
    /// `input_<name>` columns, the values of a game's inputs at each tick
    /// (docs/inputs.md).
    pub inputs: Vec<String>,
}

impl Columns {
    /// The header line.
    pub fn header(&self) -> String {
        self.names().join(",")
    }

    /// The columns' names, in order (the Python package's frames have the
    /// same).
    pub fn names(&self) -> Vec<String> {
        let mut h: Vec<String> = HEADER.split(',').map(str::to_string).collect();
        if self.violation {
            h.push("violation".into());
        }
        if let Some(shape) = self.strategies {
            for prefix in ["xstar", "x"] {
                for i in 0..shape.players {
                    for c in 0..shape.dim {
                        h.push(format!("{prefix}_{i}_{c}"));
                    }
                }
            }
        }
        for name in &self.inputs {
            h.push(format!("input_{name}"));
        }
        h
    }
}

/// Writes rows to any sink.
#[derive(Debug)]
pub struct TraceWriter<W: Write> {
    out: W,
    columns: Columns,
}

/// A number as a trace cell: [`nashtrack_core::numbers::exact`], the
/// shortest text that reads back as the same bits, in plain decimal
/// (`{}`, as every trace has always been written) when that is short, else
/// in exponent form (`1e-320`, not 322 characters of zeros).
struct Cell(f64);

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&nashtrack_core::numbers::exact(self.0))
    }
}

impl<W: Write> TraceWriter<W> {
    /// A writer of the plain trace format to `out`; writes the header.
    pub fn new(out: W) -> io::Result<Self> {
        Self::with_columns(out, Columns::default())
    }

    /// A writer with the optional `columns`; writes the header.
    pub fn with_columns(mut out: W, columns: Columns) -> io::Result<Self> {
        writeln!(out, "{}", columns.header())?;
        Ok(TraceWriter { out, columns })
    }

    /// Writes one row (a column the row has no value for is left empty).
    /// A row not written ([`Row::written`], `--report-every`) is skipped.
    pub fn write(&mut self, r: &Row) -> io::Result<()> {
        if !r.written {
            return Ok(());
        }
        write!(
            self.out,
            "{},{},{},{}",
            r.k,
            Cell(r.t),
            Cell(r.tracking_error),
            Cell(r.consensus_error)
        )?;
        if self.columns.violation {
            match r.violation {
                Some(v) => write!(self.out, ",{}", Cell(v))?,
                None => write!(self.out, ",")?,
            }
        }
        if let Some(shape) = self.columns.strategies {
            let want = 2 * shape.len();
            match r.strategies.as_deref().filter(|s| s.len() == want) {
                Some(s) => {
                    for &v in s {
                        write!(self.out, ",{}", Cell(v))?;
                    }
                }
                None => write!(self.out, "{}", ",".repeat(want))?,
            }
        }
        if !self.columns.inputs.is_empty() {
            let want = self.columns.inputs.len();
            match r.inputs.as_deref().filter(|v| v.len() == want) {
                Some(v) => {
                    for &v in v {
                        write!(self.out, ",{}", Cell(v))?;
                    }
                }
                None => write!(self.out, "{}", ",".repeat(want))?,
            }
        }
        writeln!(self.out)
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
    let violation_col = header.iter().position(|h| h == "violation");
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
        let violation = match violation_col.and_then(|c| record.get(c)) {
            Some(v) if !v.is_empty() => Some(v.parse::<f64>().map_err(|_| TraceError::Line {
                line,
                why: "violation is not a number".into(),
            })?),
            _ => None,
        };
        rows.push(Row {
            k: field(0)?.parse::<u64>().map_err(|_| TraceError::Line {
                line,
                why: "k is not an integer".into(),
            })?,
            t: num(1)?,
            tracking_error: num(2)?,
            consensus_error: num(3)?,
            violation,
            strategies: None,
            inputs: None,
            equilibrium_norm: None,
            written: true,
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
    proptest::proptest! {
        /// Every f64, from every bit pattern: its cell reads back as the
        /// same bits (NaN as a NaN), is at most 24 characters, and is the
        /// plain `{}` text whenever that is that short (so traces written
        /// before are written byte for byte the same).
        #[test]
        fn every_number_is_a_short_cell_that_reads_back_exactly(bits in proptest::num::u64::ANY) {
            let v = f64::from_bits(bits);
            let cell = super::Cell(v).to_string();
            proptest::prop_assert!(cell.len() <= 24, "{} is {} characters", cell, cell.len());
            let back: f64 = cell.parse().unwrap();
            proptest::prop_assert!(back.to_bits() == v.to_bits() || (v.is_nan() && back.is_nan()), "{}", cell);
            let plain = v.to_string();
            if plain.len() <= 24 {
                proptest::prop_assert_eq!(cell, plain);
            }
        }
    }

    #[test]
    fn extreme_cells_are_short() {
        assert_eq!(super::Cell(1e-320).to_string(), "1e-320");
        assert_eq!(super::Cell(1e300).to_string(), "1e300");
        assert_eq!(
            super::Cell(63.69137425656255).to_string(),
            "63.69137425656255"
        );
        assert_eq!(super::Cell(0.1).to_string(), "0.1");
    }

    use super::*;

    #[test]
    fn round_trips_bit_for_bit() {
        let rows = vec![
            Row {
                k: 0,
                t: 0.0,
                tracking_error: 1.0 / 3.0,
                consensus_error: 2f64.sqrt(),
                violation: None,
                strategies: None,
                inputs: None,
                equilibrium_norm: None,
                written: true,
            },
            Row {
                k: 1,
                t: 0.1,
                tracking_error: 1e-300,
                consensus_error: 12345.678,
                violation: None,
                strategies: None,
                inputs: None,
                equilibrium_norm: None,
                written: true,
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
