//! Inputs injected into a run: given hostile messages replayed at a
//! target ([`Simulation::with_inputs`]) and a seeded adversary
//! ([`Simulation::with_adversary`]).

use super::*;

/// Given inputs, replayed into a run ([`Simulation::with_inputs`]).
#[derive(Debug)]
pub(crate) struct Script {
    pub(crate) inputs: std::collections::VecDeque<Hostile>,
    pub(crate) per_message: usize,
    pub(crate) log: Vec<Outcome>,
}

/// What one given input did.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The input.
    pub input: Hostile,
    /// `Ok` if the target took it.
    pub result: Result<(), Rejected>,
    /// The target's state is exactly what it was before (compared through
    /// its full `Debug` rendering, which prints every float exactly).
    pub unchanged: bool,
}

impl Simulation {
    /// Replays `inputs` into the run, `per_message` of them after every
    /// real message, whatever they are, and records what each did
    /// ([`Simulation::outcomes`]): for testing the state machines against
    /// arbitrary inputs, or replaying an attack seen in the field. Inputs
    /// aimed at a player that does not exist go to player `to mod N`.
    pub fn with_inputs(mut self, inputs: Vec<Hostile>, per_message: usize) -> Self {
        self.ensure_machines();
        self.script = Some(Script {
            inputs: inputs.into(),
            per_message,
            log: Vec::new(),
        });
        self
    }

    /// What each input given to [`Simulation::with_inputs`] did so far.
    pub fn outcomes(&self) -> &[Outcome] {
        self.script.as_ref().map_or(&[], |s| &s.log)
    }

    /// The `Debug` rendering of the state machine `input` is aimed at.
    pub(crate) fn target_state(&self, input: &Hostile) -> String {
        match input.target() {
            Some(to) => format!("{:?}", self.players[to.index()]),
            None => format!("{:?}", self.coordinator),
        }
    }

    pub(crate) fn replay_script(&mut self) {
        let n = self.players.len() as u32;
        for _ in 0..self.script.as_ref().map_or(0, |s| s.per_message) {
            let Some(mut input) = self.script.as_mut().and_then(|s| s.inputs.pop_front()) else {
                return;
            };
            if let Hostile::Tick { to, .. }
            | Hostile::Iterate { to, .. }
            | Hostile::Rejoin { to, .. }
            | Hostile::Stop { to, .. } = &mut input
            {
                *to = PlayerId(to.0 % n);
            }
            let before = self.target_state(&input);
            let result = input.apply(&mut self.players, &mut self.coordinator);
            let unchanged = self.target_state(&input) == before;
            if let Some(s) = &mut self.script {
                s.log.push(Outcome {
                    input,
                    result,
                    unchanged,
                });
            }
        }
    }

    /// Mixes hostile inputs into the run: after every real message, `rate`
    /// of them on average, drawn from `seed` ([`adversary`]). Every one
    /// must be refused, so the rows are those of the run without them.
    pub fn with_adversary(mut self, rate: f64, seed: u64) -> Self {
        self.ensure_machines();
        self.adversary = Some(AdversaryLink::new(rate, seed));
        self
    }

    /// What the adversary did, if there is one.
    pub fn adversary_stats(&self) -> Option<&AdversaryStats> {
        self.adversary.as_ref().map(|a| a.stats())
    }

    /// After a real message: the adversary's inputs, each of which must be
    /// refused. `last` is the iterate just delivered, for replays.
    #[inline]
    pub(crate) fn attack(&mut self, last: Option<Delivered>) -> Result<(), SimError> {
        // The common case, after every message of every run: nothing to mix in.
        if self.nothing_mixed_in() {
            return Ok(());
        }
        self.attack_now(last)
    }

    /// No adversary and no script of hostile inputs.
    pub(crate) fn nothing_mixed_in(&self) -> bool {
        self.adversary.is_none() && self.script.is_none()
    }

    fn attack_now(&mut self, last: Option<Delivered>) -> Result<(), SimError> {
        self.replay_script();
        let Some(adv) = &mut self.adversary else {
            return Ok(());
        };
        for _ in 0..adv.count() {
            let input = adv.draw(
                &self.facts,
                &self.players,
                &self.coordinator,
                last.map(|d| (d, self.scratch.as_slice())),
            );
            if input.target().is_some_and(|p| !self.up[p.index()]) {
                // Aimed at a process that is not running: nobody hears it.
                continue;
            }
            match input.apply(&mut self.players, &mut self.coordinator) {
                Err(r) => adv.record(&r),
                Ok(()) => return Err(SimError::AdversaryAccepted(input.to_string())),
            }
        }
        Ok(())
    }
}
