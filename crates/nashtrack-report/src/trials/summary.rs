//! The summary of trials: a mean and a 95 % interval per setting, a table
//! and a figure.

use super::*;

/// Mean and 95 % interval of one setting over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// The setting, seed left out.
    pub settings: Vec<String>,
    /// Runs of the setting.
    pub seeds: usize,
    /// Seeds whose run did not finish.
    pub failed: usize,
    /// Prediction rounds plus correction steps.
    pub exchanges_per_tick: u32,
    /// The tail-mean tracking error.
    pub tail_mean: Estimate,
    /// The final consensus error.
    pub final_consensus: Estimate,
}

/// A sample mean with the half-width of its 95 % Student-t interval
/// (`NaN` with fewer than two values, or when a value is not finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The mean.
    pub mean: f64,
    /// Half the width of the 95 % interval.
    pub half_width: f64,
}

impl Estimate {
    /// The mean and interval of `values`.
    pub fn of(values: &[f64]) -> Estimate {
        let n = values.len();
        if n == 0 {
            return Estimate {
                mean: f64::NAN,
                half_width: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Estimate {
                mean,
                half_width: f64::NAN,
            };
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        Estimate {
            mean,
            half_width: t_975(n - 1) * (var / n as f64).sqrt(),
        }
    }

    /// `mean ± half` in three significant digits.
    pub fn show(&self) -> String {
        match self.half_width.is_finite() {
            true => format!("{:.3e} ± {:.2e}", self.mean, self.half_width),
            false => format!("{:.3e}", self.mean),
        }
    }
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom.
pub fn t_975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        31..=60 => 2.042 - (df - 30) as f64 * (2.042 - 2.000) / 30.0,
        61..=120 => 2.000 - (df - 60) as f64 * (2.000 - 1.980) / 60.0,
        _ => 1.960,
    }
}

/// Groups rows by setting (seed left out), in first-seen order.
pub fn summarise(rows: &[TrialRow]) -> Vec<Group> {
    let seed_col = SETTING_COLUMNS.len() - 1;
    let mut order: Vec<Vec<String>> = Vec::new();
    let mut by: BTreeMap<Vec<String>, Vec<&TrialRow>> = BTreeMap::new();
    for r in rows {
        let mut key = r.settings.clone();
        key.remove(seed_col);
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        by.entry(key).or_default().push(r);
    }
    order
        .into_iter()
        .map(|key| {
            let rs = &by[&key];
            let ok: Vec<&&TrialRow> = rs.iter().filter(|r| r.status.is_ok()).collect();
            let tails: Vec<f64> = ok.iter().map(|r| r.tail_mean).collect();
            let cons: Vec<f64> = ok.iter().map(|r| r.final_consensus).collect();
            Group {
                exchanges_per_tick: rs[0].exchanges_per_tick,
                seeds: rs.len(),
                failed: rs.len() - ok.len(),
                tail_mean: Estimate::of(&tails),
                final_consensus: Estimate::of(&cons),
                settings: key,
            }
        })
        .collect()
}

/// The columns (seed left out) whose values differ between groups.
fn varying_columns(groups: &[Group]) -> Vec<usize> {
    let n = SETTING_COLUMNS.len() - 1;
    (0..n)
        .filter(|&c| {
            groups
                .iter()
                .any(|g| g.settings[c] != groups[0].settings[c])
        })
        .collect()
}

/// A group's label: its varying settings, `key=value` joined by spaces.
fn label(g: &Group, varying: &[usize]) -> String {
    let l: Vec<String> = varying
        .iter()
        .map(|&c| format!("{}={}", SETTING_COLUMNS[c], g.settings[c]))
        .collect();
    if l.is_empty() {
        "all".into()
    } else {
        l.join(" ")
    }
}

/// For every setting of the columns other than `over`, the group with the
/// lowest mean tail error over the values of `over` (a run that failed or
/// whose error is not finite never wins), in first-seen order.
pub fn best_over(groups: &[Group], over: &[usize]) -> Vec<Group> {
    let mut best: Vec<Group> = Vec::new();
    let key = |g: &Group| -> Vec<String> {
        let mut k = g.settings.clone();
        for &c in over {
            k[c].clear();
        }
        k
    };
    let score = |g: &Group| match g.failed == 0 && g.tail_mean.mean.is_finite() {
        true => g.tail_mean.mean,
        false => f64::INFINITY,
    };
    for g in groups {
        match best.iter_mut().find(|b| key(b) == key(g)) {
            Some(b) if score(g) < score(b) => *b = g.clone(),
            Some(_) => {}
            None => best.push(g.clone()),
        }
    }
    best
}

/// The table rows of `groups`, labelled by the `varying` columns.
fn table(groups: &[Group], varying: &[usize]) -> String {
    let mut text = String::from(
        "| setting | exchanges/tick | seeds | failed | tail error | final consensus error |\n|---|---:|---:|---:|---|---|\n",
    );
    for g in groups {
        text += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            label(g, varying),
            g.exchanges_per_tick,
            g.seeds,
            g.failed,
            g.tail_mean.show(),
            g.final_consensus.show()
        );
    }
    text
}

/// Writes the summary: a Markdown table of every setting's mean and 95 %
/// interval, and a figure (`<stem>.svg`, `<stem>.png` next to it) of the
/// tail error against exchanges per tick, one line per setting of the
/// other varying columns. With `best` columns (e.g. `q`), the figure and a
/// second table keep only the best value of those columns per setting of
/// the others. Returns the files written.
pub fn write_summary(
    rows: &[TrialRow],
    md: &Path,
    best: &[String],
) -> Result<Vec<PathBuf>, TrialsError> {
    let groups = summarise(rows);
    let varying = varying_columns(&groups);
    let mut over = Vec::new();
    for b in best {
        match SETTING_COLUMNS.iter().position(|c| c == b) {
            Some(c) if c + 1 < SETTING_COLUMNS.len() => over.push(c),
            _ => {
                return Err(TrialsError::Output {
                    path: md.display().to_string(),
                    why: format!(
                        "cannot take the best over `{b}`: not a setting column (seed excluded)"
                    ),
                })
            }
        }
    }
    let shown = match over.is_empty() {
        true => groups.clone(),
        false => best_over(&groups, &over),
    };
    let line_cols: Vec<usize> = varying
        .iter()
        .copied()
        .filter(|c| !over.contains(c))
        .collect();
    let stem = md.with_extension("");
    let mut files = Vec::new();
    let figure = stem.file_name().map(|s| s.to_string_lossy().to_string());
    if !groups.is_empty() {
        files.extend(figures::render(&tail_figure(&shown, &line_cols), &stem)?);
    }
    let mut text = String::from("# Trials\n\n");
    if let Some(g) = groups.first() {
        let fixed: Vec<String> = (0..SETTING_COLUMNS.len() - 1)
            .filter(|c| !varying.contains(c) && !g.settings[*c].is_empty())
            .map(|c| format!("{} = {}", SETTING_COLUMNS[c], g.settings[c]))
            .collect();
        text += &format!("Fixed: {}.\n\n", fixed.join(", "));
    }
    text += "Tail error: the mean tracking error over k >= ticks/2, averaged over seeds, with the half-width of a 95 % Student-t interval.\n\n";
    if !over.is_empty() {
        let names: Vec<&str> = over.iter().map(|&c| SETTING_COLUMNS[c]).collect();
        text += &format!("## Best over {}\n\n", names.join(", "));
        text += &table(&shown, &varying);
        text += "\n## Every setting\n\n";
    }
    text += &table(&groups, &varying);
    if let Some(f) = figure {
        text += &format!("\n![tail error against exchanges per tick]({f}.svg)\n");
    }
    std::fs::write(md, text).map_err(|e| TrialsError::Output {
        path: md.display().to_string(),
        why: e.to_string(),
    })?;
    files.push(md.to_path_buf());
    Ok(files)
}

/// Tail error against exchanges per tick, one line per setting of the
/// varying columns other than `tau` (mean, and dashed lines at the 95 %
/// interval's ends).
fn tail_figure(groups: &[Group], varying: &[usize]) -> Lines {
    let tau = SETTING_COLUMNS.iter().position(|c| *c == "tau");
    let others: Vec<usize> = varying
        .iter()
        .copied()
        .filter(|c| Some(*c) != tau)
        .collect();
    // Per line: its name and (exchanges, mean, half-width) points.
    type Points = Vec<(f64, f64, f64)>;
    let mut lines: Vec<(String, Points)> = Vec::new();
    for g in groups {
        if !(g.tail_mean.mean.is_finite() && g.tail_mean.mean > 0.0) {
            continue;
        }
        let name = label(g, &others);
        let point = (
            g.exchanges_per_tick as f64,
            g.tail_mean.mean,
            g.tail_mean.half_width,
        );
        match lines.iter_mut().find(|(n, _)| *n == name) {
            Some((_, pts)) => pts.push(point),
            None => lines.push((name, vec![point])),
        }
    }
    let mut series = Vec::new();
    for (i, (name, mut pts)) in lines.into_iter().enumerate() {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let c = figures::colour(i);
        let means: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
        let mut dots = Series::line("", means.clone(), c);
        dots.markers = true;
        dots.legend = false;
        series.push(Series::line(name, means, c));
        series.push(dots);
        for sign in [-1.0, 1.0] {
            // An interval under 1 % of the mean would only thicken the line.
            let band: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.2.is_finite() && p.2 > 0.01 * p.1)
                .map(|p| (p.0, p.1 + sign * p.2))
                .filter(|p| p.1 > 0.0)
                .collect();
            if band.len() > 1 {
                let mut b = Series::line("", band, c);
                b.dashed = true;
                b.legend = false;
                series.push(b);
            }
        }
    }
    Lines {
        panels: vec![Panel {
            title: "tail tracking error (mean over seeds, dashed: 95 % interval)".into(),
            x_label: "neighbour exchanges per tick".into(),
            y_label: "tail tracking error".into(),
            log_x: false,
            log_y: true,
            series,
            note: None,
            legend_low: false,
        }],
        grid: (1, 1),
        size: (900, 560),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_uses_student_t() {
        let e = Estimate::of(&[1.0, 2.0, 3.0]);
        assert_eq!(e.mean, 2.0);
        // sd = 1, n = 3: 4.303 / sqrt(3).
        assert!((e.half_width - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert!(Estimate::of(&[1.0]).half_width.is_nan());
    }
}
