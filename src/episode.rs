//! The episode loop: plan → execute the first action → sample the ground truth → append
//! the sample to the GP → repeat while more than one step of budget is left.

use std::time::Instant;

use serde::Serialize;

use std::collections::BTreeMap;

use crate::config::Config;
use crate::env::{CellId, Environment, Grid};
use crate::planner::allocation::RolloutAllocation;
use crate::planner::baselines::{self, Greedy, PlannerKind};
use crate::planner::commit::{plan_commitment, Commitment, PlanCommitment};
use crate::planner::{ObservedRange, Search, SearchSettings};
use crate::rollout::cpu::CpuBackend;
use crate::rollout::{BackendError, BeliefId, RolloutBackend, SimRequest};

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
    /// RMSE and MAE of the final GP posterior mean against the ground truth over every
    /// cell of the environment's grid ([`crate::metrics`]); null if the GP cannot be built.
    pub map_rmse: Option<f64>,
    pub map_mae: Option<f64>,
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
///
/// This is [`crate::batch::run_lockstep`] with a batch of one, so an episode behaves the
/// same alone and inside a batch.
pub fn run_episode_with(
    cfg: &Config,
    seed: u64,
    backend: &mut dyn RolloutBackend,
    mut on_step: impl FnMut(&StepRecord),
) -> Result<EpisodeResult, EpisodeError> {
    let mut results = crate::batch::run_lockstep(&[(cfg, seed)], backend, |_, r| on_step(r))?;
    Ok(results.pop().expect("one episode in, one result out"))
}

/// The planning call in progress.
struct Call {
    planning: Planning,
    started: Instant,
}

/// What a planning call runs: a POMCP search, a greedy one-step scan (both ask the
/// backend for simulations), or a baseline's action chosen without simulations.
enum Planning {
    // Boxed: a search is large next to the baselines' state (one allocation per call).
    Pomcp(Box<Search>),
    Greedy(Greedy),
    Chosen(usize),
}

/// One episode as a state machine: [`Episode::next_request`] hands out the next simulation
/// (finishing planning calls, executing their committed actions and starting the next
/// calls on the way), [`Episode::backup`] takes its rewards. Many episodes can thus share
/// one batched backend, each keeping exact sequential POMCP semantics.
pub struct Episode {
    cfg: Config,
    seed: u64,
    env: std::sync::Arc<dyn Environment>,
    grid: Grid,
    settings: SearchSettings,
    allocation: RolloutAllocation,
    commitment: PlanCommitment,
    planner: PlannerKind,
    /// The lawnmower's whole plan (empty for other planners).
    lawnmower_plan: Vec<usize>,
    belief: BeliefId,
    cell: CellId,
    accumulated: f64,
    budget: u32,
    step: u32,
    calls: u32,
    total: u64,
    observed: ObservedRange,
    commitment_counts: BTreeMap<u32, u32>,
    records: Vec<StepRecord>,
    call: Option<Call>,
    started: Instant,
}

impl Episode {
    /// Opens the episode's belief on `backend` and takes the first sample (step 0).
    pub fn start(
        cfg: &Config,
        seed: u64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Self, EpisodeError> {
        let started = Instant::now();
        let env = cfg.environment();
        let grid = env.grid().clone();
        let settings = cfg.search_settings();
        let belief = backend.open_belief(&grid, cfg.hyperparams(), cfg.reward_spec())?;
        let cell = env.start();
        let value = env.truth(cell);
        backend.observe(belief, cell, value)?;
        let planner = cfg.planner.kind;
        let lawnmower_plan = match planner {
            PlannerKind::Lawnmower => {
                baselines::lawnmower_actions(&grid, cell, cfg.episode.steps as usize - 1)
            }
            _ => Vec::new(),
        };
        let c = grid.coords(cell);
        let records = vec![StepRecord {
            step: 0,
            action: None,
            ix: c[0],
            iy: c[1],
            iz: c[2],
            value,
            accumulated_reward: value,
            planning_call: None,
            simulations: 0,
            total_simulations: 0,
            committed_steps: None,
            commit_tests: String::new(),
            planning_seconds: 0.0,
        }];
        Ok(Self {
            seed,
            settings,
            allocation: cfg.rollout_allocation(),
            commitment: cfg.plan_commitment(),
            planner,
            lawnmower_plan,
            cfg: cfg.clone(),
            env,
            grid,
            belief,
            cell,
            accumulated: value,
            budget: cfg.episode.steps,
            step: 0,
            calls: 0,
            total: 0,
            observed: ObservedRange::default(),
            commitment_counts: BTreeMap::new(),
            records,
            call: None,
            started,
        })
    }

    /// The next simulation to evaluate, or `None` once the episode is over. Records of the
    /// steps executed on the way are passed to `on_step`.
    pub fn next_request(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
    ) -> Result<Option<SimRequest>, EpisodeError> {
        loop {
            if let Some(call) = &mut self.call {
                let req = match &mut call.planning {
                    Planning::Pomcp(search) => search.next_request(&self.grid),
                    Planning::Greedy(greedy) => greedy.next_request(),
                    Planning::Chosen(_) => None,
                };
                if let Some(req) = req {
                    return Ok(Some(req));
                }
                let call = self.call.take().expect("checked above");
                self.finish_call(call, backend, on_step)?;
            }
            if self.budget <= 1 {
                return Ok(None);
            }
            self.start_call(backend);
        }
    }

    /// Backs up the rewards of the request [`Self::next_request`] returned last.
    pub fn backup(&mut self, rewards: &[f64]) {
        match &mut self.call.as_mut().expect("a request is in flight").planning {
            Planning::Pomcp(search) => search.backup(rewards),
            Planning::Greedy(greedy) => greedy.backup(rewards),
            Planning::Chosen(_) => unreachable!("a chosen action makes no requests"),
        }
    }

    fn start_call(&mut self, backend: &mut dyn RolloutBackend) {
        let started = Instant::now();
        let planning = match self.planner {
            PlannerKind::Pomcp => None,
            PlannerKind::Greedy => {
                // One step deep: the backend scores each neighbour under the belief.
                backend.begin_call(self.belief, self.cell, 1);
                Some(Planning::Greedy(Greedy::new(
                    &self.grid,
                    self.belief.0,
                    self.cell,
                )))
            }
            PlannerKind::RandomWalk => Some(Planning::Chosen(baselines::random_walk_action(
                &self.grid, self.cell, self.seed, self.calls,
            ))),
            PlannerKind::Lawnmower => {
                Some(Planning::Chosen(self.lawnmower_plan[self.step as usize]))
            }
        };
        if let Some(planning) = planning {
            self.call = Some(Call { planning, started });
            return;
        }
        // Simulations end with the episode: no reward is collected past the budget.
        let remaining_actions = self.budget - 1;
        let max_depth = remaining_actions.min(self.settings.horizon);
        backend.begin_call(self.belief, self.cell, max_depth);
        let k = self.grid.num_actions();
        let n = self.allocation.allocate(
            self.step,
            self.cfg.episode.steps,
            self.cfg.episode.total_rollouts,
            self.total,
            k,
        );
        let search = Search::new(
            &self.grid,
            self.settings,
            self.belief,
            self.seed,
            self.calls,
            self.cell,
            n,
            remaining_actions,
            self.observed,
        );
        self.call = Some(Call {
            planning: Planning::Pomcp(Box::new(search)),
            started,
        });
    }

    fn finish_call(
        &mut self,
        call: Call,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
    ) -> Result<(), EpisodeError> {
        let remaining_actions = self.budget - 1;
        let (committed, simulations) = match call.planning {
            Planning::Pomcp(search) => {
                self.observed = search.observed();
                let committed = plan_commitment(
                    &search.tree,
                    self.commitment,
                    search.best_action(),
                    remaining_actions.min(self.settings.horizon),
                    search.exploration_constant(),
                );
                (committed, search.simulations())
            }
            // Baselines decide one step at a time.
            Planning::Greedy(greedy) => (
                Commitment {
                    actions: vec![greedy.best_action()],
                    tests: Vec::new(),
                },
                greedy.simulations(),
            ),
            Planning::Chosen(action) => (
                Commitment {
                    actions: vec![action],
                    tests: Vec::new(),
                },
                0,
            ),
        };
        let planning_seconds = call.started.elapsed().as_secs_f64();
        self.total += simulations as u64;
        *self
            .commitment_counts
            .entry(committed.actions.len() as u32)
            .or_insert(0) += 1;
        let tests = committed
            .tests
            .iter()
            .map(|t| format!("{t:.6e}"))
            .collect::<Vec<_>>()
            .join(";");
        for (i, &action) in committed.actions.iter().enumerate() {
            self.cell = self.grid.transition(self.cell, action);
            let value = self.env.truth(self.cell);
            backend.observe(self.belief, self.cell, value)?;
            self.accumulated += value;
            self.budget -= 1;
            self.step += 1;
            let c = self.grid.coords(self.cell);
            let first = i == 0;
            let rec = StepRecord {
                step: self.step,
                action: Some(action as u32),
                ix: c[0],
                iy: c[1],
                iz: c[2],
                value,
                accumulated_reward: self.accumulated,
                planning_call: Some(self.calls),
                simulations: if first { simulations } else { 0 },
                total_simulations: self.total,
                committed_steps: first.then_some(committed.actions.len() as u32),
                commit_tests: if first { tests.clone() } else { String::new() },
                planning_seconds: if first { planning_seconds } else { 0.0 },
            };
            on_step(&rec);
            self.records.push(rec);
        }
        self.calls += 1;
        Ok(())
    }

    /// Closes the belief and returns the records and summary.
    pub fn finish(self, backend: &mut dyn RolloutBackend) -> EpisodeResult {
        backend.close_belief(self.belief);
        // Measured before the map metrics, which are an evaluation, not the planner's time.
        let wall_seconds = self.started.elapsed().as_secs_f64();
        let samples: Vec<(CellId, f64)> = self
            .records
            .iter()
            .map(|r| (self.grid.cell([r.ix, r.iy, r.iz]), r.value))
            .collect();
        let map = crate::metrics::map_errors(&*self.env, self.cfg.hyperparams(), &samples).ok();
        let summary = EpisodeSummary {
            environment: self.env.name().to_string(),
            seed: self.seed,
            steps: self.step,
            planning_calls: self.calls,
            total_rollouts: self.total,
            commitment_counts: self.commitment_counts,
            accumulated_reward: self.accumulated,
            map_rmse: map.map(|m| m.rmse),
            map_mae: map.map(|m| m.mae),
            wall_seconds,
            backend: backend.name(),
            config: self.cfg.to_toml(),
        };
        EpisodeResult {
            records: self.records,
            summary,
        }
    }
}
