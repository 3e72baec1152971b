//! Checks on the source itself, in the manner of rust-analyzer's tidy
//! tests: rules of ARCHITECTURE.md that a compiler does not enforce.

use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "target") {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The source with comments, strings and char literals blanked out
/// (newlines kept), so that braces and words in them do not count.
fn at(c: &[char], i: usize) -> char {
    c.get(i).copied().unwrap_or('\0')
}

fn code_only(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    while i < c.len() {
        if c[i] == '/' && at(&c, i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '/' && at(&c, i + 1) == '*' {
            let mut depth = 0;
            loop {
                if i >= c.len() {
                    break;
                }
                if c[i] == '/' && at(&c, i + 1) == '*' {
                    depth += 1;
                } else if c[i] == '*' && at(&c, i + 1) == '/' {
                    depth -= 1;
                    blank(&mut out, c[i]);
                    blank(&mut out, c[i + 1]);
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                    continue;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == 'r'
            && (at(&c, i + 1) == '"'
                || (at(&c, i + 1) == '#' && (at(&c, i + 2) == '"' || at(&c, i + 2) == '#')))
            && (i == 0 || !c[i - 1].is_alphanumeric())
        {
            let mut hashes = 0;
            let mut j = i + 1;
            while c[j] == '#' {
                hashes += 1;
                j += 1;
            }
            let close: String = std::iter::once('"')
                .chain(std::iter::repeat_n('#', hashes))
                .collect();
            let body: String = c[j + 1..].iter().collect();
            let end = j
                + 1
                + body
                    .find(&close)
                    .map(|e| body[..e].chars().count())
                    .unwrap_or(0)
                + close.len();
            while i < end.min(c.len()) {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '"' {
            blank(&mut out, c[i]);
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    blank(&mut out, c[i]);
                    i += 1;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
            if i < c.len() {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '\''
            && (at(&c, i + 2) == '\''
                || (at(&c, i + 1) == '\\' && (at(&c, i + 3) == '\'' || at(&c, i + 1) == '\\')))
        {
            // A char literal ('x', '\n', '\'', '\u{..}' is rare here).
            let len = if at(&c, i + 1) == '\\' { 4 } else { 3 };
            for _ in 0..len.min(c.len() - i) {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// `(name, first line, lines)` of every function with a body.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let bytes: Vec<char> = code.chars().collect();
    let mut found = Vec::new();
    let mut open: Vec<(String, usize, i32)> = Vec::new();
    let (mut depth, mut line) = (0i32, 1usize);
    let mut pending: Option<(String, usize)> = None;
    let mut i = 0;
    while i < bytes.len() {
        let ch = bytes[i];
        let word_start = i == 0 || !(bytes[i - 1].is_alphanumeric() || bytes[i - 1] == '_');
        if word_start && bytes[i..].starts_with(&['f', 'n', ' ']) {
            let name: String = bytes[i + 3..]
                .iter()
                .skip_while(|c| c.is_whitespace())
                .take_while(|c| c.is_alphanumeric() || **c == '_')
                .collect();
            if !name.is_empty() {
                pending = Some((name, line));
            }
        }
        match ch {
            '\n' => line += 1,
            ';' if pending.is_some() => pending = None,
            '{' => {
                if let Some((name, start)) = pending.take() {
                    open.push((name, start, depth));
                }
                depth += 1;
            }
            '}' => {
                depth -= 1;
                if open.last().is_some_and(|o| o.2 == depth) {
                    let (name, start, _) = open.pop().unwrap();
                    found.push((name, start, line - start + 1));
                }
            }
            _ => {}
        }
        i += 1;
    }
    found
}

#[test]
fn the_scanner_measures_functions_and_ignores_braces_in_strings_and_comments() {
    let src = "fn a() {\n    let s = \"{{{\"; // }\n    let r = r#\"}\"#;\n    let c = '{';\n}\ntrait T { fn b(&self); }\nfn c() { /* { */ }\n";
    let f = functions(&code_only(src));
    assert_eq!(f, vec![("a".to_string(), 1, 5), ("c".to_string(), 7, 1)]);
}

/// ARCHITECTURE.md: no function in the workspace is over 150 lines.
#[test]
fn no_function_is_over_150_lines() {
    let mut files = Vec::new();
    for d in ["crates", "tests"] {
        rust_files(&workspace().join(d), &mut files);
    }
    assert!(files.len() > 30, "found only {} files", files.len());
    let mut long = Vec::new();
    for f in &files {
        let code = code_only(&std::fs::read_to_string(f).unwrap());
        for (name, start, lines) in functions(&code) {
            if lines > 150 {
                long.push(format!("{}:{start} {name}: {lines} lines", f.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over 150 lines:\n{}",
        long.join("\n")
    );
}

/// ARCHITECTURE.md: `nashtrack-net` contains no algorithm. Its drivers
/// hand the core what they see (samples, liveliness, the clock) and
/// publish what it says; the fault policy (step and report deadlines,
/// the loss policy, who is lost, forced ticks, catch-ups) is the
/// core's, reached only through these calls; so are the coordinator's
/// seating (who is ready, the start, its timeouts) and pacing.
#[test]
fn the_net_crate_makes_no_fault_policy_decision_of_its_own() {
    let dir = workspace().join("crates/nashtrack-net/src");
    let code: String = ["player.rs", "coordinator.rs"]
        .iter()
        .map(|f| code_only(&std::fs::read_to_string(dir.join(f)).unwrap()))
        .collect();
    // What a driver that decided for itself would need.
    for decision in [
        "LossPolicy::",
        "waiting_on(",
        "poll_timeout(",
        "set_absent",
        "force_row",
        "handle_deadline",
        "pass_deadline",
        "report_deadline",
        "step_deadline.is_some",
        ".elapsed() > deadline",
        "gone",
        "catch_up",
        "next_tick() == Some",
        // The session's: readiness, the start, timeouts, pacing.
        "ready.insert(",
        "last_activity.elapsed",
        ".elapsed() > policy",
        "mul_f64(",
    ] {
        assert!(
            !code.contains(decision),
            "nashtrack-net decides for itself: `{decision}`"
        );
    }
    // And the core's entry points it must use instead: each process
    // drives its session (which drives the referee, or the players).
    for call in [
        "handle_timeout(",
        "handle_report(",
        "handle_input(",
        "handle_token(",
        "handle_message(",
        "handle_dropped(",
        "poll_command(",
    ] {
        assert!(
            code.contains(call),
            "nashtrack-net no longer calls `{call}`"
        );
    }
}

/// A player process's session (readiness, the settings' comparison,
/// start-up and idle timeouts, the linger, the end of the run, delivery
/// among its seats) is `nashtrack_core::session::HostSession`'s; the
/// Zenoh driver only turns keys into its events and its commands into
/// publications (issue #23).
#[test]
fn the_player_driver_makes_no_session_decision_of_its_own() {
    let path = workspace().join("crates/nashtrack-net/src/player.rs");
    let code = code_only(&std::fs::read_to_string(path).unwrap());
    for decision in [
        "startup(",
        "idle(",
        ".elapsed() >",
        "from_secs(",
        "sleep(",
        "is_subset(",
        "foreign_fingerprint(",
        "MISMATCH_GRACE",
        "LINGER",
        "handle_tick(",
        "handle_iterate(",
        "handle_stop(",
        "poll_transmit(",
        "poll_event(",
        "policy",
    ] {
        assert!(
            !code.contains(decision),
            "nashtrack-net's player driver decides for itself: `{decision}`"
        );
    }
}

/// The coordinator process's session (the start, seating, pacing,
/// repeats, live inputs, losses and returns, timeouts, rows, the stop and
/// the status) is `nashtrack_core::session::CoordinatorSession`'s; the
/// Zenoh driver only turns keys into its events and its commands into
/// publications (issue #39). So does the in-memory transport's driver,
/// `nashtrack_sim::session::MemoryRun`.
#[test]
fn the_coordinator_driver_makes_no_session_decision_of_its_own() {
    let code = |files: &[&str]| -> String {
        files
            .iter()
            .map(|f| code_only(&std::fs::read_to_string(workspace().join(f)).unwrap()))
            .collect()
    };
    let zenoh = code(&[
        "crates/nashtrack-net/src/coordinator.rs",
        "crates/nashtrack-net/src/coordinator/watch.rs",
    ]);
    let memory = code(&["crates/nashtrack-sim/src/session.rs"]);
    for decision in [
        // The seating, the pacing and the referee are the session's.
        "Seating",
        "Pacing",
        "Seated::",
        "Waited::",
        "holds(",
        "missed(",
        "due(",
        "Coordinator::",
        "with_loss_policy(",
        "with_repeats(",
        ".start(",
        "next_tick(",
        "poll_repeat(",
        "handle_player_lost(",
        "handle_player_back(",
        "handle_diverged(",
        "handle_all_reports(",
        "set_next_inputs(",
        "inputs_at(",
        "snapshot(",
        "inputs_live(",
        "inputs_of(",
        "RunStatus {",
        "policy",
    ] {
        for (driver, code) in [("nashtrack-net's", &zenoh), ("the in-memory", &memory)] {
            assert!(
                !code.contains(decision),
                "{driver} coordinator driver decides for itself: `{decision}`"
            );
        }
    }
    for call in [
        "CoordinatorSession::new(",
        "poll_command(",
        "handle_token(",
        "handle_report(",
        "handle_input(",
        "handle_timeout(",
        "handle_dropped(",
    ] {
        assert!(
            zenoh.contains(call),
            "nashtrack-net's coordinator driver no longer calls `{call}`"
        );
    }
}

/// The char ranges of `code` (as [`code_only`] leaves it) of items
/// marked `#[cfg(test)]`: a test module's body, or its `mod x;` line.
fn test_items(code: &str) -> Vec<std::ops::Range<usize>> {
    let c: Vec<char> = code.chars().collect();
    let mark: Vec<char> = "#[cfg(test)]".chars().collect();
    let (mut items, mut i) = (Vec::new(), 0);
    while i + mark.len() <= c.len() {
        if c[i..i + mark.len()] != mark[..] {
            i += 1;
            continue;
        }
        // The item runs to its `;` or to the brace that closes its body
        // (a `;` in brackets, as in `[u64; 4]`, ends nothing).
        let (start, mut depth, mut brackets) = (i, 0i32, 0i32);
        i += mark.len();
        while i < c.len() {
            match c[i] {
                '(' | '[' => brackets += 1,
                ')' | ']' => brackets -= 1,
                ';' if depth == 0 && brackets == 0 => break,
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                _ => {}
            }
            i += 1;
        }
        items.push(start..(i + 1).min(c.len()));
        i += 1;
    }
    items
}

/// The lines of `code` (as [`code_only`] leaves it) inside items marked
/// `#[cfg(test)]`.
fn test_lines(code: &str) -> usize {
    let c: Vec<char> = code.chars().collect();
    test_items(code)
        .into_iter()
        .map(|r| {
            c[r.start..r.end.min(c.len())]
                .iter()
                .filter(|&&ch| ch == '\n')
                .count()
                + 1
        })
        .sum()
}

/// `code` with its `#[cfg(test)]` items blanked (newlines kept).
fn without_tests(code: &str) -> String {
    let mut c: Vec<char> = code.chars().collect();
    for r in test_items(code) {
        for ch in &mut c[r] {
            if *ch != '\n' {
                *ch = ' ';
            }
        }
    }
    c.into_iter().collect()
}

/// The files `#[cfg(test)] mod x;` lines of `file` declare: its test
/// files, whose lines are all test lines.
fn test_files(file: &Path, code: &str) -> Vec<PathBuf> {
    let dir = file.parent().unwrap();
    let stem = file.file_stem().unwrap().to_str().unwrap();
    let base = match stem {
        "mod" | "lib" | "main" => dir.to_path_buf(),
        _ => dir.join(stem),
    };
    let words: Vec<&str> = code.split_whitespace().collect();
    let mut found = Vec::new();
    for (k, w) in words.iter().enumerate() {
        if *w != "#[cfg(test)]" {
            continue;
        }
        let rest = &words[k + 1..];
        let rest = match rest.first() {
            Some(&"pub(crate)") | Some(&"pub") => &rest[1..],
            _ => rest,
        };
        if let [m, name, ..] = rest {
            if *m == "mod" && name.ends_with(';') {
                let name = name.trim_end_matches(';');
                found.push(base.join(format!("{name}.rs")));
                found.push(base.join(name).join("mod.rs"));
            }
        }
    }
    found
}

/// Every Rust file under `dir` with its code ([`code_only`]), and the
/// files among them that are tests (declared by `#[cfg(test)] mod x;`).
fn sources(dir: &Path) -> (Vec<(PathBuf, String)>, Vec<PathBuf>) {
    let mut files = Vec::new();
    rust_files(dir, &mut files);
    let codes: Vec<(PathBuf, String)> = files
        .iter()
        .map(|f| (f.clone(), code_only(&std::fs::read_to_string(f).unwrap())))
        .collect();
    let tests = codes
        .iter()
        .flat_map(|(f, code)| test_files(f, code))
        .collect();
    (codes, tests)
}

/// Lines outside `#[cfg(test)]` items of every source file under
/// `crates/`, test files (declared by `#[cfg(test)] mod x;`, or under a
/// `tests` folder) left out.
fn non_test_lines() -> Vec<(String, usize)> {
    let root = workspace();
    let (codes, tests) = sources(&root.join("crates"));
    let mut out = Vec::new();
    for (f, code) in &codes {
        let rel = f.strip_prefix(&root).unwrap();
        if tests.contains(f) || rel.components().any(|c| c.as_os_str() == "tests") {
            continue;
        }
        let lines = code.lines().count();
        let name = rel.to_str().unwrap().replace('\\', "/");
        out.push((name, lines - test_lines(code)));
    }
    out.sort();
    out
}

#[test]
fn the_scanner_counts_lines_outside_test_items() {
    let src = "fn a() {}\n#[cfg(test)]\nmod tests {\n    fn b() { let s = \"}\"; }\n}\n#[cfg(test)]\nmod more;\nfn c() {}\n#[cfg(test)]\nfn d() -> [u8; 2] {\n    [0; 2]\n}\n";
    assert_eq!(test_lines(&code_only(src)), 10);
    let files = test_files(Path::new("src/x.rs"), &code_only(src));
    assert_eq!(files[0], Path::new("src/x/more.rs"));
}

/// ARCHITECTURE.md: no source file is over 800 lines, tests left out.
const MAX_FILE_LINES: usize = 800;

#[test]
fn no_source_file_is_over_800_non_test_lines() {
    let all = non_test_lines();
    assert!(all.len() > 30, "found only {} files", all.len());
    let long: Vec<String> = all
        .iter()
        .filter(|(_, n)| *n > MAX_FILE_LINES)
        .map(|(f, n)| format!("{f}: {n} lines"))
        .collect();
    assert!(
        long.is_empty(),
        "files over {MAX_FILE_LINES} non-test lines (split them by responsibility):\n{}",
        long.join("\n")
    );
}

/// The paths a `use` tree names, from `c[i]` on (just after `crate::`,
/// `super::` or `use `): `a::{b, c::{d as e}, f::*}` gives `a::b`,
/// `a::c::d` and `a::f`; `self` names its prefix.
fn use_tree(c: &[char], mut i: usize) -> (Vec<Vec<String>>, usize) {
    let skip = |i: &mut usize| {
        while at(c, *i).is_whitespace() {
            *i += 1;
        }
    };
    let mut prefix: Vec<String> = Vec::new();
    loop {
        skip(&mut i);
        if at(c, i) == '{' {
            i += 1;
            let mut out = Vec::new();
            loop {
                skip(&mut i);
                if matches!(at(c, i), '}' | '\0') {
                    return (out, i + 1);
                }
                let (sub, j) = use_tree(c, i);
                out.extend(sub.into_iter().map(|s| [prefix.clone(), s].concat()));
                i = j;
                // Past an `as name` to the next item.
                while !matches!(at(c, i), ',' | '}' | '\0') {
                    i += 1;
                }
                if at(c, i) == ',' {
                    i += 1;
                }
            }
        }
        let ident: String = c[i.min(c.len())..]
            .iter()
            .take_while(|ch| ch.is_alphanumeric() || **ch == '_')
            .collect();
        i += ident.chars().count();
        if ident.is_empty() || ident == "self" {
            return (vec![prefix], i + usize::from(at(c, i) == '*'));
        }
        prefix.push(ident);
        if at(c, i) == ':' && at(c, i + 1) == ':' {
            i += 2;
        } else {
            return (vec![prefix], i);
        }
    }
}

/// Every path of `code` into the crate, as absolute module paths: each
/// `crate::`, `super::` and `self::` path, and each `use` of a child
/// module, for a file of module `module` declaring `children`.
fn crate_paths(code: &str, module: &[String], children: &[String]) -> Vec<Vec<String>> {
    let c: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    for i in 0..c.len() {
        if i > 0 && (c[i - 1].is_alphanumeric() || matches!(c[i - 1], '_' | '$' | ':')) {
            continue;
        }
        let rest = || c[i..].iter().take(8).collect::<String>();
        let (base, from) = if rest().starts_with("crate::") {
            (Vec::new(), i + 7)
        } else if rest().starts_with("super::") {
            (module[..module.len().saturating_sub(1)].to_vec(), i + 7)
        } else if rest().starts_with("self::") {
            (module.to_vec(), i + 6)
        } else if rest().starts_with("use ") {
            (module.to_vec(), i + 4)
        } else {
            continue;
        };
        let is_use = rest().starts_with("use ");
        for path in use_tree(&c, from).0 {
            if is_use && !path.first().is_some_and(|p| children.contains(p)) {
                continue;
            }
            let mut full = base.clone();
            for seg in path {
                if seg == "super" {
                    full.pop();
                } else {
                    full.push(seg);
                }
            }
            out.push(full);
        }
    }
    out
}

/// nashtrack-core's layers as its lib.rs lists them (`# Layers`): each
/// layer's name and its modules, in order.
fn core_layers(lib: &str) -> Vec<(String, Vec<String>)> {
    let mut layers: Vec<(String, Vec<String>)> = Vec::new();
    let lines = lib
        .lines()
        .skip_while(|l| l.trim() != "//! # Layers")
        .skip(1);
    for line in lines {
        let Some(text) = line.strip_prefix("//!") else {
            break;
        };
        let text = text.trim();
        if text.starts_with('#') {
            break;
        }
        let item = text
            .split_once(". **")
            .filter(|(n, _)| n.parse::<u32>().is_ok());
        if let Some((_, rest)) = item {
            let name = rest.split("**").next().unwrap().to_string();
            layers.push((name, Vec::new()));
        } else if !line.starts_with("//!    ") || layers.is_empty() {
            continue;
        }
        let modules = &mut layers.last_mut().unwrap().1;
        modules.extend(text.split('`').skip(1).step_by(2).map(str::to_string));
    }
    layers
}

/// Every module of nashtrack-core's root (its non-test `root` code) is
/// in exactly one of the `listed` layers' modules, and every listed
/// module exists.
fn assert_every_module_is_in_one_layer(src: &Path, root: &str, listed: &[Vec<String>]) {
    let words: Vec<&str> = root.split_whitespace().collect();
    let declared: Vec<String> = words
        .windows(2)
        .filter(|w| w[0] == "mod")
        .map(|w| w[1].trim_end_matches(';').to_string())
        .collect();
    assert!(declared.len() > 20, "found only {} modules", declared.len());
    for m in &declared {
        let n = listed.iter().filter(|l| l.len() == 1 && &l[0] == m).count();
        assert_eq!(
            n, 1,
            "module `{m}` of nashtrack-core is in {n} layers of lib.rs's `# Layers`, not one"
        );
    }
    for m in listed {
        let file = src.join(m.join("/"));
        assert!(
            declared.contains(&m[0])
                && (m.len() == 1
                    || file.with_extension("rs").exists()
                    || file.join("mod.rs").exists()),
            "lib.rs's `# Layers` lists `{}`, which is no module of nashtrack-core",
            m.join("::")
        );
    }
}

/// The crate root's `pub use` re-exports: each name and the path it
/// comes from, to read `crate::Name` as its module's.
fn root_reexports(root: &str) -> Vec<(String, Vec<String>)> {
    let c: Vec<char> = root.chars().collect();
    let mut out = Vec::new();
    for (i, _) in root.match_indices("pub use ") {
        for path in use_tree(&c, root[..i + 8].chars().count()).0 {
            if let Some((name, from)) = path.split_last() {
                out.push((name.clone(), from.to_vec()));
            }
        }
    }
    out
}

/// ARCHITECTURE.md: nashtrack-core's modules form layers (lib.rs, `#
/// Layers`) and each imports only from the layers below its own and from
/// the modules before it in its own layer, so no two import each other
/// (issue #39); every module is in a layer.
#[test]
fn no_core_module_imports_one_above_it() {
    let src = workspace().join("crates/nashtrack-core/src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let layers = core_layers(&lib);
    assert!(layers.len() >= 4, "lib.rs lists {} layers", layers.len());
    let place = |unit: &str| {
        layers
            .iter()
            .enumerate()
            .find_map(|(l, (_, ms))| ms.iter().position(|m| m == unit).map(|p| (l, p)))
    };
    let segs = |p: &str| p.split("::").map(str::to_string).collect::<Vec<_>>();
    let listed: Vec<Vec<String>> = layers
        .iter()
        .flat_map(|(_, ms)| ms.iter().map(|m| segs(m)))
        .collect();
    // The unit a module path belongs to: the longest listed prefix.
    let unit = |path: &[String]| {
        listed
            .iter()
            .filter(|m| path.starts_with(m))
            .max_by_key(|m| m.len())
            .map(|m| m.join("::"))
    };

    let root = without_tests(&code_only(&lib));
    assert_every_module_is_in_one_layer(&src, &root, &listed);
    let reexports = root_reexports(&root);

    let (codes, tests) = sources(&src);
    let mut wrong = Vec::new();
    for (f, code) in &codes {
        let rel = f.strip_prefix(&src).unwrap().with_extension("");
        let mut module: Vec<String> = rel
            .iter()
            .map(|s| s.to_str().unwrap().to_string())
            .collect();
        if module.last().is_some_and(|m| m == "mod" || m == "lib") {
            module.pop();
        }
        if tests.contains(f) || module.is_empty() {
            continue;
        }
        let name = format!(
            "crates/nashtrack-core/src/{}",
            rel.with_extension("rs").display()
        );
        let Some(from) = unit(&module) else {
            wrong.push(format!(
                "{name}: module `{}` is in no layer of lib.rs's `# Layers`",
                module.join("::")
            ));
            continue;
        };
        let code = without_tests(code);
        let words: Vec<&str> = code.split_whitespace().collect();
        let children: Vec<String> = words
            .windows(2)
            .filter(|w| w[0] == "mod" && w[1].ends_with(';'))
            .map(|w| w[1].trim_end_matches(';').to_string())
            .collect();
        for path in crate_paths(&code, &module, &children) {
            let to = unit(&path).or_else(|| {
                let (_, source) = reexports
                    .iter()
                    .find(|(n, _)| path.len() == 1 && n == &path[0])?;
                unit(source)
            });
            let Some(to) = to.filter(|to| *to != from) else {
                continue;
            };
            let ((lf, pf), (lt, pt)) = (place(&from).unwrap(), place(&to).unwrap());
            let shown = path.join("::");
            if lt > lf {
                wrong.push(format!(
                    "{name}: `{from}` (layer {} {}) imports `crate::{shown}` from `{to}`, in layer {} {} above it",
                    lf + 1,
                    layers[lf].0,
                    lt + 1,
                    layers[lt].0
                ));
            } else if lt == lf && pt > pf {
                wrong.push(format!(
                    "{name}: `{from}` imports `crate::{shown}` from `{to}`, listed after it in layer {} {}",
                    lf + 1,
                    layers[lf].0
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports against nashtrack-core's layers (move the item down, or the module, in lib.rs's `# Layers`):\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_scanner_reads_use_trees_and_relative_paths() {
    let c: Vec<char> = "a::{b, c::{d as e, self}, f::*};".chars().collect();
    let paths = use_tree(&c, 0).0;
    let s: Vec<String> = paths.iter().map(|p| p.join("::")).collect();
    assert_eq!(s, ["a::b", "a::c::d", "a::c", "a::f"]);
    let module = ["x".to_string(), "y".to_string()];
    let code =
        "use super::z::W;\nuse child::V;\nuse other::U;\nfn f() { crate::q::r(); $crate::no(); }\n";
    let found: Vec<String> = crate_paths(code, &module, &["child".to_string()])
        .iter()
        .map(|p| p.join("::"))
        .collect();
    assert_eq!(found, ["x::z::W", "x::y::child::V", "q::r"]);
}

/// The workspace's crates in layers (ARCHITECTURE.md, "Layers"): a crate
/// depends only on crates of the layers below its own. The drivers of
/// one layer are independent of each other.
const CRATE_LAYERS: &[&[&str]] = &[
    &["nashtrack-core"],
    &["nashtrack-sim", "nashtrack-net", "nashtrack-watch"],
    &["nashtrack-report"],
    &["nashtrack", "python"],
];

/// The `nashtrack*` crates a manifest's `[dependencies]` and
/// `[build-dependencies]` name (dev-dependencies are tests').
fn own_dependencies(manifest: &str) -> Vec<String> {
    let mut section = "";
    let mut out = Vec::new();
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line;
        } else if matches!(section, "[dependencies]" | "[build-dependencies]") {
            let name = line.split(['=', '.', ' ']).next().unwrap_or("");
            if name.starts_with("nashtrack") {
                out.push(name.to_string());
            }
        }
    }
    out
}

#[test]
fn no_crate_depends_on_one_above_it() {
    let root = workspace();
    let layer = |name: &str| CRATE_LAYERS.iter().position(|l| l.contains(&name));
    let mut manifests: Vec<(String, PathBuf)> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .flatten()
        .map(|e| {
            (
                e.file_name().to_str().unwrap().to_string(),
                e.path().join("Cargo.toml"),
            )
        })
        .filter(|(_, m)| m.exists())
        .collect();
    manifests.push(("python".to_string(), root.join("python/Cargo.toml")));
    assert!(
        manifests.len() >= 6,
        "found only {} crates",
        manifests.len()
    );
    let mut wrong = Vec::new();
    for (name, manifest) in &manifests {
        let Some(own) = layer(name) else {
            wrong.push(format!("crate `{name}` is in no layer of CRATE_LAYERS"));
            continue;
        };
        for dep in own_dependencies(&std::fs::read_to_string(manifest).unwrap()) {
            match layer(&dep) {
                Some(l) if l < own => {}
                l => wrong.push(format!(
                    "`{name}` (layer {}) depends on `{dep}` (layer {})",
                    own + 1,
                    l.map_or("none".to_string(), |l| (l + 1).to_string())
                )),
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "crates against their layers:\n{}",
        wrong.join("\n")
    );
    let parsed = own_dependencies("[dependencies]\nnashtrack-core.workspace = true\nserde = \"1\"\n[dev-dependencies]\nnashtrack-sim = { path = \"x\" }\n");
    assert_eq!(parsed, ["nashtrack-core"]);
}
