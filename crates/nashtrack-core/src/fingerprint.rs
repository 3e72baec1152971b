//! What the processes of one run must agree on, in a form short enough for
//! a key expression: a digest of every setting, and a short hash per
//! setting so that a mismatch can be named field by field.

use crate::hash::fnv;
use crate::runfile::RunFile;
use crate::settings::Settings;

/// The settings every process of a run must share, hashed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fingerprint {
    /// Per field: its name and a 16-bit hash of its value.
    fields: Vec<(&'static str, u16)>,
    digest: u64,
}

/// The settings' fields, in the order of [`RunFile`] (the run policy's
/// follow them: [`fields`]); the game file counts by its
/// text, not its path (the same file may sit at different paths on two
/// machines).
pub use crate::runfile::FIELDS;

/// Every fingerprinted field: the settings' [`FIELDS`], then the run
/// policy's ([`crate::runfile::POLICY_FIELDS`]).
pub fn fields() -> impl Iterator<Item = &'static str> {
    FIELDS
        .iter()
        .chain(crate::runfile::POLICY_FIELDS.iter())
        .copied()
}

/// How many fields a fingerprint names.
const COUNT: usize = FIELDS.len() + crate::runfile::POLICY_FIELDS.len();

impl Fingerprint {
    /// The fingerprint of a run: its settings, with a game or predictor of
    /// your own counted by its description and name.
    pub fn of_spec(spec: &crate::settings::RunSpec) -> Fingerprint {
        let mut s = spec.settings.clone();
        if let Some(desc) = &spec.custom_game {
            s.game = Some(crate::settings::GameText {
                path: "(custom)".into(),
                text: desc.clone(),
                inputs: None,
                files: Vec::new(),
            });
        }
        Fingerprint::with_predictor(&s, &spec.predictor_name())
    }

    /// The fingerprint of settings with a built-in game and predictor.
    pub fn of(s: &Settings) -> Fingerprint {
        Fingerprint::with_predictor(s, &s.predictor.name())
    }

    fn with_predictor(s: &Settings, predictor: &str) -> Fingerprint {
        let mut f = RunFile::of(s);
        f.predictor = Some(predictor.to_string());
        let values = crate::runfile::fingerprint_values(s, &f);
        debug_assert_eq!(values.len(), COUNT);
        let mut all = Vec::new();
        let fields = values
            .iter()
            .map(|(name, v)| {
                all.extend_from_slice(name.as_bytes());
                all.push(b'=');
                all.extend_from_slice(v.as_bytes());
                all.push(b'\n');
                (*name, fnv(v.as_bytes()) as u16)
            })
            .collect();
        Fingerprint {
            fields,
            digest: fnv(&all),
        }
    }

    /// As one key-expression chunk: the digest, then the field hashes.
    pub fn key(&self) -> String {
        let mut s = format!("{:016x}-", self.digest);
        for (_, h) in &self.fields {
            s.push_str(&format!("{h:04x}"));
        }
        s
    }

    /// Reads [`Fingerprint::key`] back; `None` for anything else.
    pub fn parse(key: &str) -> Option<Fingerprint> {
        let (digest, rest) = key.split_once('-')?;
        if digest.len() != 16 || rest.len() != 4 * COUNT || !rest.is_ascii() {
            return None;
        }
        let digest = u64::from_str_radix(digest, 16).ok()?;
        let fields = fields()
            .enumerate()
            .map(|(i, name)| Some((name, u16::from_str_radix(&rest[4 * i..4 * i + 4], 16).ok()?)))
            .collect::<Option<Vec<_>>>()?;
        Some(Fingerprint { fields, digest })
    }

    /// The fields whose values differ (empty when only the digest does,
    /// which a 16-bit collision can cause).
    pub fn differing(&self, other: &Fingerprint) -> Vec<&'static str> {
        self.fields
            .iter()
            .zip(&other.fields)
            .filter(|(a, b)| a.1 != b.1)
            .map(|(a, _)| a.0)
            .collect()
    }

    /// A sentence for an error: which fields differ.
    pub fn explain(&self, other: &Fingerprint) -> String {
        match self.differing(other) {
            d if d.is_empty() => "the settings differ".to_string(),
            d => format!("their {} differ", d.join(", ")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The key is part of the protocol (processes of one run compare it):
    /// a refactor of the settings' declaration must not change it. A new
    /// setting does (`report_every` added the last two bytes, `9afc`, and
    /// changed the digest), and so does a changed default: `sigma` and
    /// `zeta` unset (derived, issue 38) turned their `2066` and `2066` into
    /// `2325` and `2325`.
    #[test]
    fn the_paper_settings_keep_their_key() {
        assert_eq!(
            Fingerprint::of(&Settings::paper()).key(),
            "ae82f0b80eac4b30-424423255b0b9430a01526dd695b10c409f820669afc232523256a869cafda39232595e3c89b0556c68e9afcb9789afc"
        );
        assert_eq!(
            fields().collect::<Vec<_>>(),
            [FIELDS.as_slice(), crate::runfile::POLICY_FIELDS.as_slice()].concat()
        );
    }

    #[test]
    fn a_fingerprint_names_what_differs_and_survives_its_key() {
        let a = Settings::paper();
        let mut b = a.clone();
        b.eps = 0.1;
        b.tau = 3;
        let (fa, fb) = (Fingerprint::of(&a), Fingerprint::of(&b));
        assert_ne!(fa, fb);
        assert_eq!(fa.differing(&fb), vec!["eps", "tau"]);
        assert_eq!(fa.explain(&fb), "their eps, tau differ");
        assert_eq!(Fingerprint::parse(&fa.key()), Some(fa.clone()));
        assert_eq!(Fingerprint::of(&a.clone()), fa);
        assert_eq!(Fingerprint::parse("nonsense"), None);
        // The run policy is part of it (issue #23): a process with
        // another loss policy or wait is refused by name.
        let mut c = a.clone();
        c.policy.on_player_loss = crate::policy::OnLoss::Continue;
        c.policy.tick_timeout = 5.0;
        assert_eq!(
            fa.differing(&Fingerprint::of(&c)),
            vec!["on_player_loss", "step_deadline", "tick_timeout"],
            "continue also brings the default step deadline"
        );
        // An unset step deadline under continue is the default one.
        let mut d = c.clone();
        d.policy.step_deadline = Some(crate::policy::STEP_DEADLINE.as_secs_f64());
        assert_eq!(Fingerprint::of(&c), Fingerprint::of(&d));
        let fc = Fingerprint::of(&c);
        assert_eq!(Fingerprint::parse(&fc.key()), Some(fc));
        // The game file counts by its text, not its path.
        let game = |path: &str, text: &str| {
            let mut s = Settings::paper();
            s.game = Some(crate::settings::GameText {
                path: path.into(),
                text: text.into(),
                inputs: None,
                files: Vec::new(),
            });
            Fingerprint::of(&s)
        };
        assert_eq!(
            game("a/g.toml", "x").differing(&game("b/g.toml", "x")),
            Vec::<&str>::new()
        );
        assert_eq!(
            game("g.toml", "x").differing(&game("g.toml", "y")),
            vec!["game"]
        );
        assert_eq!(game("a/g.toml", "x").key(), game("b/g.toml", "x").key());
        // So does its recording (docs/inputs.md), and live inputs are
        // not a recording.
        let inputs = |rec: Option<(&str, &str)>| {
            let mut s = Settings::paper();
            s.game = Some(crate::settings::GameText {
                path: "g.toml".into(),
                text: "x".into(),
                inputs: rec.map(|(p, t)| {
                    Box::new(match p {
                        "live" => crate::settings::InputsText::Live,
                        _ => crate::settings::InputsText::Recording {
                            path: p.to_string(),
                            text: t.to_string(),
                        },
                    })
                }),
                files: Vec::new(),
            });
            Fingerprint::of(&s)
        };
        let a = inputs(Some(("a/r.csv", "t,s\n0,1\n")));
        assert_eq!(a, inputs(Some(("b/r.csv", "t,s\n0,1\n"))));
        for other in [
            inputs(Some(("a/r.csv", "t,s\n0,2\n"))),
            inputs(Some(("live", ""))),
            inputs(None),
        ] {
            assert_eq!(a.differing(&other), vec!["game"]);
        }
    }
}
