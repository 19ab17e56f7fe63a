//! A parsed config's checks, in the order a file's errors are reported: each section's
//! own (its type's `validate`, or a function here for the small ones), then the checks
//! that span sections — the episode against the environment (the dynamic function's time
//! slices) and against the `[limits]` (its budget).

use std::path::Path;

use super::file::{limit_error, value_error};
use super::{
    AllocationConfig, Config, ConfigError, EnvironmentConfig, EpisodeConfig, RewardConfig,
};
use crate::env::dynamic::DynamicFunction;
use crate::env::Environment;
use crate::limits::{LimitError, LimitsConfig};
use crate::rollout::objective::MAX_MES_SAMPLES;
use crate::rollout::RewardKind;

impl Config {
    /// Every value checked; the first bad one is an error naming `path` and its key.
    pub(super) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let keyed = limit_error(path);
        self.gp.validate().map_err(&keyed)?;
        reward(&self.reward).map_err(&keyed)?;
        sensor_noise(self.environment.sensor_noise()).map_err(&keyed)?;
        self.planner.validate().map_err(&keyed)?;
        table_cells(self.gpu.table_cells).map_err(&keyed)?;
        allocation(&self.episode.allocation, path)?;
        self.fleet.validate().map_err(&keyed)?;
        steps(&self.episode, &self.environment).map_err(&keyed)?;
        budget(&self.episode, &self.limits).map_err(&keyed)?;
        fleet_budget(self.fleet.robots, &self.episode, &self.limits).map_err(keyed)
    }
}

/// `gpu.table_cells`: at least one simulation's cells, at most a million (8 GB of v per
/// 1,000-sample belief).
fn table_cells(cells: u32) -> Result<(), LimitError> {
    use crate::rollout::gpu::MIN_TABLE_CELLS;
    if !(MIN_TABLE_CELLS..=1 << 20).contains(&cells) {
        return Err(LimitError::new(
            "gpu.table_cells",
            format!(
                "must be between {MIN_TABLE_CELLS} (one simulation's root and 32 steps) and {}, got {cells}",
                1 << 20
            ),
        ));
    }
    Ok(())
}

/// A fleet's budget (every robot has the episode's) within the same limit as one robot's:
/// robots × steps × total_simulations.
fn fleet_budget(robots: u32, e: &EpisodeConfig, limits: &LimitsConfig) -> Result<(), LimitError> {
    let one = e.steps as u64 * e.total_simulations as u64;
    let all = one.saturating_mul(robots as u64);
    let limit = limits.episode_budget();
    if robots > 1 && all > limit {
        return Err(LimitError::new(
            "fleet.robots",
            format!(
                "robots × steps × total_simulations = {robots} × {one} = {all} exceeds the budget limit of {limit}; set limits.max_episode_budget to raise it"
            ),
        ));
    }
    Ok(())
}

/// `[reward]`: c finite and ≥ 0; each kind's own keys only with that kind, ξ finite and
/// ≥ 0, 1 ≤ samples ≤ [`MAX_MES_SAMPLES`].
fn reward(r: &RewardConfig) -> Result<(), LimitError> {
    let c = r.c;
    if !(c.is_finite() && c >= 0.0) {
        return Err(LimitError::new(
            "reward.c",
            format!("must be finite and >= 0, got {c}"),
        ));
    }
    let only = |key: &str, kind: &str| {
        LimitError::new(
            key,
            format!(
                "applies only to kind = \"{kind}\", not to kind = \"{}\"",
                kind_name(r.kind)
            ),
        )
    };
    let ei = r.kind == RewardKind::ExpectedImprovement;
    if r.incumbent.is_some() && !ei {
        return Err(only("reward.incumbent", "expected_improvement"));
    }
    if let Some(xi) = r.xi {
        if !ei {
            return Err(only("reward.xi", "expected_improvement"));
        }
        if !(xi.is_finite() && xi >= 0.0) {
            return Err(LimitError::new(
                "reward.xi",
                format!("must be finite and >= 0, got {xi}"),
            ));
        }
    }
    if let Some(m) = r.samples {
        if r.kind != RewardKind::MaxValueEntropy {
            return Err(only("reward.samples", "max_value_entropy"));
        }
        if !(1..=MAX_MES_SAMPLES).contains(&m) {
            return Err(LimitError::new(
                "reward.samples",
                format!("must be between 1 and {MAX_MES_SAMPLES}, got {m}"),
            ));
        }
    }
    Ok(())
}

/// `environment.sensor_noise`, the simulated sensor's σ: finite, ≥ 0 and at most the
/// limit on a field value (a measurement must stay a value the belief takes).
fn sensor_noise(sigma: f64) -> Result<(), LimitError> {
    let limit = crate::limits::MAX_OBSERVED_VALUE;
    if !(sigma.is_finite() && (0.0..=limit).contains(&sigma)) {
        return Err(LimitError::new(
            "environment.sensor_noise",
            format!("must be finite, >= 0 and at most {limit:e}, got {sigma}"),
        ));
    }
    Ok(())
}

impl Config {
    /// The warning a config with a noisy sensor deserves when its belief's GP `noise` (a
    /// variance) is below the sensor's σ²: the belief then trusts each measurement more
    /// than it should. `None` when there is nothing to say (σ = 0, or noise ≥ σ²). The
    /// binary prints it on stderr when it loads the config.
    pub fn sensor_noise_warning(&self) -> Option<String> {
        let sigma = self.environment.sensor_noise();
        let noise = self.hyperparams().noise;
        (sigma > 0.0 && noise < sigma * sigma).then(|| {
            format!(
                "environment.sensor_noise = {sigma}: gp.noise = {noise} is below the sensor's variance σ² = {}, so the belief trusts each measurement more than it should (set gp.noise to at least σ², e.g. σ² + the fitted noise)",
                sigma * sigma
            )
        })
    }
}

/// A kind as a file spells it.
fn kind_name(kind: RewardKind) -> String {
    toml::Value::try_from(kind)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// `episode.allocation`: a beta curve's shapes where its CDF is accurate, an adaptive
/// allocation's keys ([`super::adaptive::validate`]).
fn allocation(a: &AllocationConfig, path: &Path) -> Result<(), ConfigError> {
    match *a {
        AllocationConfig::Beta { alpha, beta, .. } => {
            for (key, v) in [
                ("episode.allocation.alpha", alpha),
                ("episode.allocation.beta", beta),
            ] {
                crate::limits::beta_shape(key, v).map_err(limit_error(path))?;
            }
            Ok(())
        }
        AllocationConfig::Adaptive { .. } => super::adaptive::validate(a, &value_error(path)),
        AllocationConfig::Fixed {} => Ok(()),
    }
}

/// `episode.steps`: at least one action, and for the dynamic function no more steps than
/// its time slices (every action advances its time axis by one slice, so a budget past
/// its last slice would sample the last slice over and over).
fn steps(e: &EpisodeConfig, env: &EnvironmentConfig) -> Result<(), LimitError> {
    if e.steps < 2 {
        return Err(LimitError::new(
            "episode.steps",
            format!(
                "must be >= 2 (one action needs two samples), got {}",
                e.steps
            ),
        ));
    }
    if matches!(env, EnvironmentConfig::Dynamic { .. }) {
        let slices = DynamicFunction::new().grid().dims[2];
        if e.steps > slices {
            return Err(LimitError::new(
                "episode.steps",
                format!(
                    "must be <= {slices} for the dynamic function (its time slices), got {}",
                    e.steps
                ),
            ));
        }
    }
    Ok(())
}

/// The raised `[limits]` themselves, the episode's budget within them, and a simulation
/// for every planning call.
fn budget(e: &EpisodeConfig, limits: &LimitsConfig) -> Result<(), LimitError> {
    limits.validate()?;
    crate::limits::episode_budget(e.steps, e.total_simulations, limits.episode_budget())?;
    if e.total_simulations < e.steps {
        return Err(LimitError::new(
            "episode.total_simulations",
            format!(
                "must be at least episode.steps ({}) so every planning call gets a simulation, got {}",
                e.steps, e.total_simulations
            ),
        ));
    }
    Ok(())
}
