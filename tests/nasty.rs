//! The nasty-input corpus (`tests/nasty/cases.toml`): every case runs the
//! real binary and must be refused cleanly, with its expected first line,
//! quickly and in bounded memory.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::{tmp, BIN};

/// The address space a case may take: a case that allocates without
/// bound aborts against it instead of swapping the machine.
const ADDRESS_SPACE: u64 = 2 << 30;
/// The time a case may take.
const LIMIT: Duration = Duration::from_secs(20);

#[derive(serde::Deserialize)]
struct Corpus {
    case: Vec<Case>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    name: String,
    args: Vec<String>,
    #[serde(default)]
    files: Vec<FileSpec>,
    /// The first line of stderr, for an input that must be refused.
    #[serde(default)]
    error: String,
    /// Instead, the input is valid: the command must succeed (exit 0).
    #[serde(default)]
    runs: bool,
    #[serde(default)]
    unchanged: Option<String>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    text: String,
    #[serde(default)]
    head: String,
    #[serde(default)]
    unit: String,
    #[serde(default)]
    repeat: usize,
    #[serde(default)]
    tail: String,
    /// Write every character as one byte (to make bytes that are not UTF-8).
    #[serde(default)]
    latin1: bool,
}

impl FileSpec {
    fn bytes(&self) -> Vec<u8> {
        let mut s = self.text.clone() + &self.head;
        for i in 0..self.repeat {
            s.push_str(&self.unit.replace("{i}", &i.to_string()));
        }
        s.push_str(&self.tail);
        if self.latin1 {
            s.chars()
                .map(|c| u8::try_from(c).expect("latin1"))
                .collect()
        } else {
            s.into_bytes()
        }
    }
}

/// Runs the binary under an address-space limit, killed past `LIMIT`.
fn run_limited(args: &[String]) -> (Option<i32>, String, Duration) {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(BIN);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe and touches no memory of ours.
    #[allow(unsafe_code)]
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: ADDRESS_SPACE,
                rlim_max: ADDRESS_SPACE,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let began = Instant::now();
    let mut child = cmd.spawn().expect("spawn nashtrack");
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if began.elapsed() > LIMIT {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        began.elapsed(),
    )
}

#[test]
fn every_nasty_input_is_refused_cleanly() {
    let corpus: Corpus = toml::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/nasty/cases.toml"),
        )
        .unwrap(),
    )
    .unwrap();
    let mut failures = Vec::new();
    for (n, case) in corpus.case.iter().enumerate() {
        let dir = tmp(&format!("nasty-{n}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let d = dir.display().to_string();
        for f in &case.files {
            std::fs::write(dir.join(&f.name), f.bytes()).unwrap();
        }
        let before = case
            .unchanged
            .as_ref()
            .map(|f| std::fs::read(dir.join(f)).unwrap());
        let args: Vec<String> = case.args.iter().map(|a| a.replace("{dir}", &d)).collect();
        let (code, stderr, took) = run_limited(&args);
        let want = case.error.replace("{dir}", &d);
        let first = stderr.lines().next().unwrap_or("");
        let mut why = Vec::new();
        if case.runs {
            if code != Some(0) {
                why.push(format!("exit {code:?} (want 0: it is valid): {first}"));
            }
        } else if !matches!(code, Some(1 | 2)) {
            why.push(format!(
                "exit {code:?} (want 1 or 2; None: killed, or over {LIMIT:?})"
            ));
        }
        if !case.runs && first != want {
            why.push(format!("first line\n    {first}\n  want\n    {want}"));
        }
        if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
            why.push("it panicked".into());
        }
        if let (Some(f), Some(before)) = (&case.unchanged, before) {
            if std::fs::read(dir.join(f)).ok().as_ref() != Some(&before) {
                why.push(format!("{f} was changed"));
            }
        }
        if !why.is_empty() {
            failures.push(format!("{} ({took:.2?}): {}", case.name, why.join("; ")));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(
        failures.is_empty(),
        "{} of {} nasty inputs not refused cleanly:\n{}",
        failures.len(),
        corpus.case.len(),
        failures.join("\n")
    );
}
