//! No run writes over one of its own inputs: every command lists the files
//! it reads and the files it will write, by the flag (or run-file key) that
//! names them, and [`RunFiles::check`] refuses, before anything is written,
//! an output that is the same file on disk as an input or as another
//! output.
//!
//! "The same file" is the file, not the spelling: an existing path is known
//! by its device and inode (so a symbolic or a hard link to an input is
//! caught), a path that does not exist yet by its canonical folder and its
//! name (after following a dangling link to where it would create the
//! file). Devices, pipes and sockets (`/dev/null`, `/dev/stdout`) are not
//! files that can be written over, and are never compared.

use std::path::{Component, Path, PathBuf};

/// What a file is, for comparing two paths.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    /// An existing file or folder: its device and inode.
    Inode(u64, u64),
    /// A file that does not exist yet: where it would be created.
    Name(PathBuf),
}

/// A file a run reads or writes, and what names it (`--out`, `` `game` in
/// run.toml ``, ...).
#[derive(Debug, Clone)]
struct Named {
    what: String,
    path: PathBuf,
}

/// The files one run reads and writes.
#[derive(Debug, Default)]
pub struct RunFiles {
    inputs: Vec<Named>,
    outputs: Vec<Named>,
}

impl RunFiles {
    pub fn new() -> Self {
        Self::default()
    }

    /// A file the run reads, named by `what` (a flag such as `--game`).
    pub fn input(&mut self, what: impl Into<String>, path: impl AsRef<Path>) -> &mut Self {
        self.inputs.push(Named {
            what: what.into(),
            path: path.as_ref().to_path_buf(),
        });
        self
    }

    /// An optional input.
    pub fn maybe_input(&mut self, what: &str, path: Option<impl AsRef<Path>>) -> &mut Self {
        if let Some(p) = path {
            self.input(what, p);
        }
        self
    }

    /// A file the run writes, named by `what`.
    pub fn output(&mut self, what: impl Into<String>, path: impl AsRef<Path>) -> &mut Self {
        self.outputs.push(Named {
            what: what.into(),
            path: path.as_ref().to_path_buf(),
        });
        self
    }

    /// An optional output.
    pub fn maybe_output(&mut self, what: &str, path: Option<impl AsRef<Path>>) -> &mut Self {
        if let Some(p) = path {
            self.output(what, p);
        }
        self
    }

    /// The two files a figure's stem names (`STEM.svg`, `STEM.png`, as
    /// `nashtrack_report::figures::render` writes them).
    pub fn figure(&mut self, what: &str, stem: &Path) -> &mut Self {
        for ext in ["svg", "png"] {
            self.output(what, stem.with_extension(ext));
        }
        self
    }

    /// The inputs of a run's settings: its run file (`--config`), its game
    /// file and its inputs' recording, each named by the flag or by the
    /// run-file key that gave it.
    pub fn settings(
        &mut self,
        config: Option<&Path>,
        flags: &nashtrack_core::RunFile,
        s: &nashtrack_core::Settings,
    ) -> &mut Self {
        self.maybe_input("--config", config);
        let by = |key: &str, flag: bool| match (flag, config) {
            (false, Some(c)) => format!("`{key}` in {}", c.display()),
            _ => format!("--{key}"),
        };
        if let Some(g) = &s.game {
            self.input(by("game", flags.game.is_some()), &g.path);
            if let Some(nashtrack_core::settings::InputsText::Recording { path, .. }) =
                g.inputs.as_deref()
            {
                self.input(by("inputs", flags.inputs.is_some()), path);
            }
        }
        self
    }

    /// The files a Zenoh process reads: its config, credentials,
    /// dictionary and TLS files.
    pub fn net(&mut self, n: &crate::args::NetArgs) -> &mut Self {
        self.maybe_input("--zenoh-config", n.zenoh_config.as_ref())
            .maybe_input("--credentials", n.credentials.as_ref())
            .maybe_input("--dictionary", n.dictionary.as_ref())
            .tls(&n.tls)
    }

    /// The mutual-TLS files of a process.
    pub fn tls(&mut self, t: &crate::args::TlsArgs) -> &mut Self {
        self.maybe_input("--tls-ca", t.tls_ca.as_ref())
            .maybe_input("--tls-cert", t.tls_cert.as_ref())
            .maybe_input("--tls-key", t.tls_key.as_ref())
    }

    /// Refuses an output that is the same file as an input, or as another
    /// output, with one line naming both and the path.
    pub fn check(&self) -> anyhow::Result<()> {
        fn known(n: &Named) -> Option<(&Named, Identity)> {
            identity(&n.path).map(|id| (n, id))
        }
        let inputs: Vec<(&Named, Identity)> = self.inputs.iter().filter_map(known).collect();
        let mut outputs: Vec<(&Named, Identity)> = Vec::new();
        for (out, id) in self.outputs.iter().filter_map(known) {
            if let Some((inp, _)) = inputs.iter().find(|(_, i)| *i == id) {
                anyhow::bail!(
                    "{} {} is the same file as the run's input {} {}: refusing to write over it; give {} another path",
                    shown(&out.what),
                    out.path.display(),
                    shown(&inp.what),
                    inp.path.display(),
                    shown(&out.what),
                );
            }
            if let Some((other, _)) = outputs.iter().find(|(_, o)| *o == id) {
                anyhow::bail!(
                    "{} {} is the same file as {} {}: each output needs a file of its own",
                    shown(&out.what),
                    out.path.display(),
                    shown(&other.what),
                    other.path.display(),
                );
            }
            outputs.push((out, id));
        }
        Ok(())
    }
}

/// A flag in backquotes, anything else (`` `game` in run.toml ``, `trace`)
/// as it is.
fn shown(what: &str) -> String {
    match what.starts_with("--") {
        true => format!("`{what}`"),
        false => what.to_string(),
    }
}

/// What `p` is on disk, or `None` for something that is not a file one
/// could write over (a device, a pipe, a socket).
fn identity(p: &Path) -> Option<Identity> {
    match std::fs::metadata(p) {
        Ok(m) if m.is_file() || m.is_dir() => Some(inode(p, &m)),
        Ok(_) => None,
        Err(_) => Some(Identity::Name(would_create(p))),
    }
}

#[cfg(unix)]
fn inode(_: &Path, m: &std::fs::Metadata) -> Identity {
    use std::os::unix::fs::MetadataExt;
    Identity::Inode(m.dev(), m.ino())
}

#[cfg(not(unix))]
fn inode(p: &Path, _: &std::fs::Metadata) -> Identity {
    Identity::Name(std::fs::canonicalize(p).unwrap_or_else(|_| normalise(p)))
}

/// The path a file created at `p` would have: a dangling link followed to
/// its target, then the canonical folder and the name.
fn would_create(p: &Path) -> PathBuf {
    let mut p = normalise(p);
    // A chain of links longer than the kernel's limit fails to open anyway.
    for _ in 0..40 {
        match std::fs::read_link(&p) {
            Ok(target) => {
                let from = p.parent().map(Path::to_path_buf).unwrap_or_default();
                p = normalise(&from.join(target));
            }
            Err(_) => break,
        }
    }
    match (p.parent(), p.file_name()) {
        (Some(dir), Some(name)) => match std::fs::canonicalize(dir) {
            Ok(dir) => dir.join(name),
            Err(_) => p,
        },
        _ => p,
    }
}

/// `p` made absolute, with `.` and `..` resolved by name.
fn normalise(p: &Path) -> PathBuf {
    let abs = match p.is_absolute() {
        true => p.to_path_buf(),
        false => std::env::current_dir().unwrap_or_default().join(p),
    };
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

#[cfg(all(test, unix))]
mod tests {
    use super::RunFiles;
    use std::path::{Path, PathBuf};

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("nashtrack-clobber-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn refused(input: &Path, output: &Path) -> Option<String> {
        let mut f = RunFiles::new();
        f.input("--game", input).output("--out", output);
        f.check().err().map(|e| e.to_string())
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Every spelling of an input as an output is refused: the same
        /// name through `./` and `sub/..`, a symbolic link (also to a
        /// link), a hard link; any other name is not, nor is an existing
        /// other file.
        #[test]
        fn an_output_spelt_or_linked_as_an_input_is_refused(
            name in "[a-z]{1,8}(\\.[a-z]{1,3})?",
            how in 0usize..6,
            other in "[a-z]{1,8}",
        ) {
            let d = dir(&format!("p{how}"));
            let input = d.join(&name);
            std::fs::write(&input, "mine").unwrap();
            std::fs::create_dir_all(d.join("sub")).unwrap();
            let out = match how {
                0 => input.clone(),
                1 => d.join(".").join(&name),
                2 => d.join("sub").join("..").join(&name),
                3 => { let l = d.join("link"); std::os::unix::fs::symlink(&input, &l).unwrap(); l }
                4 => {
                    let l = d.join("link");
                    std::os::unix::fs::symlink(&input, &l).unwrap();
                    let l2 = d.join("sub").join("link2");
                    std::os::unix::fs::symlink("../link", &l2).unwrap();
                    l2
                }
                _ => { let l = d.join("hard"); std::fs::hard_link(&input, &l).unwrap(); l }
            };
            let e = refused(&input, &out);
            proptest::prop_assert!(e.is_some(), "{}", out.display());
            let e = e.unwrap();
            proptest::prop_assert!(e.contains("`--out`") && e.contains("--game") && e.contains(&out.display().to_string()), "{}", e);
            // A fresh name, and another existing file, are fine.
            let fresh = d.join(format!("{other}-new"));
            proptest::prop_assert!(refused(&input, &fresh).is_none());
            std::fs::write(&fresh, "x").unwrap();
            proptest::prop_assert!(refused(&input, &fresh).is_none());
            proptest::prop_assert_eq!(std::fs::read_to_string(&input).unwrap(), "mine");
            std::fs::remove_dir_all(&d).unwrap();
        }
    }

    /// Two outputs that are one file, existing or not yet, are refused,
    /// also through a dangling link to where the other would be; the null
    /// device may take any number of outputs.
    #[test]
    fn two_outputs_of_one_file_are_refused_and_the_null_device_is_not() {
        let d = dir("outs");
        let two = |a: &Path, b: &Path| {
            let mut f = RunFiles::new();
            f.output("--out", a).output("--summary-json", b);
            f.check().err().map(|e| e.to_string())
        };
        let x = d.join("x");
        let e = two(&x, &d.join("sub/../x")).unwrap();
        assert!(
            e.contains("`--summary-json`") && e.contains("`--out`"),
            "{e}"
        );
        let dangling = d.join("dangling");
        std::os::unix::fs::symlink("x", &dangling).unwrap();
        assert!(two(&x, &dangling).is_some());
        assert!(two(&x, &d.join("y")).is_none());
        let null = Path::new("/dev/null");
        assert!(two(null, null).is_none());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
