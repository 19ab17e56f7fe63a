//! The world an episode runs in, built once from a [`Config`](crate::config::Config) by
//! [`Config::build`](crate::config::Config::build): the environment, the GP, the reward,
//! the planner and its budget. A config is data (what the file says); a [`Scenario`] is
//! what the episode needs, with every derived value (the horizon, the allocation, the
//! commitment rule) resolved and checked. (It names no config type, so the config can
//! build it without an import circle.)
//!
//! Many episodes share one scenario (a grid search builds one per combination, not one
//! per seed): it is cheap to clone, its environment and config text are shared.

use std::sync::Arc;

use crate::env::Environment;
use crate::fleet::spec::FleetSpec;
use crate::gp::Hyperparams;
use crate::planner::allocation::RolloutAllocation;
use crate::planner::baselines::PlannerKind;
use crate::planner::commit::PlanCommitment;
use crate::planner::SearchSettings;
use crate::rollout::gpu::PrecisionChoice;
use crate::rollout::select::Workload;
use crate::rollout::BackendKind;
use crate::rollout::RewardSpec;

/// Everything an episode of one configuration needs, seed aside.
#[derive(Clone)]
pub struct Scenario {
    /// The ground truth the robot samples.
    pub env: Arc<dyn Environment>,
    /// The belief's GP hyperparameters.
    pub hyperparams: Hyperparams,
    pub reward: RewardSpec,
    /// Which planner picks the actions (POMCP or a baseline).
    pub planner: PlannerKind,
    /// The tree search's settings (horizon resolved).
    pub settings: SearchSettings,
    pub allocation: RolloutAllocation,
    pub commitment: PlanCommitment,
    /// Steps of the episode (samples, the first included).
    pub steps: u32,
    /// The episode's simulation budget.
    pub total_simulations: u32,
    /// The config's own seed (used when none is given).
    pub seed: u64,
    /// The config's backend choice and GPU precision (a command line may override them).
    pub backend: BackendKind,
    pub gpu_precision: PrecisionChoice,
    /// `gpu.table_cells`: cells per belief table on the GPU backend.
    pub gpu_table_cells: u32,
    /// The simulated sensor's noise σ (`environment.sensor_noise`; 0 = the ground truth),
    /// applied to the samples an episode executes ([`crate::sensor`]), never to a live
    /// caller's own measurements.
    pub sensor_noise: f64,
    /// The robots, their starts and their coordination (one robot by default).
    pub fleet: FleetSpec,
    /// The config as TOML, recorded in every summary.
    pub config_toml: Arc<str>,
}

impl std::fmt::Debug for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scenario")
            .field("env", &self.env.name())
            .field("planner", &self.planner)
            .field("steps", &self.steps)
            .field("total_simulations", &self.total_simulations)
            .finish_non_exhaustive()
    }
}

impl Scenario {
    /// The most samples one belief of an episode holds: `steps`, or for a fleet every
    /// robot's samples plus a fantasy belief's fantasies (at most each robot's committed
    /// cells, ≤ the horizon, or one cell) — what a device backend sizes its buffers for.
    pub fn max_belief_samples(&self) -> u32 {
        if !self.fleet.is_fleet() {
            return self.steps;
        }
        let per_robot = self.steps + self.settings.horizon.max(1);
        self.fleet.robots.saturating_mul(per_robot)
    }

    /// What `episodes` episodes of this scenario ask of a backend (what `auto` decides on).
    pub fn workload(&self, episodes: usize) -> Workload {
        let robots = u64::from(self.fleet.robots);
        Workload {
            episodes,
            // A fleet's episode runs every robot's calls, one after another.
            simulations_per_episode: u64::from(self.total_simulations) * robots,
            planning_calls: u64::from(self.steps.max(2) - 1) * robots,
            simulations_per_wave: self.settings.simulations_per_wave.max(1),
            rollouts_per_leaf: self.settings.rollouts_per_leaf.max(1),
            depth: self.settings.horizon,
            noise_ratio: self.hyperparams.noise / self.hyperparams.outputscale,
        }
    }
}
