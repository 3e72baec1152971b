//! Authentication and access control for a run.
//!
//! Every process authenticates with Zenoh's user/password scheme: users
//! `coordinator` and `player-<i>`, passwords generated per run. A node
//! that holds the run's dictionary refuses any link whose other end cannot
//! authenticate. On top of that, Zenoh's access control (ACL) lets only
//! `player-<i>` put on player i's iterate and report keys and declare its
//! liveliness tokens (as a host of player i alone: a host of several is
//! not run with `--secure`), and only the `coordinator` put on the tick, control
//! and rejoin keys and declare its token; subscriptions are allowed to
//! every authenticated member.
//! The ACL is enforced by each receiving node on its ingress, so in peer
//! mode every process enforces it; in client mode the router does.
//!
//! Links are encrypted with QUIC (TLS 1.3) and mutual TLS: each run gets
//! its own certificate authority, which signs one certificate per process
//! (and the router's, valid for the host names it is reached by); every
//! link end trusts that CA only and demands the other end's certificate.
//! The CA's private key is never written: no certificate can be added to
//! a run after its secrets are made.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::error::Context;

use crate::keys::Keys;

/// The user name of player `i`.
pub fn player_user(i: u32) -> String {
    format!("player-{i}")
}

/// The coordinator's user name.
pub const COORDINATOR_USER: &str = "coordinator";

/// The user name of a run's watcher (`nashtrack watch`): it may subscribe
/// to the run and nothing else.
pub const WATCHER_USER: &str = "watcher";

/// The user name that may publish a run's live inputs (docs/inputs.md):
/// `input/<name>` and nothing else.
pub const INPUTS_USER: &str = "inputs";

/// Where a run's secrets live: `dictionary` (every `user:password`) and
/// one `<user>.cred` file per process (its own `user:password`).
#[derive(Clone, Debug)]
pub struct Secrets {
    /// The folder the files are in.
    pub dir: PathBuf,
}

impl Secrets {
    /// The router's `user:password` dictionary.
    pub fn dictionary(&self) -> PathBuf {
        self.dir.join("dictionary")
    }

    /// `user`'s credentials file.
    pub fn credentials(&self, user: &str) -> PathBuf {
        self.dir.join(format!("{user}.cred"))
    }

    /// The run's CA certificate.
    pub fn ca(&self) -> PathBuf {
        self.dir.join("ca.pem")
    }

    /// The mutual-TLS files of `user` ([`ROUTER_USER`] for the router).
    pub fn tls(&self, user: &str) -> crate::TlsFiles {
        crate::TlsFiles {
            ca: self.ca(),
            cert: self.dir.join(format!("{user}.pem")),
            key: self.dir.join(format!("{user}.key")),
        }
    }

    /// Every file [`Secrets::generate`] writes for `players` players.
    pub fn files(&self, players: usize) -> Vec<PathBuf> {
        let mut files = vec![self.ca(), self.dictionary()];
        for user in Self::users(players) {
            let tls = self.tls(&user);
            files.extend([self.credentials(&user), tls.cert, tls.key]);
        }
        let router = self.tls(ROUTER_USER);
        files.extend([router.cert, router.key]);
        files
    }

    /// The users with credentials: the coordinator, the watcher, the
    /// inputs' publisher and each player.
    fn users(players: usize) -> impl Iterator<Item = String> {
        [COORDINATOR_USER, WATCHER_USER, INPUTS_USER]
            .into_iter()
            .map(String::from)
            .chain((0..players as u32).map(player_user))
    }

    /// Creates fresh credentials for the coordinator and `players` players
    /// in `dir` (a new folder, created private to the owner, mode 0700, or
    /// an existing empty one; one that holds files is refused; every file
    /// 0600 from the moment it exists): passwords, and a
    /// new CA with a certificate for every process and one for the router,
    /// valid for `localhost`, `127.0.0.1` and `router_hosts` (the names or
    /// addresses the processes connect to it by).
    pub fn generate(
        dir: &Path,
        players: usize,
        router_hosts: &[String],
    ) -> crate::NetResult<Secrets> {
        // Checked before anything is written: a name that cannot be in a
        // certificate would only fail later, at the router's handshake.
        if let Some(bad) = router_hosts.iter().find(|h| !host_name(h)) {
            crate::error::bail!(
                "invalid `host` {bad:?}: must be an IP address or a DNS name (letters, digits, `-` and `.`)"
            );
        }
        private_dir(dir)?;
        let secrets = Secrets {
            dir: dir.to_path_buf(),
        };
        let ca = RunCa::new()?;
        write_private(&secrets.ca(), &ca.cert.pem())?;
        let mut dictionary = String::new();
        for user in Self::users(players) {
            let line = format!("{user}:{}\n", random_password()?);
            write_private(&secrets.credentials(&user), &line)?;
            dictionary.push_str(&line);
            ca.issue(&secrets.tls(&user), &user, &[])?;
        }
        write_private(&secrets.dictionary(), &dictionary)?;
        let mut hosts = vec!["localhost".to_string(), "127.0.0.1".to_string()];
        hosts.extend(router_hosts.iter().cloned());
        ca.issue(&secrets.tls(ROUTER_USER), ROUTER_USER, &hosts)?;
        Ok(secrets)
    }
}

/// Whether `h` is an IP address or a DNS host name (RFC 1123 labels).
pub fn host_name(h: &str) -> bool {
    if h.parse::<std::net::IpAddr>().is_ok() {
        return true;
    }
    let label = |l: &str| {
        (1..=63).contains(&l.len())
            && l.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
            && !l.starts_with('-')
            && !l.ends_with('-')
    };
    (1..=253).contains(&h.len()) && h.trim_end_matches('.').split('.').all(label)
}

/// The router's certificate name.
pub const ROUTER_USER: &str = "router";

/// A run's certificate authority, alive only while the secrets are made.
struct RunCa {
    cert: rcgen::Certificate,
    key: rcgen::KeyPair,
}

impl RunCa {
    fn new() -> crate::NetResult<RunCa> {
        use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, KeyUsagePurpose};
        let key = rcgen::KeyPair::generate().context("cannot make the run's CA key")?;
        let mut p =
            CertificateParams::new(Vec::<String>::new()).context("cannot make the run's CA")?;
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.distinguished_name
            .push(DnType::CommonName, "nashtrack run CA");
        p.key_usages = vec![
            KeyUsagePurpose::KeyCertSign,
            KeyUsagePurpose::CrlSign,
            KeyUsagePurpose::DigitalSignature,
        ];
        let cert = p.self_signed(&key).context("cannot make the run's CA")?;
        Ok(RunCa { cert, key })
    }

    /// Writes a certificate for `name`, valid for `hosts` (DNS names or IP
    /// addresses), good for both ends of a link.
    fn issue(&self, files: &crate::TlsFiles, name: &str, hosts: &[String]) -> crate::NetResult<()> {
        use rcgen::{CertificateParams, DnType, ExtendedKeyUsagePurpose};
        let key = rcgen::KeyPair::generate().context("cannot make a key")?;
        let mut p = CertificateParams::new(hosts.to_vec())
            .with_context(|| format!("invalid host names {hosts:?}"))?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = p
            .signed_by(&key, &self.cert, &self.key)
            .with_context(|| format!("cannot sign the certificate of {name}"))?;
        write_private(&files.cert, &cert.pem())?;
        write_private(&files.key, &key.serialize_pem())
    }
}

/// Makes `dir` ready for a run's secrets without touching anything of the
/// user's: a folder that does not exist is created private to the owner
/// (mode 0700, with any missing parents); an existing empty folder is used
/// as it is, its mode left alone (every file written into it is 0600); a
/// folder that holds anything, or a path that is not a folder, is refused
/// before anything is written, as the secrets would replace its files.
fn private_dir(dir: &Path) -> crate::NetResult<()> {
    match std::fs::read_dir(dir) {
        Ok(mut entries) => match entries.next() {
            None => return Ok(()),
            Some(first) => {
                let name = first.map_or_else(
                    |_| "?".into(),
                    |e| e.file_name().to_string_lossy().into_owned(),
                );
                crate::error::bail!(
                    "secrets folder {} already holds files ({name}, ...): give a folder that does not exist or is empty; nothing was written",
                    dir.display()
                );
            }
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => crate::error::bail!(
            "secrets folder {}: {e}: give a folder that does not exist or is empty",
            dir.display()
        ),
    }
    let mut b = std::fs::DirBuilder::new();
    b.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        b.mode(0o700);
    }
    b.create(dir)
        .with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(())
}

/// Writes `text` to `path`, readable by the owner only from the moment
/// the file exists: it goes to a fresh 0600 file beside `path`, which is
/// then renamed over it (an existing file's mode is never reused).
fn write_private(path: &Path, text: &str) -> crate::NetResult<()> {
    let context = || format!("cannot write {}", path.display());
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.mode(0o600);
    }
    let written = opts
        .open(&tmp)
        .and_then(|mut f| f.write_all(text.as_bytes()).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.with_context(context)
}

/// 128 random bits from the operating system, as hex.
fn random_password() -> crate::NetResult<String> {
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("cannot read /dev/urandom for a password")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Reads a `user:password` credentials file.
pub fn read_credentials(path: &Path) -> crate::NetResult<(String, String)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read credentials {}", path.display()))?;
    let line = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    match line.trim().split_once(':') {
        Some((u, p)) if !u.is_empty() && !p.is_empty() => Ok((u.to_string(), p.to_string())),
        _ => crate::error::bail!(
            "invalid credentials {}: expected one line `user:password`",
            path.display()
        ),
    }
}

/// The access-control configuration (zenoh json5) for a run.
pub fn acl_json5(run: u64, players: usize) -> String {
    let keys = Keys::new(run);
    let q = |s: String| format!("{s:?}");
    let all_users: Vec<String> = std::iter::once(COORDINATOR_USER.to_string())
        .chain((0..players as u32).map(player_user))
        .map(q)
        .collect();
    // Subscriptions anywhere under the run's prefix; liveliness tokens
    // only on one's own keys (below), so that no member can make a player
    // look alive, ready or gone; anything may go out to a member.
    let mut rules = vec![
        format!(
            r#"{{ id: "declare", messages: ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"], flows: ["ingress", "egress"], permission: "allow", key_exprs: [{}] }}"#,
            q(format!("{}/**", keys.prefix()))
        ),
        format!(
            r#"{{ id: "send", messages: ["put", "delete", "liveliness_token"], flows: ["egress"], permission: "allow", key_exprs: [{}] }}"#,
            q(format!("{}/**", keys.prefix()))
        ),
        format!(
            r#"{{ id: "from-coordinator", messages: ["put"], flows: ["ingress"], permission: "allow", key_exprs: [{}, {}, {}, {}, {}, {}] }}"#,
            q(keys.tick()),
            q(format!("{}/tick/*", keys.prefix())),
            q(keys.control()),
            q(format!("{}/rejoin/*", keys.prefix())),
            q(keys.rows()),
            q(keys.status())
        ),
        format!(
            r#"{{ id: "token-coordinator", messages: ["liveliness_token"], flows: ["ingress"], permission: "allow", key_exprs: [{}] }}"#,
            q(keys.alive_coordinator_any())
        ),
        format!(
            r#"{{ id: "from-inputs", messages: ["put"], flows: ["ingress"], permission: "allow", key_exprs: [{}] }}"#,
            q(keys.all_inputs())
        ),
    ];
    let mut subjects = vec![
        format!(
            r#"{{ id: "members", usernames: [{}] }}"#,
            all_users.join(", ")
        ),
        format!(
            r#"{{ id: "coordinator", usernames: [{}] }}"#,
            q(COORDINATOR_USER.into())
        ),
        // The watcher may subscribe and be sent what it subscribed to:
        // nothing it sends is let in (no put, no token).
        format!(
            r#"{{ id: "observers", usernames: [{}] }}"#,
            q(WATCHER_USER.into())
        ),
        format!(
            r#"{{ id: "inputs", usernames: [{}] }}"#,
            q(INPUTS_USER.into())
        ),
    ];
    let mut policies = vec![
        r#"{ rules: ["declare", "send"], subjects: ["members", "observers"] }"#.to_string(),
        r#"{ rules: ["from-coordinator", "token-coordinator"], subjects: ["coordinator"] }"#
            .to_string(),
        r#"{ rules: ["from-inputs"], subjects: ["inputs"] }"#.to_string(),
    ];
    for i in 0..players as u32 {
        rules.push(format!(
            r#"{{ id: "from-player-{i}", messages: ["put"], flows: ["ingress"], permission: "allow", key_exprs: [{}, {}] }}"#,
            q(keys.iterate(i)),
            q(keys.report(i))
        ));
        rules.push(format!(
            r#"{{ id: "token-player-{i}", messages: ["liveliness_token"], flows: ["ingress"], permission: "allow", key_exprs: [{}, {}] }}"#,
            q(keys.tokens_of_player(i)[0].clone()),
            q(keys.tokens_of_player(i)[1].clone())
        ));
        subjects.push(format!(
            r#"{{ id: "player-{i}", usernames: [{}] }}"#,
            q(player_user(i))
        ));
        policies.push(format!(
            r#"{{ rules: ["from-player-{i}", "token-player-{i}"], subjects: ["player-{i}"] }}"#
        ));
    }
    format!(
        "{{ enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}] }}",
        rules.join(", "),
        subjects.join(", "),
        policies.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn router_host_names_are_checked_before_anything_is_written() {
        for ok in ["router", "a.example.org", "10.0.0.1", "::1", "site-c"] {
            assert!(host_name(ok), "{ok}");
        }
        for bad in ["bad host!", "", "-a", "a..b", "x/y", &"a".repeat(64)] {
            assert!(!host_name(bad), "{bad}");
        }
        let dir = std::env::temp_dir().join(format!("nashtrack-badhost-{}", std::process::id()));
        let e = Secrets::generate(&dir, 2, &["bad host!".into()])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("invalid `host` \"bad host!\""), "{e}");
        assert!(!dir.exists());
    }

    /// A folder removed when dropped, even when the test fails.
    struct Scratch(PathBuf);
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn mode(p: &Path) -> u32 {
        use std::os::unix::fs::PermissionsExt;
        std::fs::metadata(p).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn secrets_are_private_and_readable_back() {
        let scratch = Scratch(
            std::env::temp_dir().join(format!("nashtrack-test-secrets-{}", std::process::id())),
        );
        // A new folder (and its missing parent) is made private.
        let fresh = scratch.0.join("new").join("run");
        Secrets::generate(&fresh, 1, &[]).unwrap();
        assert_eq!(mode(&fresh), 0o700);
        // An existing empty folder is used, its mode left as the user set it.
        let dir = scratch.0.join("run");
        std::fs::create_dir_all(&dir).unwrap();
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let s = Secrets::generate(&dir, 3, &["router".into()]).unwrap();
        assert_eq!(mode(&dir), 0o755);
        let (u, p) = read_credentials(&s.credentials("player-2")).unwrap();
        assert_eq!(u, "player-2");
        assert_eq!(p.len(), 32);
        let dict = std::fs::read_to_string(s.dictionary()).unwrap();
        // The coordinator, the watcher, the inputs' publisher, 3 players.
        assert_eq!(dict.lines().count(), 6);
        assert!(dict.contains(&format!("player-2:{p}")));
        for user in [
            "coordinator",
            "watcher",
            "inputs",
            "player-0",
            "player-2",
            "router",
        ] {
            let t = s.tls(user);
            assert!(std::fs::read_to_string(&t.cert)
                .unwrap()
                .contains("BEGIN CERTIFICATE"));
            assert!(std::fs::read_to_string(&t.key)
                .unwrap()
                .contains("PRIVATE KEY"));
        }
        assert!(std::fs::read_to_string(s.ca())
            .unwrap()
            .contains("BEGIN CERTIFICATE"));
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            assert_eq!(mode(&p), 0o600, "{}", p.display());
        }
        write_private(&dir.join("bad"), "nopassword\n").unwrap();
        assert_eq!(mode(&dir.join("bad")), 0o600);
        assert!(read_credentials(&dir.join("bad")).is_err());
    }

    /// A folder that holds any file, hidden or not, even one secrets
    /// would not be written over, is refused before anything is written:
    /// its files, their contents and the folder's mode are as they were.
    /// So is a path that is a file.
    #[test]
    fn a_folder_holding_files_is_refused_untouched() {
        use std::os::unix::fs::PermissionsExt;
        let scratch = Scratch(
            std::env::temp_dir().join(format!("nashtrack-full-secrets-{}", std::process::id())),
        );
        for name in [
            "dictionary",
            "ca.pem",
            "player-0.cred",
            "notes.txt",
            ".hidden",
        ] {
            let dir = scratch.0.join(name.trim_start_matches('.'));
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o751)).unwrap();
            std::fs::write(dir.join(name), "mine\n").unwrap();
            let e = Secrets::generate(&dir, 2, &[]).unwrap_err().to_string();
            assert!(
                e.contains("already holds files") && e.contains(&dir.display().to_string()),
                "{e}"
            );
            let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
            assert_eq!(left.len(), 1, "{name}");
            assert_eq!(std::fs::read_to_string(dir.join(name)).unwrap(), "mine\n");
            assert_eq!(mode(&dir), 0o751);
        }
        let file = scratch.0.join("a-file");
        std::fs::write(&file, "mine").unwrap();
        let e = Secrets::generate(&file, 2, &[]).unwrap_err().to_string();
        assert!(e.contains("secrets folder"), "{e}");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    }

    #[test]
    fn the_acl_parses_as_zenoh_config() {
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &acl_json5(0xab, 4))
            .unwrap();
    }
}
