//! The episode loop: plan → execute the first action → sample the ground truth → append
//! the sample to the GP → repeat while more than one step of budget is left.

use std::time::Instant;

use serde::Serialize;

use std::collections::BTreeMap;

use crate::config::Config;
use crate::planner::commit::plan_commitment;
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
    /// The planning call that chose this step's action (empty for step 0).
    pub planning_call: Option<u32>,
    /// Simulations of the planning call made before this step (0 for a committed step,
    /// which runs without replanning).
    pub simulations: u32,
    /// Simulations so far in the episode.
    pub total_simulations: u64,
    /// On the first step of a planning call: how many steps that call committed to.
    pub committed_steps: Option<u32>,
    /// On the first step of a planning call: the commitment statistic at each level it
    /// tested (t-test p-values or UGapEc bounds), `;`-separated.
    pub commit_tests: String,
    /// Wall time of the planning call made before this step, seconds (0 if none).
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
    /// How many planning calls committed to each number of steps.
    pub commitment_counts: BTreeMap<u32, u32>,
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
        planning_call: None,
        simulations: 0,
        total_simulations: 0,
        committed_steps: None,
        commit_tests: String::new(),
        planning_seconds: 0.0,
    }];

    let allocation = cfg.rollout_allocation();
    let commitment = cfg.plan_commitment();
    let k = grid.num_actions();
    let mut budget = cfg.episode.steps;
    let mut step = 0u32;
    let mut call = 0u32;
    let mut total: u64 = 0;
    let mut observed = ObservedRange::default();
    let mut commitment_counts = BTreeMap::new();
    while budget > 1 {
        let t0 = Instant::now();
        backend.begin_call(belief);
        let n = allocation.allocate(
            step,
            cfg.episode.steps,
            cfg.episode.total_rollouts,
            total,
            k,
        );
        // Simulations end with the episode: no reward is collected past the budget.
        let remaining_actions = budget - 1;
        let mut search = Search::new(
            &grid,
            settings,
            belief,
            seed,
            call,
            cell,
            n,
            remaining_actions,
            observed,
        );
        plan(&mut search, &grid, backend);
        observed = search.observed();
        let committed = plan_commitment(
            &search.tree,
            commitment,
            search.best_action(),
            remaining_actions.min(settings.horizon),
            search.exploration_constant(),
        );
        let planning_seconds = t0.elapsed().as_secs_f64();
        total += search.simulations() as u64;
        *commitment_counts
            .entry(committed.actions.len() as u32)
            .or_insert(0) += 1;
        let tests = committed
            .tests
            .iter()
            .map(|t| format!("{t:.6e}"))
            .collect::<Vec<_>>()
            .join(";");

        for (i, &action) in committed.actions.iter().enumerate() {
            cell = grid.transition(cell, action);
            value = env.truth(cell);
            backend.observe(belief, cell, value)?;
            accumulated += value;
            budget -= 1;
            step += 1;
            let c = grid.coords(cell);
            let first = i == 0;
            let rec = StepRecord {
                step,
                action: Some(action as u32),
                ix: c[0],
                iy: c[1],
                iz: c[2],
                value,
                accumulated_reward: accumulated,
                planning_call: Some(call),
                simulations: if first { search.simulations() } else { 0 },
                total_simulations: total,
                committed_steps: first.then_some(committed.actions.len() as u32),
                commit_tests: if first { tests.clone() } else { String::new() },
                planning_seconds: if first { planning_seconds } else { 0.0 },
            };
            on_step(&rec);
            records.push(rec);
        }
        call += 1;
    }
    backend.close_belief(belief);
    let summary = EpisodeSummary {
        environment: env.name().to_string(),
        seed,
        steps: step,
        planning_calls: call,
        total_rollouts: total,
        commitment_counts,
        accumulated_reward: accumulated,
        wall_seconds: started.elapsed().as_secs_f64(),
        backend: backend.name(),
        config: cfg.to_toml(),
    };
    Ok(EpisodeResult { records, summary })
}
