//! An aggregative game file's `[player_params]`: formulas of `i`, `N`
//! and the params, or a CSV of one row per player.

use super::tables::Raw;
use super::MAX_CSV_BYTES;
use crate::aggregative::variable;
use crate::formula;

/// `[player_params]`: names, and per player `[i, values...]`.
pub(super) fn player_params(
    raw: &Raw,
    n: usize,
    d: usize,
    read: &dyn Fn(&str) -> Result<String, String>,
) -> Result<(Vec<String>, Vec<f64>), String> {
    let mut names: Vec<String> = Vec::new();
    let mut columns: Vec<Vec<f64>> = Vec::new();
    let reserved = |k: &str| {
        k == "t"
            || k == "i"
            || k == "N"
            || variable(k, d, &[]).is_some()
            || raw.params.contains_key(k)
    };
    if let Some(csv) = raw.player_params.get("csv") {
        let Some(path) = csv.as_str() else {
            return Err("[player_params] `csv` must be a file name (a string)".into());
        };
        let text = read(path).map_err(|e| format!("[player_params] csv = \"{path}\": {e}"))?;
        let (cols, rows) = parse_csv(&text, n).map_err(|e| format!("{path}: {e}"))?;
        for (name, col) in cols.into_iter().zip(rows) {
            if reserved(&name) {
                return Err(format!(
                    "{path}: column `{name}`: a player param must not be named t, i, N, like a strategy or like a param"
                ));
            }
            if raw.player_params.contains_key(&name) {
                return Err(format!(
                    "[player_params] `{name}` is given both in {path} and as a formula"
                ));
            }
            names.push(name);
            columns.push(col);
        }
    }
    let formulas: Vec<(&String, &toml::Value)> = raw
        .player_params
        .iter()
        .filter(|(k, _)| k.as_str() != "csv")
        .collect();
    let constant = |name: &str| match name {
        "N" => Some(n as f64),
        _ => raw.params.get(name).copied(),
    };
    for (k, v) in formulas {
        if reserved(k) {
            return Err(format!(
                "[player_params] `{k}`: a player param must not be named t, i, N, like a strategy or like a param"
            ));
        }
        let text = match v {
            toml::Value::String(s) => s.clone(),
            toml::Value::Float(f) => format!("{f:e}"),
            toml::Value::Integer(i) => i.to_string(),
            other => {
                return Err(format!(
                    "[player_params] `{k}` = {other}: must be a formula (a string) or a number"
                ))
            }
        };
        let var = |name: &str| (name == "i").then_some(0);
        let p = formula::parse(&text, &var, &constant)
            .map_err(|e| {
                format!(
                    "[player_params] `{k}`: {e}{}",
                    if e.message.contains("unknown variable") {
                        " (a player param reads i, N and the params)"
                    } else {
                        ""
                    }
                )
            })?
            .compile();
        let mut regs = vec![0.0; p.depth().max(1)];
        let mut col = Vec::with_capacity(n);
        for i in 0..n {
            let v = p.eval(0.0, &[i as f64], &mut regs);
            if !v.is_finite() {
                return Err(format!(
                    "[player_params] `{k}` is {v} for player {i}: a player param must be finite"
                ));
            }
            col.push(v);
        }
        names.push(k.clone());
        columns.push(col);
    }
    let p = 1 + names.len();
    let mut pvars = vec![0.0; n * p];
    for i in 0..n {
        pvars[i * p] = i as f64;
        for (c, col) in columns.iter().enumerate() {
            pvars[i * p + 1 + c] = col[i];
        }
    }
    Ok((names, pvars))
}

/// A CSV of player params: a header naming them, then one row per
/// player in player order.
pub(super) fn parse_csv(text: &str, n: usize) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    if text.len() > MAX_CSV_BYTES {
        return Err(format!(
            "{} bytes, over the limit of {MAX_CSV_BYTES}",
            text.len()
        ));
    }
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err("empty: a header row naming the player params comes first".into());
    };
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    for (c, name) in names.iter().enumerate() {
        let ident = !name.is_empty()
            && name.chars().all(|ch| ch.is_alphanumeric() || ch == '_')
            && !name.starts_with(|ch: char| ch.is_ascii_digit());
        if !ident {
            return Err(format!(
                "header column {}: `{name}` is not a name (letters, digits and _)",
                c + 1
            ));
        }
        if names[..c].contains(name) {
            return Err(format!("header: `{name}` named twice"));
        }
    }
    let mut cols = vec![Vec::with_capacity(n); names.len()];
    let mut rows = 0;
    for (line, l) in lines {
        if rows == n {
            return Err(format!("line {}: more rows than the {n} players", line + 1));
        }
        let cells: Vec<&str> = l.split(',').collect();
        if cells.len() != names.len() {
            return Err(format!(
                "line {}: {} cells, the header names {}",
                line + 1,
                cells.len(),
                names.len()
            ));
        }
        for (c, cell) in cells.iter().enumerate() {
            let v: f64 = cell.trim().parse().map_err(|_| {
                format!(
                    "line {}, column `{}`: `{}` is not a number",
                    line + 1,
                    names[c],
                    cell.trim()
                )
            })?;
            if !v.is_finite() {
                return Err(format!(
                    "line {}, column `{}`: {v} is not finite",
                    line + 1,
                    names[c]
                ));
            }
            cols[c].push(v);
        }
        rows += 1;
    }
    if rows != n {
        return Err(format!("{rows} rows, one per player needs {n}"));
    }
    Ok((names, cols))
}
