//! A grid file, expanded into its trials.

use super::*;

/// An expanded grid: every point's settings, and which fields vary
/// (besides the seed).
#[derive(Clone, Debug)]
pub struct Grid {
    /// Every point, in order.
    pub trials: Vec<Trial>,
    /// The keys with more than one value.
    pub varying: Vec<String>,
}

impl Grid {
    /// Expands a grid file. A file may hold several grids as `[[grid]]`
    /// tables: each is expanded over the top-level keys, and the trials are
    /// concatenated in file order (so predictors with different rounds can
    /// be compared at the same exchanges per tick in one file).
    pub fn parse(text: &str) -> Result<Grid, TrialsError> {
        Grid::parse_with_inputs(text, None)
    }

    /// As [`Grid::parse`], every point reading the game's inputs from
    /// `inputs` (`trials --inputs FILE.csv`, over the file's own key).
    pub fn parse_with_inputs(text: &str, inputs: Option<&str>) -> Result<Grid, TrialsError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e| TrialsError::Toml(format!("{e}")))?;
        if let Some(p) = inputs {
            table.insert("inputs".into(), toml::Value::String(p.to_string()));
        }
        let Some(subs) = table.remove("grid") else {
            return Grid::expand(table, 0);
        };
        let toml::Value::Array(subs) = subs else {
            return Err(TrialsError::Toml(
                "`grid` must be an array of tables ([[grid]])".into(),
            ));
        };
        if subs.is_empty() {
            return Err(TrialsError::Toml(
                "`grid = []` has no grids: give at least one [[grid]] table, or none at all".into(),
            ));
        }
        let mut all = Grid {
            trials: Vec::new(),
            varying: Vec::new(),
        };
        for sub in subs {
            let toml::Value::Table(sub) = sub else {
                return Err(TrialsError::Toml(
                    "`grid` must be an array of tables ([[grid]])".into(),
                ));
            };
            let mut merged = table.clone();
            merged.extend(sub);
            let g = Grid::expand(merged, all.trials.len())?;
            all.trials.extend(g.trials);
            for v in g.varying {
                if !all.varying.contains(&v) {
                    all.varying.push(v);
                }
            }
        }
        Ok(all)
    }

    /// Expands one grid; `first` numbers its points in error messages.
    fn expand(table: toml::Table, first: usize) -> Result<Grid, TrialsError> {
        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        let mut seeds: Option<Vec<toml::Value>> = None;
        for (key, value) in table {
            // `seeds = 3` reads as three seeds to a person and as the one
            // seed 3 to a grid of lists: it is refused, with both spellings.
            if let (true, toml::Value::Integer(n)) = (key == "seeds", &value) {
                return Err(TrialsError::Toml(format!(
                    "`seeds = {n}` is ambiguous: give the list of seeds (`seeds = [0, 1, 2]` for three) or the one seed as `seed = {n}`"
                )));
            }
            let values = match value {
                toml::Value::Array(a) => a,
                v => vec![v],
            };
            if values.is_empty() {
                return Err(TrialsError::Empty);
            }
            match key.as_str() {
                "seeds" | "seed" if seeds.is_some() => {
                    return Err(TrialsError::Toml("give `seeds` or `seed`, not both".into()))
                }
                "seeds" | "seed" => seeds = Some(values),
                k if nashtrack_core::runfile::POLICY_FIELDS.contains(&k) => {
                    return Err(TrialsError::Toml(format!(
                        "`{k}` is run policy, for networked runs: a trial runs in the simulator, without faults or waits (give it to launch)"
                    )))
                }
                _ => axes.push((key, values)),
            }
        }
        let order = |k: &str| SETTING_COLUMNS.iter().position(|c| *c == k).unwrap_or(99);
        axes.sort_by_key(|(k, _)| order(k));
        axes.push((
            "seed".into(),
            seeds.unwrap_or_else(|| vec![toml::Value::Integer(0)]),
        ));
        let varying = axes
            .iter()
            .filter(|(k, v)| v.len() > 1 && k != "seed")
            .map(|(k, _)| k.clone())
            .collect();
        // Counted before anything is made: a grid of 10^9 points is refused
        // here, not by the allocator.
        let total = axes
            .iter()
            .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()))
            .filter(|&n| n.saturating_add(first) <= MAX_TRIALS)
            .ok_or_else(|| {
                let points: f64 = axes.iter().map(|(_, v)| v.len() as f64).product();
                TrialsError::Toml(format!(
                    "the grid has {points:.3e} points (with the grids before it, over the limit of {MAX_TRIALS} trials): give fewer values"
                ))
            })?;
        let mut trials = Vec::with_capacity(total);
        for index in 0..total {
            let mut point = toml::Table::new();
            let mut rest = index;
            for (key, values) in axes.iter().rev() {
                point.insert(key.clone(), values[rest % values.len()].clone());
                rest /= values.len();
            }
            let shown = toml::to_string(&point)
                .unwrap_or_default()
                .trim()
                .replace('\n', ", ");
            let bad = |why: String| TrialsError::Point {
                index: first + index,
                point: shown.clone(),
                why,
            };
            let file: RunFile = toml::Value::Table(point.clone())
                .try_into()
                .map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
            let read = |p: &str| {
                nashtrack_sim::files::read_text(
                    std::path::Path::new(p),
                    nashtrack_sim::files::MAX_TEXT_BYTES,
                )
            };
            let settings = file.settings_with(&read).map_err(|e| bad(e.to_string()))?;
            settings.validate().map_err(|e| bad(e.to_string()))?;
            trials.push(Trial { settings });
        }
        Ok(Grid { trials, varying })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_as_one_integer_is_refused_as_ambiguous_and_seed_is_one_seed() {
        for n in [0i64, 3, 10, -1] {
            let e = Grid::parse(&format!("ticks = 5\nseeds = {n}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("`seeds = {n}` is ambiguous"))
                    && e.contains(&format!("seed = {n}")),
                "{e}"
            );
        }
        let g = Grid::parse("ticks = 5\nseed = 3\n").unwrap();
        assert_eq!(g.trials.len(), 1);
        assert_eq!(g.trials[0].settings.seed, 3);
        assert_eq!(
            Grid::parse("ticks = 5\nseeds = [3]\n")
                .unwrap()
                .trials
                .len(),
            1
        );
        assert_eq!(
            Grid::parse("ticks = 5\nseeds = [0, 1, 2]\n")
                .unwrap()
                .trials
                .len(),
            3
        );
    }

    #[test]
    fn a_grid_expands_lists_into_their_product_with_seeds_innermost() {
        let g = Grid::parse(
            "scenario = \"robots\"\neps = 0.5\nq = [1, 2]\ntau = [1, 2]\nseeds = [0, 1, 2]\nticks = 50\n",
        )
        .unwrap();
        assert_eq!(g.trials.len(), 12);
        assert_eq!(g.varying, vec!["q".to_string(), "tau".to_string()]);
        let s: Vec<(usize, u32, u64)> = g
            .trials
            .iter()
            .map(|t| (t.settings.q, t.settings.tau, t.settings.seed))
            .collect();
        assert_eq!(&s[..4], &[(1, 1, 0), (1, 1, 1), (1, 1, 2), (1, 2, 0)]);
        assert_eq!(s[11], (2, 2, 2));
        assert!(g.trials.iter().all(|t| t.settings.eps == 0.5));
    }

    #[test]
    fn grid_tables_concatenate_over_the_common_keys() {
        let g = Grid::parse(
            "eps = 0.5\nseeds = [0, 1]\n[[grid]]\npredictor = \"dpca\"\ntau = [1, 2]\n[[grid]]\npredictor = \"newton:1\"\ntau = 1\n",
        )
        .unwrap();
        let s: Vec<(u32, u32)> = g
            .trials
            .iter()
            .map(|t| (t.settings.steps_per_tick(), t.settings.predictor.rounds()))
            .collect();
        assert_eq!(s, vec![(1, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 1)]);
        assert!(g.trials.iter().all(|t| t.settings.eps == 0.5));
    }

    #[test]
    fn a_bad_point_is_named() {
        let e = Grid::parse("tau = [1, 0]\n").unwrap_err().to_string();
        assert!(e.contains("point 1") && e.contains("tau = 0"), "{e}");
        let e = Grid::parse("taus = [1]\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `taus`"), "{e}");
        assert!(matches!(Grid::parse("q = []\n"), Err(TrialsError::Empty)));
        let e = Grid::parse("grid = []\n").unwrap_err().to_string();
        assert!(e.contains("`grid = []` has no grids"), "{e}");
        // The run policy is no column: a grid over it would give rows
        // that cannot be told apart.
        let e = Grid::parse("on_player_loss = [\"abort\", \"continue\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`on_player_loss` is run policy"), "{e}");
    }

    #[test]
    fn a_huge_grid_is_refused_before_anything_is_made() {
        // 1000^3 = 10^9 points: refused at once by its count.
        let axis: Vec<String> = (1..=1000).map(|i| i.to_string()).collect();
        let axis = axis.join(", ");
        let text = format!("q = [{axis}]\ntau = [{axis}]\nseeds = [{axis}]\n");
        let e = Grid::parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("1.000e9 points") && e.contains("over the limit of 1000000 trials"),
            "{e}"
        );
    }
}
