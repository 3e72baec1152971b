//! The phase machine: where the player is in Algorithm 1, and the
//! transitions that prediction rounds and correction steps make.

use super::{all_finite, Neighbours, Player, PlayerEvent, Received, Tell, Transmit, WINDOW};
use crate::predictor::RoundInput;

/// Where the player is in Algorithm 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Phase {
    /// Between ticks; waiting for tick `next`. `report` is a report of tick
    /// `next - 1` not yet handed to the driver; `primed` says whether
    /// `hat x^0` of tick `next` is predicted and its iterate handed over.
    Idle {
        next: u64,
        report: bool,
        primed: bool,
    },
    /// Running prediction round `s` of tick `k` (before its correction),
    /// exchanging the predictor's shared vector; `sent` as in `Correcting`;
    /// `t` is `t_k` once tick `k` has arrived.
    Predicting {
        k: u64,
        s: u32,
        sent: bool,
        t: Option<f64>,
    },
    /// Correcting tick `k` at step `s` (`x` holds `hat x^{s - rounds}`);
    /// `sent` says whether `Iterate(k, s)` has been handed to the driver.
    Correcting { k: u64, s: u32, t: f64, sent: bool },
    /// The estimate diverged at tick `k`, step `s`; `tell` says whether
    /// the driver was told.
    Diverged { k: u64, s: u32, tell: Tell },
}

impl Player {
    /// [`Player::poll_transmit`] without the repeats.
    pub(super) fn next_transmit(&mut self) -> Option<Transmit<'_>> {
        match self.phase {
            Phase::Idle {
                report: true,
                next,
                primed,
            } => {
                self.phase = Phase::Idle {
                    next,
                    report: false,
                    primed,
                };
                if next - 1 == self.last_tick {
                    self.events.push_back(PlayerEvent::Finished);
                }
                Some(Transmit::Report {
                    k: next - 1,
                    x: self.report_of(next - 1),
                })
            }
            Phase::Idle {
                next,
                report: false,
                primed: false,
            } if next >= 1 && next <= self.last_tick => {
                self.begin_prediction();
                if self.rounds > 0 {
                    if !all_finite(self.predictor.shared()) {
                        return self.diverged(next, 0, false);
                    }
                    // The prediction rounds read x_{k-1} and t_{k-1} only.
                    self.phase = Phase::Predicting {
                        k: next,
                        s: 0,
                        sent: true,
                        t: None,
                    };
                    return Some(Transmit::Iterate {
                        k: next,
                        s: 0,
                        x: self.predictor.shared(),
                    });
                }
                // eq. yuce ahead of the tick: it does not depend on t_k.
                self.predictor.predict(&self.history, &mut self.x);
                self.predicted();
                self.predictor.finish();
                if !all_finite(&self.x) {
                    // It can overflow from finite iterates.
                    return self.diverged(next, self.rounds, false);
                }
                self.phase = Phase::Idle {
                    next,
                    report: false,
                    primed: true,
                };
                Some(Transmit::Iterate {
                    k: next,
                    s: 0,
                    x: self.correction_iterate(),
                })
            }
            Phase::Diverged {
                k,
                s,
                tell: Tell::Now,
            } => self.diverged(k, s, true),
            Phase::Idle { .. } | Phase::Diverged { .. } => None,
            Phase::Predicting {
                k,
                s,
                t,
                sent: false,
            } => {
                self.phase = Phase::Predicting {
                    k,
                    s,
                    t,
                    sent: true,
                };
                Some(Transmit::Iterate {
                    k,
                    s,
                    x: self.predictor.shared(),
                })
            }
            Phase::Predicting {
                k,
                s,
                t,
                sent: true,
            } => self.advance_prediction(k, s, t),
            Phase::Correcting {
                k,
                s,
                t,
                sent: false,
            } => {
                self.phase = Phase::Correcting {
                    k,
                    s,
                    t,
                    sent: true,
                };
                Some(Transmit::Iterate {
                    k,
                    s,
                    x: self.correction_iterate(),
                })
            }
            Phase::Correcting {
                k,
                s,
                t,
                sent: true,
            } => self.advance_correction(k, s, t),
        }
    }

    /// Tells the predictor a tick's prediction begins.
    pub(super) fn begin_prediction(&mut self) {
        let Some((cost, block)) = self.rule.model() else {
            return;
        };
        let input = RoundInput {
            cost,
            block,
            t: self.last_t,
            x: self.history.get(0).unwrap_or(&self.x),
        };
        self.predictor.begin(&input, &self.history);
    }

    /// The inbox slot of step `(k, s)` when the step may run: every
    /// neighbour's iterate is in, or the missing ones are absent or past
    /// their deadline (the step then counts as degraded).
    fn gathered(&mut self, k: u64, s: u32) -> Option<usize> {
        let parity = (self.own_step_index(k, s) % WINDOW as u64) as usize;
        let complete = self.inbox.iter().all(|b| b.filled[parity]);
        let present_in = self.inbox.iter().all(|b| b.filled[parity] || b.absent);
        if !present_in && !self.deadline_passed {
            return None;
        }
        if !complete {
            self.degraded_steps += 1;
        }
        self.deadline_passed = false;
        Some(parity)
    }

    /// Runs prediction round `s` of tick `k` once its iterates are in.
    fn advance_prediction(&mut self, k: u64, s: u32, t: Option<f64>) -> Option<Transmit<'_>> {
        let parity = self.gathered(k, s)?;
        let x = self.history.get(0).unwrap_or(&self.x);
        let received = Received {
            inbox: &self.inbox,
            parity,
            alpha: self.correction.alpha,
        };
        if let Some((cost, block)) = self.rule.model() {
            let input = RoundInput {
                cost,
                block,
                t: self.last_t,
                x,
            };
            self.predictor.round(&input, &received);
        }
        for b in &mut self.inbox {
            b.filled[parity] = false;
        }
        if !all_finite(self.predictor.shared()) {
            return self.diverged(k, s, t.is_some());
        }
        if s + 1 < self.rounds {
            self.phase = Phase::Predicting {
                k,
                s: s + 1,
                t,
                sent: true,
            };
            return Some(Transmit::Iterate {
                k,
                s: s + 1,
                x: self.predictor.shared(),
            });
        }
        self.predictor.predict(&self.history, &mut self.x);
        self.predicted();
        self.predictor.finish();
        if !all_finite(&self.x) {
            return self.diverged(k, self.rounds, t.is_some());
        }
        self.phase = match t {
            Some(t) => Phase::Correcting {
                k,
                s: self.rounds,
                t,
                sent: true,
            },
            None => Phase::Idle {
                next: k,
                report: false,
                primed: true,
            },
        };
        Some(Transmit::Iterate {
            k,
            s: self.rounds,
            x: &self.x,
        })
    }

    /// Runs correction step `s` of tick `k` once its iterates are in.
    fn advance_correction(&mut self, k: u64, s: u32, t: f64) -> Option<Transmit<'_>> {
        let parity = self.gathered(k, s)?;
        let finite = self.correct(t, parity);
        for b in &mut self.inbox {
            b.filled[parity] = false;
        }
        if !finite {
            // `next` holds the state the step started from.
            let cause = self
                .rule
                .model()
                .and_then(|(cost, _)| cost.not_finite_at(t, &self.next));
            self.cause = cause;
            return self.diverged(k, s, true);
        }
        if s + 1 == self.steps_per_tick() {
            self.history.push(&self.x);
            self.last_t = t;
            self.phase = Phase::Idle {
                next: k + 1,
                report: false,
                primed: false,
            };
            if k == self.last_tick {
                self.events.push_back(PlayerEvent::Finished);
            }
            Some(Transmit::Report {
                k,
                x: self.report_of(k),
            })
        } else {
            self.phase = Phase::Correcting {
                k,
                s: s + 1,
                t,
                sent: true,
            };
            Some(Transmit::Iterate {
                k,
                s: s + 1,
                x: self.correction_iterate(),
            })
        }
    }

    /// One correction step by the rule, from the neighbours' iterates in
    /// slot `parity`. Returns whether the result is finite.
    fn correct(&mut self, t: f64, parity: usize) -> bool {
        let neighbours = Neighbours {
            inbox: &self.inbox,
            parity,
        };
        let finite = self.rule.step(t, &self.x, &neighbours, &mut self.next);
        std::mem::swap(&mut self.x, &mut self.next);
        finite
    }
}
