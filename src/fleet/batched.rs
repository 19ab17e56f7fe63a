//! What the lockstep runner batches: a single-robot [`Episode`] or a [`Fleet`], by the
//! scenario's `[fleet] robots`. One robot is exactly today's episode (the same code path,
//! so its results are bit for bit what they were).

use super::Fleet;
use crate::episode::{Episode, EpisodeError, EpisodeResult, StepRecord};
use crate::rollout::{RolloutBackend, SimRequest};
use crate::scenario::Scenario;

/// One job of a lockstep batch.
// One value per job for the whole batch: the variants' size difference costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Batched {
    One(Episode),
    Fleet(Fleet),
}

impl Batched {
    /// Starts the episode (one robot) or the fleet the scenario describes.
    pub fn start(
        scenario: &Scenario,
        seed: u64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Self, EpisodeError> {
        Ok(if scenario.fleet.is_fleet() {
            Batched::Fleet(Fleet::start(scenario, seed, backend)?)
        } else {
            Batched::One(Episode::start(scenario, seed, backend)?)
        })
    }

    /// [`Episode::continue_wave`].
    pub fn continue_wave(&mut self, out: &mut Vec<SimRequest>) -> bool {
        match self {
            Batched::One(e) => e.continue_wave(out),
            Batched::Fleet(f) => f.continue_wave(out),
        }
    }

    /// [`Episode::next_wave`].
    pub fn next_wave(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
        out: &mut Vec<SimRequest>,
    ) -> Result<bool, EpisodeError> {
        match self {
            Batched::One(e) => e.next_wave(backend, on_step, out),
            Batched::Fleet(f) => f.next_wave(backend, on_step, out),
        }
    }

    /// [`Episode::backup_wave`].
    pub fn backup_wave(&mut self, rewards: &[Vec<f64>]) {
        match self {
            Batched::One(e) => e.backup_wave(rewards),
            Batched::Fleet(f) => f.backup_wave(rewards),
        }
    }

    /// [`Episode::finish`].
    pub fn finish(self, backend: &mut dyn RolloutBackend) -> EpisodeResult {
        match self {
            Batched::One(e) => e.finish(backend),
            Batched::Fleet(f) => f.finish(backend),
        }
    }
}
