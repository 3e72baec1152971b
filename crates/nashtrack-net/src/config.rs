//! Zenoh session configuration in the zenoh examples' style.

/// `--mode`, `--connect`, `--listen`, `--zenoh-config`, resolved.
#[derive(Clone, Debug, Default)]
pub struct ZenohOptions {
    /// `peer`, `router` or `client`; peer when not given.
    pub mode: Option<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// A zenoh json5 config file; the options above override it.
    pub config_file: Option<std::path::PathBuf>,
    /// How long `zenoh::open` keeps trying the `connect` endpoints (ms).
    pub connect_timeout_ms: Option<u64>,
    /// This process's `user:password` file (user/password authentication).
    pub credentials: Option<std::path::PathBuf>,
    /// The `user:password` dictionary links are checked against.
    pub dictionary: Option<std::path::PathBuf>,
    /// An `access_control` block (json5), see [`crate::security::acl_json5`].
    pub acl: Option<String>,
    /// Mutual TLS for `quic/` links: the run's CA and this process's
    /// certificate and key ([`crate::security::Secrets`]).
    pub tls: Option<TlsFiles>,
}

/// The files of mutual TLS: links are encrypted, and both ends must show
/// a certificate signed by the run's CA. The certificate serves both for
/// listening and for connecting.
#[derive(Clone, Debug, PartialEq)]
pub struct TlsFiles {
    /// The run's CA certificate (PEM): the only one trusted.
    pub ca: std::path::PathBuf,
    /// This process's certificate (PEM), signed by the CA.
    pub cert: std::path::PathBuf,
    /// Its private key (PEM).
    pub key: std::path::PathBuf,
}

/// The transmit queue of every link holds this many batches: Zenoh's
/// maximum. Player processes and the coordinator publish from inside the
/// receive callback on the one thread that also transmits
/// ([`crate::ZENOH_RUNTIME`]; hosts and routers, which do wait on full
/// queues, receive and transmit on threads of their own:
/// [`crate::ZENOH_RUNTIME_HOST`]), and
/// every `express` message takes a batch of its own until that thread
/// writes it out. A callback that queued more messages on one link than
/// the queue holds would wait for itself (Zenoh's default of 2 did, in
/// client mode). A callback queues at most a few (a report, an iterate, a
/// tick per link), so 16 leaves a wide margin. Batches are allocated lazily:
/// an idle queue costs nothing.
pub const TX_QUEUE_BATCHES: usize = 16;

const TX_QUEUE_KEY: &str = "transport/link/tx/queue/size/data";

/// The largest zenoh config file read, in bytes (1 MiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Reads a zenoh config file of at most [`MAX_CONFIG_BYTES`].
fn read_config(p: &std::path::Path) -> Result<(), String> {
    use std::io::Read;
    let f = std::fs::File::open(p).map_err(|e| format!("cannot read it: {e}"))?;
    let mut bytes = Vec::new();
    f.take(MAX_CONFIG_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read it: {e}"))?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(format!(
            "it is larger than {MAX_CONFIG_BYTES} bytes, the limit for this file"
        ));
    }
    String::from_utf8(bytes)
        .map(|_| ())
        .map_err(|_| "it is not UTF-8 text".to_string())
}

/// A zenoh error as people read it: zenoh's errors end in ` at
/// <source path of the build machine>:<line>`, and some wrap a Debug dump.
pub(crate) fn for_people(e: &dyn std::fmt::Display) -> String {
    let text = e.to_string();
    let text = match text.rfind(" at /") {
        Some(i) => &text[..i],
        None => &text,
    };
    match text.find("msg: \"") {
        // `Json5Err(Message { msg: "...", location: .. })`: the message.
        Some(i) => {
            let rest = &text[i + 6..];
            rest.split('"').next().unwrap_or(rest).to_string()
        }
        None => text.to_string(),
    }
}

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", items.join(","))
}

impl ZenohOptions {
    /// Builds the zenoh config: multicast scouting off (loopback and
    /// compose networks have no multicast to rely on), explicit endpoints.
    pub fn build(&self) -> crate::NetResult<zenoh::Config> {
        let mut c = match &self.config_file {
            Some(p) => {
                // Its size is checked first (`/dev/zero` is refused at
                // once); zenoh then reads it by its extension (json5, yaml).
                read_config(p)
                    .map_err(|e| crate::error::invalid!("zenoh config {}: {e}", p.display()))?;
                zenoh::Config::from_file(p).map_err(|e| {
                    crate::error::invalid!(
                        "invalid zenoh config {}: {}",
                        p.display(),
                        for_people(&e)
                    )
                })?
            }
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value).map_err(|e| {
                crate::error::invalid!("invalid zenoh setting {key} = {value}: {}", for_people(&*e))
            })
        };
        for (field, list) in [("connect", &self.connect), ("listen", &self.listen)] {
            for e in list {
                if zenoh::config::EndPoint::try_from(e.clone()).is_err() {
                    crate::error::bail!(
                        "invalid `{field}` endpoint {e:?}: must be PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"
                    );
                }
            }
        }
        // Flags override the file; without a file, nashtrack's defaults:
        // peer mode, multicast scouting off, retry `connect` endpoints.
        let from_file = self.config_file.is_some();
        let mode = match (&self.mode, from_file) {
            (Some(m), _) => Some(m.clone()),
            (None, false) => Some("peer".to_string()),
            (None, true) => None,
        };
        if let Some(mode) = mode {
            if !["peer", "router", "client"].contains(&mode.as_str()) {
                crate::error::bail!("invalid `mode`: must be peer, router or client, got {mode}");
            }
            set(&mut c, "mode", format!("{mode:?}"))?;
        }
        if !from_file {
            set(&mut c, "scouting/multicast/enabled", "false".into())?;
            // Every link a run needs is given explicitly (player to
            // coordinator, player to neighbour, client to router). Gossip
            // would add the rest: each peer connects to every peer it hears
            // of, so the coordinator's knowledge of all N players made a
            // full mesh of N^2 / 2 links, and start-up collapsed near
            // N = 100 (issue #16).
            set(&mut c, "scouting/gossip/enabled", "false".into())?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", json_list(&self.listen))?;
        }
        if let (Some(ms), false) = (self.connect_timeout_ms, from_file) {
            // Keep retrying the endpoints for this long (a player may start
            // before the router), then fail instead of running unconnected.
            set(&mut c, "connect/timeout_ms", ms.to_string())?;
            set(&mut c, "connect/exit_on_failure", "true".into())?;
        }
        if let Some(path) = &self.credentials {
            let (user, password) = crate::security::read_credentials(path)?;
            set(&mut c, "transport/auth/usrpwd/user", format!("{user:?}"))?;
            set(
                &mut c,
                "transport/auth/usrpwd/password",
                format!("{password:?}"),
            )?;
        }
        if let Some(path) = &self.dictionary {
            if !path.exists() {
                crate::error::bail!("invalid `dictionary`: {} does not exist", path.display());
            }
            set(
                &mut c,
                "transport/auth/usrpwd/dictionary_file",
                format!("{:?}", path.display().to_string()),
            )?;
        }
        if let Some(acl) = &self.acl {
            set(&mut c, "access_control", acl.clone())?;
        }
        if let Some(tls) = &self.tls {
            let file = |what: &str, p: &std::path::Path| {
                if p.is_file() {
                    Ok(format!("{:?}", p.display().to_string()))
                } else {
                    Err(crate::error::invalid!(
                        "invalid `tls-{what}`: {} is not a file",
                        p.display()
                    ))
                }
            };
            let (ca, cert, key) = (
                file("ca", &tls.ca)?,
                file("cert", &tls.cert)?,
                file("key", &tls.key)?,
            );
            let tls_key = |k: &str| format!("transport/link/tls/{k}");
            set(&mut c, &tls_key("root_ca_certificate"), ca)?;
            set(&mut c, &tls_key("listen_certificate"), cert.clone())?;
            set(&mut c, &tls_key("listen_private_key"), key.clone())?;
            set(&mut c, &tls_key("connect_certificate"), cert)?;
            set(&mut c, &tls_key("connect_private_key"), key)?;
            set(&mut c, &tls_key("enable_mtls"), "true".into())?;
        }
        // Not a default but a condition of nashtrack's threading, so a
        // config file's smaller value is raised too.
        let queue: usize = c
            .get_json(TX_QUEUE_KEY)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        if queue < TX_QUEUE_BATCHES {
            set(&mut c, TX_QUEUE_KEY, TX_QUEUE_BATCHES.to_string())?;
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_errors_lose_the_build_machine_s_paths_and_debug_dumps() {
        assert_eq!(
            for_people(&"Unable to connect to any of [tcp/r:7447]. Timeout! at /root/.cargo/registry/src/x/zenoh-1.10.2/src/net/runtime/orchestrator.rs:388."),
            "Unable to connect to any of [tcp/r:7447]. Timeout!"
        );
        assert_eq!(
            for_people(&"Json5Err(Message { msg: \"unexpected character\", location: None }) at /root/x.rs:1."),
            "unexpected character"
        );
    }

    fn queue(o: &ZenohOptions) -> String {
        o.build().unwrap().get_json(TX_QUEUE_KEY).unwrap()
    }

    #[test]
    fn the_transmit_queue_holds_sixteen_batches_even_when_a_file_says_fewer() {
        assert_eq!(queue(&ZenohOptions::default()), "16");
        let dir = std::env::temp_dir().join(format!("nashtrack-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("small-queue.json5");
        std::fs::write(
            &file,
            "{ transport: { link: { tx: { queue: { size: { data: 2 } } } } } }",
        )
        .unwrap();
        let o = ZenohOptions {
            config_file: Some(file),
            ..Default::default()
        };
        let raised = queue(&o);
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(raised, "16");
    }
}
