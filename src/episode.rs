//! The episode loop: plan → execute the first action → sample the ground truth → append
//! the sample to the GP → repeat while more than one step of budget is left.

use std::time::Instant;

use serde::Serialize;

use crate::config::{AllocationConfig, Config};
use crate::planner::{plan, ObservedRange, Search};
use crate::rollout::cpu::CpuBackend;
use crate::rollout::{BackendError, RolloutBackend};

/// What happened at one step of an episode (step 0 is the start sample).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StepRecord {
    pub step: u32,
    /// Action executed to reach this cell (empty for step 0).
    pub action: Option<u32>,
    /// Grid coordinates of the sampled cell.
    pub ix: u32,
    pub iy: u32,
    pub iz: u32,
    /// Ground-truth value sampled there.
    pub value: f64,
    /// Sum of every ground-truth sample so far, the first included.
    pub accumulated_reward: f64,
    /// Simulations of the planning call that chose this step's action.
    pub simulations: u32,
    /// Simulations so far in the episode.
    pub total_simulations: u64,
    /// Wall time of that planning call, seconds.
    pub planning_seconds: f64,
}

/// The outcome of an episode.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EpisodeSummary {
    pub environment: String,
    pub seed: u64,
    /// Actions executed.
    pub steps: u32,
    pub planning_calls: u32,
    pub total_rollouts: u64,
    pub accumulated_reward: f64,
    pub wall_seconds: f64,
    pub backend: String,
    /// The full configuration, as TOML.
    pub config: String,
}

/// Records and summary of one episode.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    pub records: Vec<StepRecord>,
    pub summary: EpisodeSummary,
}

/// Errors of an episode.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error("rollout backend: {0}")]
    Backend(#[from] BackendError),
}

/// Simulations for the next planning call.
fn allocation(cfg: &Config) -> u32 {
    match cfg.episode.allocation {
        AllocationConfig::Fixed => cfg.episode.total_rollouts / cfg.episode.steps,
    }
}

/// Runs one episode on a single-threaded CPU backend.
pub fn run_episode(cfg: &Config, seed: u64) -> Result<EpisodeResult, EpisodeError> {
    let mut backend = CpuBackend::new(1);
    run_episode_with(cfg, seed, &mut backend, |_| {})
}

/// Runs one episode on `backend`; `on_step` is called after every executed action.
pub fn run_episode_with(
    cfg: &Config,
    seed: u64,
    backend: &mut dyn RolloutBackend,
    mut on_step: impl FnMut(&StepRecord),
) -> Result<EpisodeResult, EpisodeError> {
    let started = Instant::now();
    let env = cfg.environment();
    let grid = env.grid().clone();
    let settings = cfg.search_settings();
    let belief = backend.open_belief(&grid, cfg.hyperparams(), cfg.reward_spec())?;

    let mut cell = env.start();
    let mut value = env.truth(cell);
    backend.observe(belief, cell, value)?;
    let mut accumulated = value;
    let c = grid.coords(cell);
    let mut records = vec![StepRecord {
        step: 0,
        action: None,
        ix: c[0],
        iy: c[1],
        iz: c[2],
        value,
        accumulated_reward: accumulated,
        simulations: 0,
        total_simulations: 0,
        planning_seconds: 0.0,
    }];

    let mut budget = cfg.episode.steps;
    let mut step = 0u32;
    let mut total: u64 = 0;
    let mut observed = ObservedRange::default();
    while budget > 1 {
        let t0 = Instant::now();
        backend.begin_call(belief);
        let n = allocation(cfg);
        // Simulations end with the episode: no reward is collected past the budget.
        let remaining_actions = budget - 1;
        let mut search = Search::new(
            &grid,
            settings,
            belief,
            seed,
            step,
            cell,
            n,
            remaining_actions,
            observed,
        );
        plan(&mut search, &grid, backend);
        observed = search.observed();
        let action = search.best_action();
        let planning_seconds = t0.elapsed().as_secs_f64();
        total += search.simulations() as u64;

        cell = grid.transition(cell, action);
        value = env.truth(cell);
        backend.observe(belief, cell, value)?;
        accumulated += value;
        budget -= 1;
        step += 1;
        let c = grid.coords(cell);
        let rec = StepRecord {
            step,
            action: Some(action as u32),
            ix: c[0],
            iy: c[1],
            iz: c[2],
            value,
            accumulated_reward: accumulated,
            simulations: search.simulations(),
            total_simulations: total,
            planning_seconds,
        };
        on_step(&rec);
        records.push(rec);
    }
    backend.close_belief(belief);
    let summary = EpisodeSummary {
        environment: env.name().to_string(),
        seed,
        steps: step,
        planning_calls: step,
        total_rollouts: total,
        accumulated_reward: accumulated,
        wall_seconds: started.elapsed().as_secs_f64(),
        backend: backend.name(),
        config: cfg.to_toml(),
    };
    Ok(EpisodeResult { records, summary })
}
