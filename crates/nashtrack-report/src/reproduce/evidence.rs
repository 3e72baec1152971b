//! How a claim's value is computed ([`Evidence`]): from settings that
//! travel with it, over seeds, from runs computed afresh or taken from
//! what `reproduce` ran ([`Source`]).

use std::sync::Arc;

use nashtrack_core::game::Frozen;
use nashtrack_core::theory;
use nashtrack_core::{Row, Settings};
use nashtrack_sim::run_rows;

use super::{log_slope, ReportError};
use crate::trials::{self, Estimate, TrialRow};

/// How a claim's value is computed from settings that travel with it: one
/// value per seed, then their mean.
#[derive(Clone, Debug)]
pub struct Evidence {
    /// What is computed per seed.
    pub kind: EvidenceKind,
    /// The seeds (`settings.seed` is replaced by each in turn).
    pub seeds: Vec<u64>,
}

/// What is computed for one seed.
// A claims table holds a few dozen of these, made once: a ratio's two
// settings side by side cost nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum EvidenceKind {
    /// A function of one simulator run.
    Run {
        /// The run's settings.
        settings: Settings,
        /// What is taken of it.
        metric: Metric,
    },
    /// `metric` of the baseline run over `metric` of the subject run.
    Ratio {
        /// The run in the denominator.
        subject: Settings,
        /// The run in the numerator.
        baseline: Settings,
        /// What is taken of both.
        metric: Metric,
    },
    /// The largest ratio over the run's ticks of the tracking error to
    /// Theorem 1's bound `C1 gamma^k + C2 h^2` (NaN where it does not apply).
    BoundRatio {
        /// The run's settings.
        settings: Settings,
    },
    /// Theorem 1's threshold on `q` (NaN where `rho` is undefined).
    QThreshold {
        /// The run's settings.
        settings: Settings,
    },
    /// The log-log slope of the tail-mean error against `h` over runs
    /// that differ only in `h` (and their horizon).
    Slope {
        /// The runs, one per `h`.
        runs: Vec<Settings>,
    },
    /// The worst one-tick ratio of the tracking error in a run whose
    /// costs are frozen at `t = frozen_at` (the static case of Lemma 3).
    Static {
        /// The run's settings.
        settings: Settings,
        /// The instant the costs are frozen at.
        frozen_at: f64,
    },
}

/// How a claim's value is computed from one simulator run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// The mean tracking error over `k >= ticks/2`.
    TailMean,
    /// The final consensus error over the initial one.
    ConsensusRatio,
}

impl Metric {
    /// The metric of one run.
    pub fn of(self, r: &TrialRow) -> f64 {
        match self {
            Metric::TailMean => r.tail_mean,
            Metric::ConsensusRatio => r.final_consensus / r.initial_consensus,
        }
    }
}

/// Where runs come from: computed afresh, or from what `reproduce` ran.
pub trait Source {
    /// The trial row of `s`.
    fn trial(&self, s: &Settings) -> Result<TrialRow, ReportError>;
    /// Every row of `s`.
    fn rows(&self, s: &Settings) -> Result<Vec<Row>, ReportError>;
}

/// Every run computed when asked.
#[derive(Debug)]
pub struct Fresh;

impl Source for Fresh {
    fn trial(&self, s: &Settings) -> Result<TrialRow, ReportError> {
        finished(trials::run_trial(s))
    }
    fn rows(&self, s: &Settings) -> Result<Vec<Row>, ReportError> {
        Ok(run_rows(&s.validate()?)?)
    }
}

/// A trial whose run did not finish is an error for a claim; one that
/// finished and blew up is a measurement like any other (a claim about
/// steps past Lemma 3's range measures exactly that).
pub(super) fn finished(r: TrialRow) -> Result<TrialRow, ReportError> {
    match r.status.completed() {
        true => Ok(r),
        false => Err(ReportError::Run(r.status.to_string())),
    }
}

/// `s` with seed `seed`.
pub fn seeded(s: &Settings, seed: u64) -> Settings {
    let mut s = s.clone();
    s.seed = seed;
    s
}

impl Evidence {
    /// The settings the claim is about (the first, for a slope).
    pub fn settings(&self) -> &Settings {
        match &self.kind {
            EvidenceKind::Run { settings, .. }
            | EvidenceKind::BoundRatio { settings }
            | EvidenceKind::QThreshold { settings }
            | EvidenceKind::Static { settings, .. } => settings,
            EvidenceKind::Ratio { subject, .. } => subject,
            EvidenceKind::Slope { runs } => &runs[0],
        }
    }

    /// The trial runs (one per seed) the value needs.
    pub fn trials_needed(&self) -> Vec<Settings> {
        let base: Vec<&Settings> = match &self.kind {
            EvidenceKind::Run { settings, .. } => vec![settings],
            EvidenceKind::Ratio {
                subject, baseline, ..
            } => vec![subject, baseline],
            EvidenceKind::Slope { runs } => runs.iter().collect(),
            _ => vec![],
        };
        base.iter()
            .flat_map(|s| self.seeds.iter().map(|&seed| seeded(s, seed)))
            .collect()
    }

    /// The full runs (one per seed) the value needs.
    pub fn rows_needed(&self) -> Vec<Settings> {
        match &self.kind {
            EvidenceKind::BoundRatio { settings } => {
                self.seeds.iter().map(|&k| seeded(settings, k)).collect()
            }
            _ => vec![],
        }
    }

    /// One value per seed.
    pub fn per_seed(&self, src: &dyn Source) -> Result<Vec<f64>, ReportError> {
        self.seeds
            .iter()
            .map(|&seed| self.for_seed(seed, src))
            .collect()
    }

    fn for_seed(&self, seed: u64, src: &dyn Source) -> Result<f64, ReportError> {
        let at = |s: &Settings| seeded(s, seed);
        Ok(match &self.kind {
            EvidenceKind::Run { settings, metric } => metric.of(&src.trial(&at(settings))?),
            EvidenceKind::Ratio {
                subject,
                baseline,
                metric,
            } => metric.of(&src.trial(&at(baseline))?) / metric.of(&src.trial(&at(subject))?),
            EvidenceKind::BoundRatio { settings } => {
                let s = at(settings);
                let t = theory::analyse(&s.validate()?)?;
                match t.bound {
                    Some(b) => src
                        .rows(&s)?
                        .iter()
                        .map(|r| r.tracking_error / b.at(r.k, s.h))
                        .fold(0.0, f64::max),
                    None => f64::NAN,
                }
            }
            EvidenceKind::QThreshold { settings } => theory::analyse(&at(settings).validate()?)?
                .q_threshold
                .map_or(f64::NAN, |q| q as f64),
            EvidenceKind::Slope { runs } => {
                let hs: Vec<f64> = runs.iter().map(|s| s.h).collect();
                let errs = runs
                    .iter()
                    .map(|s| src.trial(&at(s)).map(|r| r.tail_mean))
                    .collect::<Result<Vec<f64>, _>>()?;
                log_slope(&hs, &errs)
            }
            EvidenceKind::Static {
                settings,
                frozen_at,
            } => worst_ratio(&static_rows(&at(settings), *frozen_at)?),
        })
    }

    /// The value afresh from the settings alone: the mean over the seeds
    /// and its interval.
    pub fn value(&self) -> Result<Estimate, ReportError> {
        Ok(Estimate::of(&self.per_seed(&Fresh)?))
    }
}

/// A run with every cost frozen at `t = frozen_at`.
fn static_rows(s: &Settings, frozen_at: f64) -> Result<Vec<Row>, ReportError> {
    let spec = s.validate()?;
    let frozen =
        Frozen::new(spec.game().clone(), frozen_at).map_err(|e| ReportError::Run(e.to_string()))?;
    let spec = spec
        .wrap_game(|_| Arc::new(frozen))
        .expect("a frozen game keeps its shape");
    Ok(run_rows(&spec)?)
}

/// The largest ratio of one tick's tracking error to the previous one's,
/// while the error is above round-off (`1e-10` of its initial value:
/// below it the ratio of two rounding errors says nothing about Lemma 3).
fn worst_ratio(rows: &[Row]) -> f64 {
    let floor = rows.first().map_or(0.0, |r| r.tracking_error * 1e-10);
    rows.windows(2)
        .take_while(|w| w[0].tracking_error > floor)
        .map(|w| w[1].tracking_error / w[0].tracking_error)
        .fold(0.0, f64::max)
}
