//! Key expressions of one run (see docs/protocol.md).

/// All keys of run `run`, under `nashtrack/<run as 16 hex digits>/`.
#[derive(Clone, Debug)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys of run `run`.
    pub fn new(run: u64) -> Self {
        Keys {
            prefix: format!("nashtrack/{run:016x}"),
        }
    }
    /// `nashtrack/<run>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// Ticks, published by the coordinator.
    pub fn tick(&self) -> String {
        format!("{}/tick", self.prefix)
    }
    /// Player `i`'s ticks, carrying the live inputs it reads, in a game
    /// with live inputs (docs/inputs.md); the others read [`Keys::tick`].
    pub fn tick_for(&self, i: u32) -> String {
        format!("{}/tick/{i}", self.prefix)
    }
    /// A live input's values, published by anyone (UTF-8 decimal text).
    pub fn input(&self, name: &str) -> String {
        format!("{}/input/{name}", self.prefix)
    }
    /// Every live input.
    pub fn all_inputs(&self) -> String {
        format!("{}/input/*", self.prefix)
    }
    /// The input a key of [`Keys::all_inputs`] names.
    pub fn input_name<'k>(&self, key: &'k str) -> Option<&'k str> {
        key.strip_prefix(&self.prefix)?.strip_prefix("/input/")
    }
    /// Stop/abort, published by the coordinator.
    pub fn control(&self) -> String {
        format!("{}/control", self.prefix)
    }
    /// Completed ticks for observers, published by the coordinator.
    pub fn rows(&self) -> String {
        format!("{}/row", self.prefix)
    }
    /// The run's status for observers, published by the coordinator.
    pub fn status(&self) -> String {
        format!("{}/status", self.prefix)
    }
    /// Player `i`'s correction iterates.
    pub fn iterate(&self, i: u32) -> String {
        format!("{}/iterate/{i}", self.prefix)
    }
    /// Player `i`'s reports to the coordinator.
    pub fn report(&self, i: u32) -> String {
        format!("{}/report/{i}", self.prefix)
    }
    /// Every player's reports.
    pub fn all_reports(&self) -> String {
        format!("{}/report/*", self.prefix)
    }
    /// Liveliness: host `h` (its lowest player; a player process is a
    /// host of one) is up and subscribed, holding the players `seats`
    /// names ([`Keys::seats`]); the last chunk is its settings'
    /// fingerprint.
    pub fn alive_host(&self, h: u32, seats: &str, fingerprint: &str) -> String {
        format!("{}/alive/host/{h}/{seats}/{fingerprint}", self.prefix)
    }
    /// Every host's alive token.
    pub fn all_alive_hosts(&self) -> String {
        format!("{}/alive/host/*/*/*", self.prefix)
    }
    /// Liveliness: every seat of host `h` has seen its neighbours and the
    /// coordinator; the last chunk is its settings' fingerprint
    /// ([`nashtrack_core::fingerprint::Fingerprint::key`]).
    pub fn ready_host(&self, h: u32, seats: &str, fingerprint: &str) -> String {
        format!("{}/ready/host/{h}/{seats}/{fingerprint}", self.prefix)
    }
    /// Every host's ready token.
    pub fn all_ready_hosts(&self) -> String {
        format!("{}/ready/host/*/*/*", self.prefix)
    }
    /// The alive and ready tokens of player `i` as a host of one,
    /// whatever their fingerprint (for the ACL).
    pub fn tokens_of_player(&self, i: u32) -> [String; 2] {
        [
            format!("{}/alive/host/{i}/{i}/*", self.prefix),
            format!("{}/ready/host/{i}/{i}/*", self.prefix),
        ]
    }

    /// The tokens of a player process of wire version 5 or before
    /// (`alive/player/<i>/<fp>`): the coordinator listens for them only
    /// to refuse such a process by name.
    pub fn old_alive_players(&self) -> String {
        format!("{}/alive/player/*/*", self.prefix)
    }

    /// The chunk of a host's tokens that names its seats: runs of
    /// consecutive ids as `a..=b`, comma-separated (`0..=624,700`).
    pub fn seats(ids: impl IntoIterator<Item = u32>) -> String {
        nashtrack_core::ids::ranges(ids.into_iter().map(u64::from), ",")
    }

    /// The seats a host token names, in increasing order: `None` when the
    /// chunk does not read, is not increasing, or names more than `limit`
    /// players (no token makes a process count further than the run).
    pub fn seats_of(&self, key: &str, limit: usize) -> Option<Vec<u32>> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        let chunk = match rest.split('/').collect::<Vec<_>>().as_slice() {
            ["alive" | "ready", "host", _, seats, _] => *seats,
            _ => return None,
        };
        let mut out: Vec<u32> = Vec::new();
        for part in chunk.split(',') {
            let (a, b) = match part.split_once("..=") {
                Some((a, b)) => (a.parse::<u32>().ok()?, b.parse::<u32>().ok()?),
                None => {
                    let a = part.parse::<u32>().ok()?;
                    (a, a)
                }
            };
            let span = (b as usize).checked_sub(a as usize)?.checked_add(1)?;
            if out.last().is_some_and(|&l| l >= a) || out.len().saturating_add(span) > limit {
                return None;
            }
            out.extend(a..=b);
        }
        Some(out)
    }
    /// Rejoin instructions for player `i`, published by the coordinator.
    pub fn rejoin(&self, i: u32) -> String {
        format!("{}/rejoin/{i}", self.prefix)
    }
    /// Every player's rejoin instructions (a host takes its seats').
    pub fn all_rejoins(&self) -> String {
        format!("{}/rejoin/*", self.prefix)
    }
    /// Liveliness: the coordinator's session is up and subscribed; the last
    /// chunk is its settings' fingerprint.
    pub fn alive_coordinator(&self, fingerprint: &str) -> String {
        format!("{}/alive/coordinator/{fingerprint}", self.prefix)
    }
    /// The coordinator's token, whatever its fingerprint.
    pub fn alive_coordinator_any(&self) -> String {
        format!("{}/alive/coordinator/*", self.prefix)
    }

    /// For a token whose fingerprint is not `mine`: `Some(theirs)`
    /// (`theirs` is `None` when it does not read); `None` when it is
    /// `mine`. Call it for token keys only.
    pub fn foreign_fingerprint(
        &self,
        key: &str,
        mine: &nashtrack_core::fingerprint::Fingerprint,
    ) -> Option<Option<nashtrack_core::fingerprint::Fingerprint>> {
        let theirs = self.fingerprint_of(key);
        (theirs.as_ref() != Some(mine)).then_some(theirs)
    }

    /// The settings' fingerprint a ready or coordinator token carries.
    pub fn fingerprint_of(&self, key: &str) -> Option<nashtrack_core::fingerprint::Fingerprint> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        match rest.split('/').collect::<Vec<_>>().as_slice() {
            ["ready" | "alive", "host", _, _, fp] | ["alive", "coordinator", fp] => {
                nashtrack_core::fingerprint::Fingerprint::parse(fp)
            }
            _ => None,
        }
    }

    /// What a received key is, if it belongs to this run.
    pub fn classify(&self, key: &str) -> Option<Key> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        let id = |s: &str| s.parse::<u32>().ok();
        Some(match rest.split('/').collect::<Vec<_>>().as_slice() {
            ["tick"] => Key::Tick,
            ["tick", i] => Key::TickFor(id(i)?),
            ["input", _] => Key::Input,
            ["control"] => Key::Control,
            ["row"] => Key::Rows,
            ["status"] => Key::Status,
            ["iterate", i] => Key::Iterate(id(i)?),
            ["report", i] => Key::Report(id(i)?),
            ["alive", "host", h, _, _] => Key::AliveHost(id(h)?),
            ["ready", "host", h, _, _] => Key::ReadyHost(id(h)?),
            ["alive", "player", i, _] => Key::OldPlayer(id(i)?),
            ["alive", "coordinator", _] => Key::AliveCoordinator,
            ["rejoin", i] => Key::Rejoin(id(i)?),
            _ => return None,
        })
    }
}

/// What a key of the run is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// The ticks.
    Tick,
    /// Player `i`'s ticks, with its live inputs.
    TickFor(u32),
    /// A live input's value.
    Input,
    /// Stop and abort.
    Control,
    /// Completed ticks, for observers.
    Rows,
    /// The run's status, for observers.
    Status,
    /// Player `i`'s iterates.
    Iterate(u32),
    /// Player `i`'s reports.
    Report(u32),
    /// Host `h`'s alive token.
    AliveHost(u32),
    /// Host `h`'s ready token.
    ReadyHost(u32),
    /// The token of player `i`'s process of wire version 5 or before.
    OldPlayer(u32),
    /// The coordinator's token.
    AliveCoordinator,
    /// Rejoin instructions for player `i`.
    Rejoin(u32),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_classify_back() {
        let k = Keys::new(0xabc);
        assert_eq!(k.tick(), "nashtrack/0000000000000abc/tick");
        assert_eq!(k.classify(&k.iterate(3)), Some(Key::Iterate(3)));
        assert_eq!(k.classify(&k.report(4)), Some(Key::Report(4)));
        assert_eq!(k.classify(&k.rows()), Some(Key::Rows));
        assert_eq!(k.classify(&k.status()), Some(Key::Status));
        assert_eq!(k.classify(&k.tick_for(2)), Some(Key::TickFor(2)));
        assert_eq!(k.classify(&k.input("bx")), Some(Key::Input));
        assert_eq!(k.input_name(&k.input("bx")), Some("bx"));
        let fp = nashtrack_core::fingerprint::Fingerprint::of(&nashtrack_core::Settings::paper());
        let key = fp.key();
        let seats = Keys::seats([0, 1, 2, 7]);
        assert_eq!(seats, "0..=2,7");
        assert_eq!(
            k.classify(&k.ready_host(1, &seats, &key)),
            Some(Key::ReadyHost(1))
        );
        assert_eq!(
            k.classify(&k.alive_host(2, &seats, &key)),
            Some(Key::AliveHost(2))
        );
        assert_eq!(
            k.classify(&k.alive_coordinator(&key)),
            Some(Key::AliveCoordinator)
        );
        // The fingerprint comes back from every token, and the seats from
        // a host's.
        for token in [
            k.ready_host(1, &seats, &key),
            k.alive_host(2, &seats, &key),
            k.alive_coordinator(&key),
        ] {
            assert_eq!(k.fingerprint_of(&token), Some(fp.clone()));
        }
        assert_eq!(
            k.seats_of(&k.alive_host(0, &seats, &key), 10),
            Some(vec![0, 1, 2, 7])
        );
        // Hostile seats: too many, not increasing, not numbers.
        for bad in ["0..=4294967295", "3,2", "1..=0", "x", "", "1,,2", "0..=9"] {
            assert_eq!(k.seats_of(&k.alive_host(0, bad, &key), 5), None, "{bad}");
        }
        assert_eq!(k.fingerprint_of(&k.alive_host(2, "2", "forged")), None);
        assert_eq!(k.classify(&format!("{}/alive/host/2", k.prefix())), None);
        assert_eq!(
            k.classify(&format!("{}/alive/player/3/{key}", k.prefix())),
            Some(Key::OldPlayer(3))
        );
        assert_eq!(k.classify("nashtrack/0000000000000abd/tick"), None);
        assert_eq!(k.classify(&format!("{}x", k.tick())), None);
        assert_eq!(k.classify("nashtrack/0000000000000abc/iterate/x"), None);
    }
}
