//! Audit (issue 38, minor): a failing `sim` writes its `--summary-json`
//! as `launch` does, with `failure` set, instead of none.

use super::*;

#[test]
fn a_failing_sim_writes_its_summary_with_the_failure() {
    let json = tmp("diverged.json");
    let _ = std::fs::remove_file(&json);
    let o = run_with_timeout(
        Command::new(BIN)
            .args(["sim", "--scenario=quadratic", "--eps=1000", "--ticks=400"])
            .arg("--out=/dev/null")
            .arg("--summary-json")
            .arg(&json),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let r = outcome(&json);
    assert_eq!(r["driver"], "sim", "{r}");
    let failure = r["failure"].as_str().unwrap_or_else(|| panic!("{r}"));
    assert!(
        !failure.is_empty() && err.contains(failure),
        "{failure} / {err}"
    );
    assert!(r["rows"].as_u64().is_some_and(|n| n < 401), "{r}");
    // A run that ends well has no failure.
    let o = run_with_timeout(
        Command::new(BIN)
            .args([
                "sim",
                "--scenario=quadratic",
                "--ticks=20",
                "--out=/dev/null",
            ])
            .arg("--summary-json")
            .arg(&json),
        Duration::from_secs(60),
    );
    ok(&o);
    assert!(outcome(&json)["failure"].is_null());
}
