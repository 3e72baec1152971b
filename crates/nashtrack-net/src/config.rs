//! Zenoh session configuration in the zenoh examples' style.

use anyhow::Context;

/// `--mode`, `--connect`, `--listen`, `--zenoh-config`, resolved.
#[derive(Clone, Debug, Default)]
pub struct ZenohOptions {
    /// `peer`, `router` or `client`; peer when not given.
    pub mode: Option<String>,
    pub connect: Vec<String>,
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
}

fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", items.join(","))
}

impl ZenohOptions {
    /// Builds the zenoh config: multicast scouting off (loopback and
    /// compose networks have no multicast to rely on), explicit endpoints.
    pub fn build(&self) -> anyhow::Result<zenoh::Config> {
        let mut c = match &self.config_file {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("invalid zenoh config {}", p.display()))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| anyhow::anyhow!("invalid zenoh setting {key} = {value}: {e}"))
        };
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
                anyhow::bail!("invalid `mode`: must be peer, router or client, got {mode}");
            }
            set(&mut c, "mode", format!("{mode:?}"))?;
        }
        if !from_file {
            set(&mut c, "scouting/multicast/enabled", "false".into())?;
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
                anyhow::bail!("invalid `dictionary`: {} does not exist", path.display());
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
        Ok(c)
    }
}
