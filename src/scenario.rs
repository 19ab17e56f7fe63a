//! The world an episode runs in, built once from a [`Config`]: the environment, the GP,
//! the reward, the planner and its budget. A [`Config`] is data (what the file says); a
//! [`Scenario`] is what the episode needs, with every derived value (the horizon, the
//! allocation, the commitment rule) resolved and checked.
//!
//! Many episodes share one scenario (a grid search builds one per combination, not one
//! per seed): it is cheap to clone, its environment and config text are shared.

use std::sync::Arc;

use crate::config::{Config, ConfigError};
use crate::env::Environment;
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
    /// What `episodes` episodes of this scenario ask of a backend (what `auto` decides on).
    pub fn workload(&self, episodes: usize) -> Workload {
        Workload {
            episodes,
            simulations_per_episode: u64::from(self.total_simulations),
            planning_calls: u64::from(self.steps.max(2) - 1),
            simulations_per_wave: self.settings.simulations_per_wave.max(1),
            rollouts_per_leaf: self.settings.rollouts_per_leaf.max(1),
            noise_ratio: self.hyperparams.noise / self.hyperparams.outputscale,
        }
    }
}

impl Config {
    /// The scenario this config describes. A `kind = "field"` environment must have its
    /// data loaded (as [`Config::from_toml`] does); a config assembled by hand without it
    /// is an error naming the key, never a panic.
    pub fn build(&self) -> Result<Scenario, ConfigError> {
        let env = self.environment().ok_or_else(|| ConfigError::Value {
            path: self
                .source
                .clone()
                .unwrap_or_else(|| "<config>".into()),
            key: "environment.data".into(),
            message: "the field's data is not loaded (build the config with Config::from_toml or Config::from_path)".into(),
        })?;
        Ok(Scenario {
            env,
            hyperparams: self.hyperparams(),
            reward: self.reward_spec(),
            planner: self.planner.kind,
            settings: self.search_settings(),
            allocation: self.rollout_allocation(),
            commitment: self.plan_commitment(),
            steps: self.episode.steps,
            total_simulations: self.episode.total_simulations,
            seed: self.seed,
            backend: self.backend,
            gpu_precision: self.gpu_precision,
            config_toml: self.to_toml().into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.0
outputscale = 1.0
lengthscale = 2.0
noise = 0.01
[episode]
steps = 7
total_simulations = 60
"#;

    #[test]
    fn build_resolves_the_config() {
        let cfg = Config::from_toml(SMALL, "small.toml".as_ref()).unwrap();
        let s = cfg.build().unwrap();
        assert_eq!(s.env.name(), "dynamic");
        assert_eq!((s.steps, s.total_simulations), (7, 60));
        assert_eq!(s.hyperparams.lengthscales, [2.0; 3]);
        // The defaults gamma 0.8, threshold 0.005: 0.8^23 = 0.0059 >= 0.005 > 0.8^24 =
        // 0.0047, so 24 rewarded steps.
        assert_eq!(s.settings.horizon, 24);
        assert!(s.config_toml.contains("total_simulations = 60"));
    }

    #[test]
    fn a_field_without_its_data_is_an_error_not_a_panic() {
        let mut cfg = Config::from_toml(SMALL, "small.toml".as_ref()).unwrap();
        cfg.environment = toml::from_str(
            r#"kind = "field"
data = "nowhere.csv"
cell_size = 1.0"#,
        )
        .unwrap();
        let e = cfg.build().unwrap_err().to_string();
        assert!(e.contains("environment.data"), "{e}");
    }
}
