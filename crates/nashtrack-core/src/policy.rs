//! Run policy: how long the processes of a run wait for each other, what a
//! lost player does to the run, and whether ticks are paced in real time.
//! The policy is part of the [`Settings`](crate::Settings) ([`RunPolicy`]):
//! in the run file, the flags and the fingerprint, so that a process
//! started with another policy than the rest is refused by name. One
//! default each, used alike by the simulator (on its virtual clock), the
//! networked processes and the command line (docs/reliability.md).

use std::time::Duration;

use crate::error::ConfigError;
use crate::numbers::shown;

/// How long a process waits for the others at start-up
/// (`--startup-timeout`).
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

/// The coordinator's longest wait for the reports of one tick
/// (`--tick-timeout`).
pub const TICK_TIMEOUT: Duration = Duration::from_secs(30);

/// How long a player waits for any message while a run is going on before
/// it gives the run up.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(120);

/// How long a player process whose players have all reported the run's
/// last tick waits for the coordinator's stop before it leaves anyway.
/// Not a setting: it only bounds how long a finished process lingers.
pub const LINGER: Duration = Duration::from_secs(10);

/// How long a process that refuses another's settings keeps its tokens up
/// before it exits, so that the other side sees the mismatch too and says
/// so. Not a setting, like [`LINGER`].
pub const MISMATCH_GRACE: Duration = Duration::from_secs(2);

/// How overdue a tick's reports are when the coordinator sends the tick
/// again (`--repeat-after`; the wait then doubles, up to
/// [`crate::coordinator::REPEAT_WAIT_MAX`]).
pub const REPEAT_AFTER: Duration = Duration::from_secs(1);

/// Under [`LossPolicy::Continue`]: how long a correction step waits for a
/// missing neighbour before it goes on with the latest iterate it has
/// (`--step-deadline`; under [`LossPolicy::Abort`] a step waits for ever,
/// which keeps lockstep runs exact).
pub const STEP_DEADLINE: Duration = Duration::from_secs(2);

/// Under [`LossPolicy::Continue`]: how long after a tick is issued the
/// coordinator completes it with the missing players' last reports
/// (`--report-deadline`). Longer than a step's deadline, so that a tick
/// whose players waited out a step is not degraded for it.
pub const REPORT_DEADLINE: Duration = Duration::from_secs(4);

/// What the coordinator does when a player is lost mid-run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LossPolicy {
    /// End the run with an error naming the player (the default).
    Abort,
    /// Go on: a tick whose reports are not all in `report_deadline` after
    /// it was issued, or whose missing reports are all from lost players,
    /// is completed with the missing players' last reports (a degraded
    /// tick); a player that comes back rejoins with its last report.
    Continue {
        /// How long after a tick is issued it is completed without missing reports.
        report_deadline: Duration,
    },
}

/// [`LossPolicy::Continue`] with the default [`REPORT_DEADLINE`].
pub const CONTINUE: LossPolicy = LossPolicy::Continue {
    report_deadline: REPORT_DEADLINE,
};

/// Which ticks' reports carry the players' estimates (`--report-every`):
/// every [`Reporting::every`]-th tick, tick 0 and the last tick. On the
/// others a player reports only that its tick is done (an empty estimate,
/// a few dozen bytes: the lockstep barrier), the coordinator computes no error
/// and the trace has no row. The algorithm does not read reports, so a
/// lockstep run's rows are the same bits whatever the cadence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reporting {
    /// A full report every this many ticks (1: every tick, the default).
    pub every: u64,
    /// The run's last tick, always reported in full.
    pub last: u64,
}

impl Reporting {
    /// Every tick in full.
    pub fn every_tick(last: u64) -> Self {
        Reporting { every: 1, last }
    }

    /// Whether tick `k`'s reports carry the estimates (and its row is
    /// written).
    pub fn full(&self, k: u64) -> bool {
        // Every tick unless asked otherwise: no division then (a tick
        // asks this several times).
        self.every <= 1 || k % self.every == 0 || k == self.last
    }
}

/// What a lost player does to the run (`on_player_loss`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OnLoss {
    /// End the run with an error naming the player.
    #[default]
    Abort,
    /// Go on: degraded ticks; a restarted player rejoins.
    Continue,
}

impl OnLoss {
    /// What `on_player_loss` may be, for error messages.
    pub const ALLOWED: &'static str = "abort or continue";

    /// Its name in a run file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            OnLoss::Abort => "abort",
            OnLoss::Continue => "continue",
        }
    }

    /// Reads [`OnLoss::name`] back.
    pub fn parse(text: &str) -> Option<OnLoss> {
        match text {
            "abort" => Some(OnLoss::Abort),
            "continue" => Some(OnLoss::Continue),
            _ => None,
        }
    }
}

/// The longest wait any policy field may name, in seconds (a `Duration`
/// holds far more; a wait of 30 years is no policy).
pub const MAX_WAIT: f64 = 1e9;

/// What [`wait`] allows, for error messages.
const WAIT_ALLOWED: &str = "a number of seconds in (0, 1e9)";

/// What [`linger`] allows, for error messages.
const LINGER_ALLOWED: &str = "a number of seconds in [0, 1e9)";

/// A wait of `v` seconds, the setting or flag `field`: finite, in (0,
/// [`MAX_WAIT`]). Every wait of the policy, and every driver's flag that
/// names one, is checked here.
pub fn wait(field: &'static str, v: f64) -> Result<Duration, ConfigError> {
    match v.is_finite() && v > 0.0 && v < MAX_WAIT {
        true => Ok(Duration::from_secs_f64(v)),
        false => Err(ConfigError::Range {
            field,
            allowed: WAIT_ALLOWED,
            got: shown(v),
        }),
    }
}

/// A linger of `v` seconds (how long something stays after the run, as
/// `--watch-linger`): as [`wait`], but 0 is allowed.
pub fn linger(field: &'static str, v: f64) -> Result<Duration, ConfigError> {
    match v == 0.0 {
        true => Ok(Duration::ZERO),
        false => wait(field, v).map_err(|_| ConfigError::Range {
            field,
            allowed: LINGER_ALLOWED,
            got: shown(v),
        }),
    }
}

/// The run policy, in seconds as a run file gives it: every process of a
/// run must hold the same (it is part of the settings' fingerprint).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunPolicy {
    /// What a lost player does to the run.
    pub on_player_loss: OnLoss,
    /// How long a correction step waits for a missing neighbour; `None`:
    /// for ever under [`OnLoss::Abort`] (lockstep runs stay exact),
    /// [`STEP_DEADLINE`] under [`OnLoss::Continue`].
    pub step_deadline: Option<f64>,
    /// Under [`OnLoss::Continue`]: how long after a tick is issued the
    /// coordinator completes it with the missing players' last reports.
    pub report_deadline: f64,
    /// How long a process waits for the others at start-up.
    pub startup_timeout: f64,
    /// The coordinator's longest wait for the reports of one tick.
    pub tick_timeout: f64,
    /// How long a player waits for any message while a run is going on.
    pub idle_timeout: f64,
    /// How overdue a tick's reports are when the coordinator sends it again.
    pub repeat_after: f64,
    /// Tick `k` is issued no earlier than `k h` of wall-clock time after
    /// tick 0 (instead of lockstep: as soon as tick `k - 1` is complete).
    pub realtime: bool,
    /// A full report (and a trace row) every this many ticks
    /// ([`Reporting`]); 1, the default, is every tick.
    pub report_every: u64,
}

impl Default for RunPolicy {
    fn default() -> Self {
        RunPolicy {
            on_player_loss: OnLoss::Abort,
            step_deadline: None,
            report_deadline: REPORT_DEADLINE.as_secs_f64(),
            startup_timeout: STARTUP_TIMEOUT.as_secs_f64(),
            tick_timeout: TICK_TIMEOUT.as_secs_f64(),
            idle_timeout: IDLE_TIMEOUT.as_secs_f64(),
            repeat_after: REPEAT_AFTER.as_secs_f64(),
            realtime: false,
            report_every: 1,
        }
    }
}

/// `d` seconds (validated: finite, in (0, [`MAX_WAIT`])).
fn secs(d: f64) -> Duration {
    Duration::from_secs_f64(d.clamp(0.0, MAX_WAIT))
}

impl RunPolicy {
    /// Checks every wait, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let waits = [
            ("step_deadline", self.step_deadline),
            ("report_deadline", Some(self.report_deadline)),
            ("startup_timeout", Some(self.startup_timeout)),
            ("tick_timeout", Some(self.tick_timeout)),
            ("idle_timeout", Some(self.idle_timeout)),
            ("repeat_after", Some(self.repeat_after)),
        ];
        for (field, v) in waits {
            if let Some(v) = v {
                wait(field, v)?;
            }
        }
        // At most what a run file (TOML, signed 64-bit integers) can hold,
        // as `launch` hands the settings to its processes in one.
        if !(1..=i64::MAX as u64).contains(&self.report_every) {
            return Err(ConfigError::Int {
                field: "report_every",
                lo: 1,
                hi: i64::MAX as u64,
                got: self.report_every,
            });
        }
        Ok(())
    }

    /// Which ticks report in full in a run whose last tick is `last`.
    pub fn reporting(&self, last: u64) -> Reporting {
        Reporting {
            every: self.report_every,
            last,
        }
    }

    /// Whether a lost player lets the run go on.
    pub fn continues(&self) -> bool {
        self.on_player_loss == OnLoss::Continue
    }

    /// The coordinator's decision on a lost player.
    pub fn loss(&self) -> LossPolicy {
        match self.on_player_loss {
            OnLoss::Abort => LossPolicy::Abort,
            OnLoss::Continue => LossPolicy::Continue {
                report_deadline: secs(self.report_deadline),
            },
        }
    }

    /// How long a correction step waits for a missing neighbour (`None`:
    /// for ever).
    pub fn step_deadline(&self) -> Option<Duration> {
        match (self.step_deadline, self.on_player_loss) {
            (Some(v), _) => Some(secs(v)),
            (None, OnLoss::Continue) => Some(STEP_DEADLINE),
            (None, OnLoss::Abort) => None,
        }
    }

    /// How long a fault-tolerant player's step waits, whatever
    /// `on_player_loss` says: the given deadline, else [`STEP_DEADLINE`]
    /// (the simulator replaying faults under a policy of its caller's).
    pub fn tolerant_step_deadline(&self) -> Duration {
        self.step_deadline.map_or(STEP_DEADLINE, secs)
    }

    /// The start-up timeout.
    pub fn startup(&self) -> Duration {
        secs(self.startup_timeout)
    }

    /// The coordinator's tick timeout.
    pub fn tick(&self) -> Duration {
        secs(self.tick_timeout)
    }

    /// A player's idle timeout.
    pub fn idle(&self) -> Duration {
        secs(self.idle_timeout)
    }

    /// The first repeat of a tick.
    pub fn repeat(&self) -> Duration {
        secs(self.repeat_after)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_policy_is_the_constants_and_bad_waits_are_named() {
        let p = RunPolicy::default();
        p.validate().unwrap();
        assert_eq!(p.loss(), LossPolicy::Abort);
        assert_eq!(p.step_deadline(), None);
        assert_eq!(p.tolerant_step_deadline(), STEP_DEADLINE);
        assert_eq!(
            (p.startup(), p.tick(), p.idle(), p.repeat()),
            (STARTUP_TIMEOUT, TICK_TIMEOUT, IDLE_TIMEOUT, REPEAT_AFTER)
        );
        let go_on = RunPolicy {
            on_player_loss: OnLoss::Continue,
            ..p
        };
        assert_eq!(go_on.loss(), CONTINUE);
        assert_eq!(go_on.step_deadline(), Some(STEP_DEADLINE));
        for (bad, got) in [
            (0.0, "0"),
            (-1.0, "-1"),
            (f64::NAN, "NaN"),
            (1e300, "1e300"),
        ] {
            let e = RunPolicy {
                step_deadline: Some(bad),
                ..p
            }
            .validate()
            .unwrap_err()
            .to_string();
            assert_eq!(
                e,
                format!(
                    "invalid `step_deadline`: must be a number of seconds in (0, 1e9), got {got}"
                )
            );
            let e = RunPolicy {
                idle_timeout: bad,
                ..p
            }
            .validate()
            .unwrap_err()
            .to_string();
            assert!(e.starts_with("invalid `idle_timeout`"), "{e}");
        }
        assert_eq!(OnLoss::parse("continue"), Some(OnLoss::Continue));
        assert_eq!(OnLoss::parse(OnLoss::Abort.name()), Some(OnLoss::Abort));
        assert_eq!(OnLoss::parse("retry"), None);
    }

    #[test]
    fn a_step_gives_up_before_its_tick_does_and_a_tick_before_the_run() {
        assert!(STEP_DEADLINE < REPORT_DEADLINE);
        assert!(REPORT_DEADLINE < TICK_TIMEOUT);
        assert!(REPEAT_AFTER < REPORT_DEADLINE);
        assert!(TICK_TIMEOUT < IDLE_TIMEOUT);
    }
}
