//! Run policy: how long the processes of a run wait for each other, and
//! what a lost player does to the run. One default each, used alike by
//! the simulator (on its virtual clock), the networked processes and the
//! command line's flags (docs/reliability.md).

use std::time::Duration;

use crate::coordinator::LossPolicy;

/// How long a process waits for the others at start-up
/// (`--startup-timeout`).
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

/// The coordinator's longest wait for the reports of one tick
/// (`--tick-timeout`).
pub const TICK_TIMEOUT: Duration = Duration::from_secs(30);

/// How long a player waits for any message while a run is going on before
/// it gives the run up.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(120);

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

/// [`LossPolicy::Continue`] with the default [`REPORT_DEADLINE`].
pub const CONTINUE: LossPolicy = LossPolicy::Continue {
    report_deadline: REPORT_DEADLINE,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_gives_up_before_its_tick_does_and_a_tick_before_the_run() {
        assert!(STEP_DEADLINE < REPORT_DEADLINE);
        assert!(REPORT_DEADLINE < TICK_TIMEOUT);
        assert!(REPEAT_AFTER < REPORT_DEADLINE);
        assert!(TICK_TIMEOUT < IDLE_TIMEOUT);
    }
}
