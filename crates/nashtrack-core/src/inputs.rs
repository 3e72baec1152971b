//! Inputs: named signals a game file's costs read (docs/inputs.md).
//!
//! A game file declares them (`[[input]]`, with the players whose costs
//! read them and a default formula of `t`); a recording (`--inputs
//! FILE.csv`) gives their values over time. The value at an instant `t` is
//! the linear interpolation of the recording at `t`, held at the first or
//! last row outside it; an input the recording has no column for keeps its
//! default. Both are pure functions of `t`, so every process of a run that
//! holds the same game and the same recording computes the same bits.

use crate::formula::Program;

/// The longest recording accepted, in rows.
pub const MAX_ROWS: usize = 10_000_000;

/// One declared input.
#[derive(Clone, Debug)]
pub struct Input {
    /// Its name in the formulas.
    pub name: String,
    /// The players whose costs read it, sorted.
    pub players: Vec<usize>,
    /// Its value before (or without) a recorded one: a formula of `t`.
    pub default: Program,
}

/// Values of some inputs over time, as recorded: a header `t,<name>,...`
/// and rows by strictly increasing `t`.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The file, as given (for errors and summaries).
    pub file: String,
    /// The names, in the header's order.
    pub names: Vec<String>,
    /// The instants.
    t: Vec<f64>,
    /// Row-major: `values[r * names.len() + c]`.
    values: Vec<f64>,
}

impl Recording {
    /// Parses a recording; errors name the file and the line.
    pub fn parse(file: &str, text: &str) -> Result<Recording, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(n, l)| (n + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(format!(
                "{file}: empty: a recording starts with a header `t,<input>,...`"
            ));
        };
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        if names.first().map(String::as_str) != Some("t") || names.len() < 2 {
            return Err(format!(
                "{file}: line {hline}: the header must be `t,<input>,...`, got `{}`",
                shorten(header)
            ));
        }
        let names = names[1..].to_vec();
        for (c, name) in names.iter().enumerate() {
            if name.is_empty() {
                return Err(format!(
                    "{file}: line {hline}: column {} has no name",
                    c + 2
                ));
            }
            if names[..c].contains(name) {
                return Err(format!(
                    "{file}: line {hline}: `{name}` is in the header twice"
                ));
            }
        }
        let mut t = Vec::new();
        let mut values = Vec::new();
        for (line, row) in lines {
            if t.len() == MAX_ROWS {
                return Err(format!(
                    "{file}: line {line}: more than {MAX_ROWS} rows, the limit"
                ));
            }
            let fields: Vec<&str> = row.split(',').map(str::trim).collect();
            if fields.len() != names.len() + 1 {
                return Err(format!(
                    "{file}: line {line}: {} fields, the header has {}",
                    fields.len(),
                    names.len() + 1
                ));
            }
            let mut nums = Vec::with_capacity(fields.len());
            for (c, f) in fields.iter().enumerate() {
                let what = if c == 0 { "t" } else { names[c - 1].as_str() };
                match f.parse::<f64>() {
                    Ok(v) if v.is_finite() => nums.push(v),
                    _ => {
                        return Err(format!(
                            "{file}: line {line}: `{what}` = `{}` is not a finite number",
                            shorten(f)
                        ))
                    }
                }
            }
            if let Some(&last) = t.last() {
                if nums[0] <= last {
                    return Err(format!(
                        "{file}: line {line}: t = {} does not increase (the row before has t = {last})",
                        nums[0]
                    ));
                }
            }
            t.push(nums[0]);
            values.extend_from_slice(&nums[1..]);
        }
        if t.is_empty() {
            return Err(format!("{file}: no rows after the header"));
        }
        Ok(Recording {
            file: file.to_string(),
            names,
            t,
            values,
        })
    }

    /// Rows recorded.
    pub fn rows(&self) -> usize {
        self.t.len()
    }

    /// The first and last instants recorded.
    pub fn span(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// Column `c` at `t`: the linear interpolation between the rows around
    /// `t`, the first or last row's value outside them.
    pub fn at(&self, c: usize, t: f64) -> f64 {
        let w = self.names.len();
        let last = self.t.len() - 1;
        // The first row at or after t.
        let r = self.t.partition_point(|&s| s < t);
        if r == 0 {
            return self.values[c];
        }
        if r > last {
            return self.values[last * w + c];
        }
        let (t0, t1) = (self.t[r - 1], self.t[r]);
        let (v0, v1) = (self.values[(r - 1) * w + c], self.values[r * w + c]);
        if t == t1 {
            return v1;
        }
        let w = (t - t0) / (t1 - t0);
        let v = v0 + (v1 - v0) * w;
        if v.is_finite() {
            return v;
        }
        // Two finite values of opposite signs past half the f64 range
        // (-1.7e308 and 1.7e308): their difference overflows, while the
        // weighted mean, between them, does not (issue 38). Times are
        // halved for the same reason. Every other row keeps its bits.
        let w = (t / 2.0 - t0 / 2.0) / (t1 / 2.0 - t0 / 2.0);
        v0 * (1.0 - w) + v1 * w
    }
}

fn shorten(s: &str) -> String {
    match s.char_indices().nth(40) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s.to_string(),
    }
}

/// A game's inputs and where their values come from.
#[derive(Clone, Debug)]
pub struct Inputs {
    /// The declared inputs, in the file's order.
    pub declared: Vec<Input>,
    /// The recording, and for each declared input its column there.
    recorded: Option<(std::sync::Arc<Recording>, Vec<Option<usize>>)>,
    /// Live values (`--inputs live`): set per instant by the driver.
    live: Option<std::sync::Arc<std::sync::Mutex<Live>>>,
}

/// How many instants of live values are kept.
const LIVE_KEPT: usize = 64;

/// Live values by instant, newest last: `(t, values)`, a NaN value for an
/// input that has none (its default stands in).
#[derive(Debug, Default)]
struct Live {
    by_t: std::collections::VecDeque<(f64, Vec<f64>)>,
}

impl Inputs {
    /// Declared inputs, every one at its default.
    pub fn new(declared: Vec<Input>) -> Inputs {
        Inputs {
            declared,
            recorded: None,
            live: None,
        }
    }

    /// The same inputs with live values (`--inputs live`): until the
    /// driver sets values for an instant ([`Inputs::set_live`]), every
    /// input has its default.
    pub fn live(&self) -> Inputs {
        Inputs {
            declared: self.declared.clone(),
            recorded: None,
            live: Some(Default::default()),
        }
    }

    /// Whether values are live.
    pub fn is_live(&self) -> bool {
        self.live.is_some()
    }

    /// Live values at instant `t` (one per declared input, NaN for one
    /// without a value: its default stands in). An instant set twice
    /// keeps the values it was first given, so every reader of an input at
    /// an instant reads the same; a later call only fills in inputs it had
    /// no value for (the players of one host share a game, and each is
    /// sent only the inputs it reads: the first one's tick must not leave
    /// the second's inputs at their defaults).
    pub fn set_live(&self, t: f64, values: &[f64]) {
        let Some(live) = &self.live else {
            return;
        };
        let mut live = live.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, v)) = live
            .by_t
            .iter_mut()
            .find(|(s, _)| s.to_bits() == t.to_bits())
        {
            for (o, x) in v.iter_mut().zip(values) {
                if o.is_nan() {
                    *o = *x;
                }
            }
            return;
        }
        let mut v = vec![f64::NAN; self.declared.len()];
        for (o, x) in v.iter_mut().zip(values) {
            *o = *x;
        }
        if live.by_t.len() == LIVE_KEPT {
            live.by_t.pop_front();
        }
        live.by_t.push_back((t, v));
    }

    /// The same inputs read from `rec`. Every column of the recording must
    /// be a declared input; a declared input without a column keeps its
    /// default.
    pub fn recorded(&self, rec: std::sync::Arc<Recording>) -> Result<Inputs, String> {
        for name in &rec.names {
            if !self.declared.iter().any(|i| &i.name == name) {
                let known: Vec<&str> = self.declared.iter().map(|i| i.name.as_str()).collect();
                return Err(format!(
                    "{}: `{name}` in the header is not an input of the game (its inputs: {})",
                    rec.file,
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ));
            }
        }
        let columns = self
            .declared
            .iter()
            .map(|i| rec.names.iter().position(|n| n == &i.name))
            .collect();
        Ok(Inputs {
            declared: self.declared.clone(),
            recorded: Some((rec, columns)),
            live: None,
        })
    }

    /// How many inputs are declared.
    pub fn len(&self) -> usize {
        self.declared.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.declared.is_empty()
    }

    /// The recording read, if any.
    pub fn recording(&self) -> Option<&Recording> {
        self.recorded.as_ref().map(|(r, _)| r.as_ref())
    }

    /// Every input's value at `t` into `out` (`len()` entries); `stack`
    /// is scratch for the default formulas.
    pub fn values_at(&self, t: f64, out: &mut [f64], stack: &mut Vec<f64>) {
        // Live: the values set for `t`, else the latest set before it.
        let live = self
            .live
            .as_ref()
            .map(|l| l.lock().unwrap_or_else(|e| e.into_inner()));
        let set = live.as_ref().and_then(|l| {
            l.by_t
                .iter()
                .rev()
                .find(|(s, _)| s.to_bits() == t.to_bits())
                .or_else(|| l.by_t.iter().rev().find(|(s, _)| *s <= t))
                .map(|(_, v)| v.as_slice())
        });
        for (k, (input, o)) in self.declared.iter().zip(out.iter_mut()).enumerate() {
            let column = self.recorded.as_ref().and_then(|(r, c)| Some((r, c[k]?)));
            let live = set.map(|v| v[k]).filter(|v| !v.is_nan());
            *o = match (column, live) {
                (_, Some(v)) => v,
                (Some((rec, c)), None) => rec.at(c, t),
                (None, None) => {
                    let depth = input.default.depth().max(1);
                    if stack.len() < depth {
                        stack.resize(depth, 0.0);
                    }
                    input.default.eval(t, &[], stack)
                }
            };
        }
    }
}

impl Inputs {
    /// Every input's value at `t` and where it comes from, for messages:
    /// `c = -1 (r.csv)`, `s = 0 (its default)`, `u = 2 (live)`.
    pub fn describe_at(&self, t: f64, stack: &mut Vec<f64>) -> String {
        let mut v = vec![0.0; self.declared.len()];
        self.values_at(t, &mut v, stack);
        let from = |k: usize| match (&self.recorded, &self.live) {
            (_, Some(_)) => "live".to_string(),
            (Some((r, c)), None) if c[k].is_some() => r.file.clone(),
            _ => "its default".to_string(),
        };
        let all: Vec<String> = self
            .declared
            .iter()
            .zip(&v)
            .enumerate()
            .map(|(k, (i, v))| format!("{} = {} ({})", i.name, crate::numbers::shown(*v), from(k)))
            .collect();
        all.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// Any text is a recording or refused with its file and line;
        /// every value read from an accepted one is finite and within the
        /// recorded range of its column.
        #[test]
        fn any_text_is_read_or_refused_and_never_panics(
            text in "(t,[a-c]{1,2}(,[a-c])?\n)?([-0-9.e,NaIfinx ]{0,12}\n){0,8}",
            t in -10.0..10.0f64,
        ) {
            match Recording::parse("r.csv", &text) {
                Err(e) => prop_assert!(e.starts_with("r.csv: "), "{e}"),
                Ok(r) => {
                    for c in 0..r.names.len() {
                        let v = r.at(c, t);
                        let col: Vec<f64> = (0..r.rows()).map(|k| r.values[k * r.names.len() + c]).collect();
                        let lo = col.iter().copied().fold(f64::INFINITY, f64::min);
                        let hi = col.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        if hi - lo < f64::INFINITY {
                            let slack = 1e-9 * lo.abs().max(hi.abs()).max(1.0);
                            prop_assert!(v >= lo - slack && v <= hi + slack, "{v} outside [{lo}, {hi}]");
                        }
                    }
                }
            }
        }

        /// Issue 38: two finite recorded values from anywhere in the f64
        /// range (opposite signs past half of it included), at any two
        /// finite instants, interpolate to a finite value between them at
        /// every instant (was inf for -1.7e308 and 1.7e308).
        #[test]
        fn interpolation_stays_finite_and_between_the_rows(
            v0 in any::<f64>().prop_filter("finite", |v| v.is_finite()),
            v1 in any::<f64>().prop_filter("finite", |v| v.is_finite()),
            ta in any::<f64>().prop_filter("finite", |v| v.is_finite()),
            tb in any::<f64>().prop_filter("finite", |v| v.is_finite()),
            w in 0.0..=1.0f64,
        ) {
            let (t0, t1) = (ta.min(tb), ta.max(tb));
            prop_assume!(t0 < t1);
            let r = Recording::parse("r.csv", &format!("t,s\n{t0:e},{v0:e}\n{t1:e},{v1:e}\n")).unwrap();
            for t in [t0, t1, t0 + (t1 - t0) * w, t0 * (1.0 - w) + t1 * w] {
                let v = r.at(0, t);
                let (lo, hi) = (v0.min(v1), v0.max(v1));
                let slack = 1e-12 * lo.abs().max(hi.abs());
                prop_assert!(v.is_finite() && v >= lo - slack && v <= hi + slack, "at {t:e}: {v:e} outside [{lo:e}, {hi:e}]");
            }
        }
    }

    #[test]
    fn values_interpolate_and_hold_at_the_ends() {
        let r = Recording::parse("r.csv", "t,a,b\n0,1,10\n1,3,10\n# a note\n\n3,3,-2\n").unwrap();
        assert_eq!(r.rows(), 3);
        assert_eq!(r.at(0, -5.0), 1.0);
        assert_eq!(r.at(0, 0.0), 1.0);
        assert_eq!(r.at(0, 0.5), 2.0);
        assert_eq!(r.at(0, 1.0), 3.0);
        assert_eq!(r.at(1, 2.0), 4.0);
        assert_eq!(r.at(1, 3.0), -2.0);
        assert_eq!(r.at(1, 1e9), -2.0);
        // A row's own instant gives its value to the bit.
        let v = 0.1f64.sin();
        let r = Recording::parse(
            "r.csv",
            &format!("t,s\n0,0\n0.30000000000000004,{v:?}\n1,5\n"),
        )
        .unwrap();
        assert_eq!(r.at(0, 3.0 * 0.1).to_bits(), v.to_bits());
    }

    #[test]
    fn bad_recordings_name_the_file_and_the_line() {
        let cases = [
            ("", "r.csv: empty"),
            (
                "s,t\n0,1\n",
                "r.csv: line 1: the header must be `t,<input>,...`",
            ),
            ("t\n0\n", "r.csv: line 1: the header must be"),
            (
                "t,s,s\n0,1,2\n",
                "r.csv: line 1: `s` is in the header twice",
            ),
            ("t,s,\n0,1,2\n", "r.csv: line 1: column 3 has no name"),
            ("t,s\n", "r.csv: no rows after the header"),
            ("t,s\n0,1\n1\n", "r.csv: line 3: 1 fields, the header has 2"),
            (
                "t,s\n0,1\n1,x\n",
                "r.csv: line 3: `s` = `x` is not a finite number",
            ),
            (
                "t,s\n0,1\n1,inf\n",
                "r.csv: line 3: `s` = `inf` is not a finite number",
            ),
            (
                "t,s\n0,1\nNaN,1\n",
                "r.csv: line 3: `t` = `NaN` is not a finite number",
            ),
            ("t,s\n0,1\n0,2\n", "r.csv: line 3: t = 0 does not increase"),
            (
                "t,s\n1,1\n\n0.5,2\n",
                "r.csv: line 4: t = 0.5 does not increase",
            ),
        ];
        for (text, want) in cases {
            let got = Recording::parse("r.csv", text).unwrap_err();
            assert!(got.starts_with(want), "{text:?}: got {got}, want {want}");
        }
    }
}
