//! Extreme settings print and are stored short (issue 38): `1e300`, not
//! hundreds of digits, in `theory`'s report and a trials table.

use super::*;

/// `theory --eps=1e300` (and the other extremes) printed the value in
/// plain decimal, 383 characters; now as a trace cell is written. The
/// longest other line is the game's description (122 characters).
#[test]
fn theory_prints_extreme_settings_short() {
    for (arg, shown) in [
        ("--eps=1e300", "eps = 1e300 "),
        ("--alpha=1e300", "alpha = 1e300 "),
        ("--eps=1e-300", "eps = 1e-300 "),
    ] {
        let text = ok(&run_with_timeout(
            Command::new(BIN).args(["theory", arg]),
            Duration::from_secs(60),
        ));
        assert!(text.contains(shown), "{arg}: {text}");
        for l in text.lines() {
            assert!(l.len() <= 130, "{arg}: {} characters: {l}", l.len());
        }
    }
}

/// A grid with `eps = [1e-300]` writes a short `eps` cell and summary
/// line, and a resume skips the row, also one written before in plain
/// decimal (cells read back are compared by value).
#[test]
fn a_tiny_eps_is_a_short_cell_and_resumes() {
    let dir = tmp("tiny-eps");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("g.toml"), "eps = [1e-300]\nticks = 3\n").unwrap();
    let run = || {
        ok(&run_with_timeout(
            Command::new(BIN).current_dir(&dir).args([
                "trials",
                "--config=g.toml",
                "--out=ge.csv",
                "--summary=ge.md",
            ]),
            Duration::from_secs(60),
        ))
    };
    let first = run();
    assert!(
        first.starts_with("1 trials: 1 run now, 0 already in"),
        "{first}"
    );
    let csv = std::fs::read_to_string(dir.join("ge.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = header.iter().position(|c| *c == "eps").unwrap();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row[at], "1e-300", "{csv}");
    let summary = std::fs::read_to_string(dir.join("ge.md")).unwrap();
    assert!(summary.contains("eps = 1e-300"), "{summary}");
    assert!(summary.lines().all(|l| l.len() < 400), "{summary}");
    let resumed = run();
    assert!(
        resumed.starts_with("1 trials: 0 run now, 1 already in ge.csv"),
        "{resumed}"
    );
    // As an earlier version wrote it: 302 characters of plain decimal.
    let plain = format!("{}", 1e-300f64);
    assert!(plain.len() > 300);
    let mut old = row.clone();
    old[at] = &plain;
    let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
    lines[1] = old.join(",");
    std::fs::write(dir.join("ge.csv"), lines.join("\n") + "\n").unwrap();
    let again = run();
    assert!(
        again.starts_with("1 trials: 0 run now, 1 already in"),
        "{again}"
    );
}
