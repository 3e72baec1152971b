//! No run writes over its own inputs: every output flag of every command
//! against every input flag, named as it is, through a symbolic link and
//! through a hard link, is refused before anything is written, and every
//! input is left byte for byte as it was.

use super::*;

/// A folder of a game file with inputs, its recording, a run file naming
/// both, a trials grid and a trace, for one case.
struct Inputs {
    dir: PathBuf,
}

impl Inputs {
    fn new(case: &str) -> Inputs {
        let dir = tmp(&format!("clobber-{case}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        std::fs::copy(
            root.join("examples/games/robots-targets.toml"),
            dir.join("g.toml"),
        )
        .unwrap();
        std::fs::copy(
            root.join("examples/inputs/robots-targets.csv"),
            dir.join("r.csv"),
        )
        .unwrap();
        std::fs::write(
            dir.join("run.toml"),
            "game = \"g.toml\"\ninputs = \"r.csv\"\nticks = 3\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("grid.toml"),
            "game = \"g.toml\"\ninputs = \"r.csv\"\nticks = 3\nq = [1, 2]\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("trace.csv"),
            "k,t,tracking_error,consensus_error\n0,0,1,1\n1,0.1,0.5,0.5\n",
        )
        .unwrap();
        Inputs { dir }
    }

    /// Every file here and its bytes.
    fn snapshot(&self) -> Vec<(String, Vec<u8>)> {
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&self.dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect();
        files.sort();
        files
    }
}

/// How an output names an input's file.
#[derive(Debug, Clone, Copy)]
enum Spelling {
    Same,
    Dotted,
    Symlink,
    Hardlink,
}

const SPELLINGS: [Spelling; 4] = [
    Spelling::Same,
    Spelling::Dotted,
    Spelling::Symlink,
    Spelling::Hardlink,
];

/// A name for `file` in `dir` spelt as `how` says (the links made here).
fn spell(dir: &Path, file: &str, how: Spelling) -> String {
    match how {
        Spelling::Same => file.to_string(),
        Spelling::Dotted => {
            std::fs::create_dir_all(dir.join("sub")).unwrap();
            format!("./sub/../{file}")
        }
        Spelling::Symlink => {
            std::os::unix::fs::symlink(file, dir.join("soft")).unwrap();
            "soft".into()
        }
        Spelling::Hardlink => {
            std::fs::hard_link(dir.join(file), dir.join("hard")).unwrap();
            "hard".into()
        }
    }
}

/// Runs `args` in `dir` and expects the one-line refusal naming `flag`,
/// `input` and the path, with nothing in `dir` changed.
fn refused(inputs: &Inputs, args: &[String], flag: &str, input: &str) {
    let before = inputs.snapshot();
    let out = run_with_timeout(
        Command::new(BIN).current_dir(&inputs.dir).args(args),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded: {err}");
    let line = err.trim();
    assert_eq!(line.lines().count(), 1, "{args:?}: {err}");
    assert!(
        line.contains("is the same file as")
            && line.contains(&format!("`{flag}`"))
            && line.contains(input),
        "{args:?}: {err}"
    );
    assert_eq!(inputs.snapshot(), before, "{args:?} changed a file");
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// `sim`, `coordinator` and `launch`: `--out` and `--summary-json` against
/// the run file, the game file and the recording, given by flag or in the
/// run file, each spelt four ways; and the two outputs against each other.
#[test]
fn a_run_refuses_to_write_over_its_inputs() {
    let by_flag = ["--game=g.toml", "--inputs=r.csv", "--ticks=3"];
    // (the run's input arguments, the file, what the error calls it)
    let cases: [(Vec<&str>, &str, &str); 5] = [
        (by_flag.to_vec(), "g.toml", "`--game`"),
        (by_flag.to_vec(), "r.csv", "`--inputs`"),
        (vec!["--config=run.toml"], "run.toml", "`--config`"),
        (vec!["--config=run.toml"], "g.toml", "`game` in run.toml"),
        (vec!["--config=run.toml"], "r.csv", "`inputs` in run.toml"),
    ];
    for command in ["sim", "coordinator", "launch"] {
        for flag in ["--out", "--summary-json"] {
            for (run, file, named) in &cases {
                for how in SPELLINGS {
                    let inputs = Inputs::new(&format!("{command}{flag}{how:?}"));
                    let path = spell(&inputs.dir, file, how);
                    let mut args = strings(&[command]);
                    args.extend(strings(run));
                    args.push(format!("{flag}={path}"));
                    refused(&inputs, &args, flag, named);
                }
            }
        }
        for how in SPELLINGS {
            // Two outputs of one file: the second named is refused.
            let inputs = Inputs::new(&format!("{command}-outs-{how:?}"));
            std::fs::write(inputs.dir.join("x.csv"), "mine\n").unwrap();
            let path = spell(&inputs.dir, "x.csv", how);
            let mut args = strings(&[command, "--ticks=3", "--out=x.csv"]);
            args.push(format!("--summary-json={path}"));
            refused(&inputs, &args, "--summary-json", "`--out`");
        }
    }
}

/// `launch --secure --secrets-dir D --out D/dictionary` would have the
/// trace replace the run's own secrets.
#[test]
fn launch_refuses_an_output_among_its_secrets() {
    let inputs = Inputs::new("secrets");
    for file in ["dictionary", "ca.pem", "player-1.cred", "router.key"] {
        let args = strings(&[
            "launch",
            "--secure",
            "--ticks=3",
            "--secrets-dir=s",
            &format!("--out=s/{file}"),
        ]);
        refused(&inputs, &args, "--out", "`--secrets-dir`");
        assert!(!inputs.dir.join("s").exists());
    }
}

/// `trials`: `--out` and `--summary` (and the summary's figure) against the
/// grid, its game file and recording, and `--inputs`; `plot --out` against
/// the traces it reads.
#[test]
fn trials_and_plot_refuse_to_write_over_their_inputs() {
    let grid = ["trials", "--config=grid.toml", "--threads=1"];
    for how in SPELLINGS {
        for (file, named) in [
            ("grid.toml", "`--config`"),
            ("g.toml", "`game` in grid.toml"),
            ("r.csv", "`inputs` in grid.toml"),
        ] {
            let inputs = Inputs::new(&format!("trials-{how:?}"));
            let path = spell(&inputs.dir, file, how);
            let mut args = strings(&grid);
            args.push(format!("--out={path}"));
            refused(&inputs, &args, "--out", named);
            let mut args = strings(&grid);
            args.extend(["--out=t.csv".into(), format!("--summary={path}")]);
            refused(&inputs, &args, "--summary", named);
        }
        let inputs = Inputs::new(&format!("trials-flag-{how:?}"));
        let path = spell(&inputs.dir, "r.csv", how);
        let mut args = strings(&grid);
        args.extend(["--inputs=r.csv".into(), format!("--out={path}")]);
        refused(&inputs, &args, "--out", "`--inputs`");
        // The summary's figure is the summary itself.
        let args = strings(&[
            "trials",
            "--config=grid.toml",
            "--out=t.csv",
            "--summary=s.svg",
        ]);
        refused(&inputs, &args, "--summary", "`--summary`");
        // `plot A.svg --out A` would draw over the trace it reads.
        let inputs = Inputs::new(&format!("plot-{how:?}"));
        std::fs::rename(inputs.dir.join("trace.csv"), inputs.dir.join("t.svg")).unwrap();
        let path = spell(&inputs.dir, "t.svg", how);
        let stem = path.trim_end_matches(".svg");
        let stem = match how {
            // A link's own name ends in no `.svg`: name it with one.
            Spelling::Symlink | Spelling::Hardlink => {
                std::fs::rename(inputs.dir.join(&path), inputs.dir.join("l.svg")).unwrap();
                "l".to_string()
            }
            _ => stem.to_string(),
        };
        let args = strings(&["plot", "t.svg", &format!("--out={stem}")]);
        refused(&inputs, &args, "--out", "trace");
    }
}

/// Nothing is written that was not asked for: `sim`, `coordinator` and
/// `launch` without `--out` write no trace (and say so), and `trials`
/// needs `--out`, so that two grids never share a `./trials.csv` unasked.
#[test]
fn no_file_is_written_unless_named() {
    let dir = tmp("clobber-unasked");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for command in ["sim", "launch"] {
        let out = run_with_timeout(
            Command::new(BIN)
                .current_dir(&dir)
                .args([command, "--ticks=3"]),
            Duration::from_secs(120),
        );
        let text = ok(&out);
        assert!(
            text.contains("trace                none written (--out FILE writes one)"),
            "{text}"
        );
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert!(left.is_empty(), "{command} wrote {left:?}");
    }
    std::fs::write(dir.join("grid.toml"), "ticks = 3\n").unwrap();
    let out = run_with_timeout(
        Command::new(BIN)
            .current_dir(&dir)
            .args(["trials", "--config=grid.toml"]),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("--out <OUT>"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}
