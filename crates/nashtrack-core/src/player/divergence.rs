//! A diverged estimate: when the coordinator is told of it, and the
//! ticks a diverged player still takes.

use super::{Phase, Player, Rejected, Transmit};

/// Whether a divergence was handed to the driver ([`Transmit::Diverged`]).
/// The coordinator takes a divergence only for the tick it is on, so one
/// found while preparing tick `k` ahead of it (the prediction of a primed
/// iterate, or look-ahead rounds) waits for tick `k`: told earlier, the
/// coordinator would refuse it as a message from the future, and the run
/// would wait for a report that never comes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Tell {
    /// Handed over.
    Told,
    /// To hand over at the next poll.
    Now,
    /// To hand over once tick `k` has come. A fault-tolerant run can
    /// move past tick `k` without this player: it then says so at the
    /// first later tick it hears, with the step it diverged at.
    AtTick,
}

impl Player {
    /// Why the estimate diverged, when a correction step diverged from
    /// an estimate at which the player's own gradient is not finite and
    /// its cost names the cause ([`crate::PlayerCost::not_finite_at`]: a
    /// game file's `[[cost]]` entry); `None` otherwise (a prediction
    /// that overflowed, steps too large, a cost with nothing to name).
    pub fn divergence_cause(&self) -> Option<&str> {
        match self.phase {
            Phase::Diverged { .. } => self.cause.as_deref(),
            _ => None,
        }
    }

    /// Tick `k` for a player whose estimate diverged at `(at, s)`.
    pub(super) fn tick_after_divergence(
        &mut self,
        k: u64,
        t: f64,
        (at, s): (u64, u32),
        tell: Tell,
    ) -> Result<(), Rejected> {
        let resending = self.resend.is_some();
        let told_and_repeated = tell == Tell::Told && k == at && resending;
        if tell != Tell::AtTick && !told_and_repeated {
            return Err(Rejected::Stopped);
        }
        self.within_run(k)?;
        self.check_time(k, t)?;
        let now = |k| Phase::Diverged {
            k,
            s,
            tell: Tell::Now,
        };
        match tell {
            // The coordinator repeats the tick we diverged on: our
            // divergence was lost on the way, and goes again.
            Tell::Told => {
                if let Some(r) = self.resend.as_deref_mut() {
                    r.asked += 1;
                    r.tick = Some(k);
                }
                self.phase = now(k);
                Ok(())
            }
            // The tick whose preparation diverged has come (or, in a
            // fault-tolerant run, a later one): the coordinator is on it
            // now, and takes the divergence.
            _ if k == at || (k > at && self.tolerant()) => {
                self.phase = now(k);
                Ok(())
            }
            _ if k > at => Err(Rejected::Future { k, s: 0 }),
            // Our report of the tick before is overdue: it goes again.
            _ if k + 1 == at && resending => {
                self.repeat(k, true);
                Ok(())
            }
            _ => Err(Rejected::Stale { k, s: 0 }),
        }
    }

    /// The estimate diverged at tick `k`, step `s`: the player stops. The
    /// coordinator is told now when it is on tick `k` (`on_tick`), else
    /// once tick `k` comes ([`Tell`]).
    pub(super) fn diverged(&mut self, k: u64, s: u32, on_tick: bool) -> Option<Transmit<'_>> {
        let tell = match on_tick {
            true => Tell::Told,
            false => Tell::AtTick,
        };
        self.phase = Phase::Diverged { k, s, tell };
        on_tick.then_some(Transmit::Diverged { k, s })
    }
}
