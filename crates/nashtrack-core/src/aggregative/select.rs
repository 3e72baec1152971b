//! Which players a template applies to: `"all"`, `"A..B"`, `"A..=B"`, a
//! single id, or a comma-separated list of those (`"0..10,12"`).

/// Parses a selector over `0..n` into sorted, disjoint id ranges
/// (`start..end`). Every id must be a player; an empty range or an id
/// named twice within one selector is refused.
pub fn parse(text: &str, n: usize) -> Result<Vec<(usize, usize)>, String> {
    let text = text.trim();
    if text == "all" {
        return Ok(vec![(0, n)]);
    }
    if text.is_empty() {
        return Err(
            "an empty selector (write \"all\", \"A..B\", \"A..=B\" or a list \"0..10,12\")".into(),
        );
    }
    let mut ranges = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        let id = |s: &str| -> Result<usize, String> {
            s.trim().parse::<usize>().map_err(|_| {
                format!("`{part}` is not a player id or range (write \"all\", \"A..B\", \"A..=B\" or a list \"0..10,12\")")
            })
        };
        let (a, b) = if let Some((a, b)) = part.split_once("..=") {
            let (a, b) = (id(a)?, id(b)?);
            (
                a,
                b.checked_add(1)
                    .ok_or_else(|| format!("`{part}`: too large"))?,
            )
        } else if let Some((a, b)) = part.split_once("..") {
            (id(a)?, id(b)?)
        } else {
            let a = id(part)?;
            (a, a.saturating_add(1))
        };
        if a >= b {
            return Err(format!("`{part}` selects no player"));
        }
        if b > n {
            return Err(format!("`{part}` goes past the last player ({})", n - 1));
        }
        ranges.push((a, b));
    }
    ranges.sort_unstable();
    for w in ranges.windows(2) {
        if w[1].0 < w[0].1 {
            return Err(format!(
                "players {}..{} are named twice in one selector",
                w[1].0,
                w[0].1.min(w[1].1)
            ));
        }
    }
    Ok(ranges)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_forms_of_the_schema_parse() {
        assert_eq!(parse("all", 5).unwrap(), vec![(0, 5)]);
        assert_eq!(parse("1..3", 5).unwrap(), vec![(1, 3)]);
        assert_eq!(parse("1..=3", 5).unwrap(), vec![(1, 4)]);
        assert_eq!(parse("0..2, 4", 5).unwrap(), vec![(0, 2), (4, 5)]);
        assert_eq!(parse("4,0..2", 5).unwrap(), vec![(0, 2), (4, 5)]);
    }

    #[test]
    fn bad_selectors_say_what_is_wrong() {
        assert!(parse("", 5).unwrap_err().contains("empty"));
        assert!(parse("3..3", 5).unwrap_err().contains("selects no player"));
        assert!(parse("0..6", 5)
            .unwrap_err()
            .contains("past the last player (4)"));
        assert!(parse("0..3,2", 5).unwrap_err().contains("named twice"));
        assert!(parse("x", 5).unwrap_err().contains("not a player id"));
        assert!(parse("-1", 5).unwrap_err().contains("not a player id"));
    }

    proptest! {
        /// Whatever the list, the ranges are sorted, disjoint and within
        /// `0..n`, and cover exactly the ids named.
        #[test]
        fn a_list_covers_exactly_its_ids(ids in proptest::collection::btree_set(0usize..50, 1..20)) {
            let text = ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
            let r = parse(&text, 50).unwrap();
            let got: Vec<usize> = r.iter().flat_map(|&(a, b)| a..b).collect();
            prop_assert_eq!(got, ids.into_iter().collect::<Vec<_>>());
        }
    }
}
