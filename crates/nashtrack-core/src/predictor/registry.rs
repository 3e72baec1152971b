//! The registry of built-in predictors: names, parameters, descriptions,
//! and the rule each one builds.

use super::{Damped, Hold, Predictor, PredictorSetup, QStep, VelocityTracker};

/// Which predictor to use, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PredictorKind {
    /// `none`: the no-predictor baseline.
    None,
    /// `dpca`: eq. `yuce` with the run's `q`.
    Dpca,
    /// `damped:BETA`: eq. `yuce` with its velocity scaled by `BETA`.
    Damped {
        /// The velocity's scale, in (0, 1].
        beta: f64,
    },
    /// `taylor:R`: [`VelocityTracker`] with the correction's step, `R` rounds.
    Taylor {
        /// Exchanges per tick.
        rounds: u32,
    },
    /// `newton:R`: [`VelocityTracker`] with a block-Jacobi step, `R` rounds.
    Newton {
        /// Exchanges per tick.
        rounds: u32,
    },
}

/// The parameter a predictor's name takes after a colon, with its default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Param {
    /// No parameter.
    None,
    /// `BETA`, a velocity scale in (0, 1].
    Beta(f64),
    /// `R`, prediction rounds per tick in `0..=MAX_ROUNDS`.
    Rounds(u32),
}

impl Param {
    /// The parameter of this kind that `text` gives (`None`: the default).
    fn parse(self, text: Option<&str>) -> Option<Param> {
        match (self, text) {
            (_, None) => Some(self),
            (Param::None, Some(_)) => None,
            (Param::Beta(_), Some(a)) => {
                let beta: f64 = a.parse().ok()?;
                (beta > 0.0 && beta <= 1.0).then_some(Param::Beta(beta))
            }
            (Param::Rounds(_), Some(a)) => {
                let r: u32 = a.parse().ok()?;
                (r <= MAX_ROUNDS).then_some(Param::Rounds(r))
            }
        }
    }

    /// How a name may give it, for error messages.
    fn allowed(self) -> String {
        match self {
            Param::None => String::new(),
            Param::Beta(_) => "[:BETA] with 0 < BETA <= 1".into(),
            Param::Rounds(_) => format!("[:R] with 0 <= R <= {MAX_ROUNDS}"),
        }
    }
}

impl std::fmt::Display for Param {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Param::None => Ok(()),
            Param::Beta(b) => write!(f, ":{b}"),
            Param::Rounds(r) => write!(f, ":{r}"),
        }
    }
}

/// One predictor of the registry: its name, its parameter (with the
/// default), a one-line description, and the kind a parameter makes.
#[derive(Clone, Copy, Debug)]
pub struct PredictorEntry {
    /// The name before the colon.
    pub name: &'static str,
    /// The parameter's kind and default.
    pub param: Param,
    /// What it does, as `nashtrack predictors` prints it.
    pub about: &'static str,
    make: fn(Param) -> PredictorKind,
}

/// Every built-in predictor, in the order `nashtrack predictors` lists
/// them: parsing, names, the allowed-value text of errors and the lists of
/// the CLI, the Python package and the tests are made from it.
pub const REGISTRY: &[PredictorEntry] = &[
    PredictorEntry {
        name: "dpca",
        param: Param::None,
        about: "the paper's eq. (yuce): x_k + (x_k - x_{k-q})/q once k >= q; no exchanges",
        make: |_| PredictorKind::Dpca,
    },
    PredictorEntry {
        name: "none",
        param: Param::None,
        about: "no prediction: x_{k|k-1} = x_{k-1} (the paper's baseline); no exchanges",
        make: |_| PredictorKind::None,
    },
    PredictorEntry {
        name: "damped",
        param: Param::Beta(0.5),
        about: "eq. (yuce) with its velocity scaled by BETA in (0, 1]: x_k + BETA (x_k - x_{k-q})/q; no exchanges",
        make: |p| match p {
            Param::Beta(beta) => PredictorKind::Damped { beta },
            _ => unreachable!("damped takes BETA"),
        },
    },
    PredictorEntry {
        name: "newton",
        param: Param::Rounds(1),
        about: "model-based: x_k + h v, v = dx*/dt from the own rows of J v = -dF/dt (block-Jacobi), others' blocks relayed; R exchanges (R = 0: others from the iterates)",
        make: |p| match p {
            Param::Rounds(rounds) => PredictorKind::Newton { rounds },
            _ => unreachable!("newton takes R"),
        },
    },
    PredictorEntry {
        name: "taylor",
        param: Param::Rounds(1),
        about: "model-based as newton, the own block moved by eps times the residual instead of solved; R exchanges",
        make: |p| match p {
            Param::Rounds(rounds) => PredictorKind::Taylor { rounds },
            _ => unreachable!("taylor takes R"),
        },
    },
];

/// Every predictor, as `nashtrack predictors` lists it: its name with its
/// default parameter (a name `parse` reads), then its description.
pub fn catalogue() -> impl Iterator<Item = (String, &'static str)> {
    REGISTRY
        .iter()
        .map(|e| (format!("{}{}", e.name, e.param), e.about))
}

/// What a predictor setting may be, for error messages: every name of the
/// registry with its parameter.
pub fn allowed() -> &'static str {
    static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TEXT.get_or_init(|| {
        let names: Vec<String> = REGISTRY
            .iter()
            .map(|e| format!("{}{}", e.name, e.param.allowed()))
            .collect();
        format!("one of {} (see `nashtrack predictors`)", names.join(", "))
    })
}

/// Largest number of prediction rounds per tick.
pub const MAX_ROUNDS: u32 = 1000;

impl PredictorKind {
    /// A name of the [`REGISTRY`], its parameter optional: `none`, `dpca`,
    /// `damped[:BETA]`, `taylor[:R]` or `newton[:R]`.
    pub fn parse(s: &str) -> Option<Self> {
        let (name, arg) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        let e = REGISTRY.iter().find(|e| e.name == name)?;
        Some((e.make)(e.param.parse(arg)?))
    }

    /// Its parameter.
    fn param(self) -> Param {
        match self {
            PredictorKind::None | PredictorKind::Dpca => Param::None,
            PredictorKind::Damped { beta } => Param::Beta(beta),
            PredictorKind::Taylor { rounds } | PredictorKind::Newton { rounds } => {
                Param::Rounds(rounds)
            }
        }
    }

    /// Its registry entry: the one whose parameter is of its kind and
    /// which makes it from its parameter.
    pub fn entry(self) -> &'static PredictorEntry {
        let p = self.param();
        let same = std::mem::discriminant(&p);
        REGISTRY
            .iter()
            .find(|e| std::mem::discriminant(&e.param) == same && (e.make)(p) == self)
            .expect("every predictor is in REGISTRY")
    }

    /// The name `parse` reads back, parameters included.
    pub fn name(self) -> String {
        format!("{}{}", self.entry().name, self.param())
    }

    /// Neighbour exchanges the predictor adds to every tick.
    pub fn rounds(self) -> u32 {
        match self {
            PredictorKind::Taylor { rounds } | PredictorKind::Newton { rounds } => rounds,
            _ => 0,
        }
    }

    /// How many corrected iterates a player keeps for it.
    pub fn memory(self, q: usize) -> usize {
        match self {
            PredictorKind::None => 1,
            PredictorKind::Taylor { rounds } | PredictorKind::Newton { rounds } if rounds > 0 => 1,
            _ => q + 1,
        }
    }

    /// Player `setup.id`'s predictor.
    pub fn build(self, setup: &PredictorSetup<'_>) -> Box<dyn Predictor> {
        match self {
            PredictorKind::None => Box::new(Hold),
            PredictorKind::Dpca => Box::new(QStep::new(setup.q)),
            PredictorKind::Damped { beta } => Box::new(Damped::new(setup.q, beta)),
            PredictorKind::Taylor { rounds } => Box::new(VelocityTracker::taylor(setup, rounds)),
            PredictorKind::Newton { rounds } => Box::new(VelocityTracker::newton(setup, rounds)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_predictor_parses_and_its_name_reads_back() {
        for (name, _) in catalogue() {
            let k = PredictorKind::parse(&name).unwrap();
            assert_eq!(k.name(), name);
            assert_eq!(PredictorKind::parse(&k.name()), Some(k));
            assert_eq!(k.entry().name, name.split(':').next().unwrap());
        }
        assert_eq!(
            allowed(),
            "one of dpca, none, damped[:BETA] with 0 < BETA <= 1, newton[:R] with 0 <= R <= 1000, taylor[:R] with 0 <= R <= 1000 (see `nashtrack predictors`)"
        );
        for bad in [
            "dpca:1",
            "damped:0",
            "damped:1.5",
            "newton:x",
            "newton:1001",
            "magic",
        ] {
            assert_eq!(PredictorKind::parse(bad), None, "{bad}");
        }
        assert_eq!(
            PredictorKind::parse("newton"),
            Some(PredictorKind::Newton { rounds: 1 })
        );
    }
}
