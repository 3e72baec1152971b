//! What the networked benches share.

/// The CPU seconds in fields `a` and `b` (1-based, as in proc(5)) of
/// `/proc/<who>/stat`: 14 and 15 are a process's own user and system
/// time, 16 and 17 those of its waited-for children. 0 where unreadable.
pub fn stat_seconds(who: &str, a: usize, b: usize) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{who}/stat")).unwrap_or_default();
    // The fields after the command name (in parentheses) start at field 3.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|v| v.parse().unwrap_or(0.0))
        .collect();
    let field = |n: usize| f.get(n - 3).copied().unwrap_or(0.0);
    (field(a) + field(b)) / 100.0
}
