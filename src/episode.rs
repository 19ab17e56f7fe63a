//! The episode loop: plan → execute the first action → sample the ground truth → append
//! the sample to the GP → repeat while more than one step of budget is left.

use std::time::Instant;

use std::collections::BTreeMap;

use crate::env::{CellId, Environment, Grid};
use crate::planner::adaptive::CallStop;
use crate::planner::allocation::RolloutAllocation;
use crate::planner::baselines::{self, Greedy, PlannerKind};
use crate::planner::commit::{Commitment, PlanCommitment};
use crate::planner::{ObservedRange, Search, SearchSettings};
use crate::rollout::{BackendError, BeliefId, RolloutBackend, SimRequest};
use crate::scenario::Scenario;

// The records' types live in their own file (what results files and suites read).
pub(crate) use crate::records::MemberTotals;
pub use crate::records::{EpisodeResult, EpisodeSummary, StepRecord};

/// Errors of an episode.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error("rollout backend: {0}")]
    Backend(#[from] BackendError),
    /// A sample or the accumulated reward stopped being a finite number (values near
    /// f64::MAX overflow the sum): results files cannot hold it, so the episode stops.
    #[error("step {step}: the sampled value {value} makes the accumulated reward {accumulated}, not a finite number")]
    NonFiniteReward {
        step: u32,
        value: f64,
        accumulated: f64,
    },
}

/// The planning call in progress.
struct Call {
    planning: Planning,
    started: Instant,
    /// The adaptive allocation's stopping rule for this call (`None` for the others).
    stop: Option<CallStop>,
}

/// What a planning call runs: a POMCP search, a greedy one-step scan (both ask the
/// backend for simulations), or a baseline's action chosen without simulations.
enum Planning {
    // Boxed: a search is large next to the baselines' state (one allocation per call).
    Pomcp(Box<Search>),
    Greedy(Greedy),
    Chosen(usize),
}

pub use crate::planner::RootArm;

/// A finished planning call: the actions it committed to, not yet executed.
#[derive(Debug, Clone, PartialEq)]
pub struct CallPlan {
    /// Index of the call in the episode (0-based).
    pub call: u32,
    /// Committed actions, the first always included.
    pub actions: Vec<usize>,
    /// The commitment statistic at each level tested (t-test p-values or UGapEc bounds).
    pub tests: Vec<f64>,
    /// Simulations the call ran.
    pub simulations: u32,
    pub planning_seconds: f64,
    /// Root arms in action order.
    pub root: Vec<RootArm>,
}

/// One episode as a state machine: [`Episode::next_request`] hands out the next simulation
/// (finishing planning calls, executing their committed actions and starting the next
/// calls on the way), [`Episode::backup`] takes its rewards. Many episodes can thus share
/// one batched backend, each keeping exact sequential POMCP semantics.
pub struct Episode {
    scenario: Scenario,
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
    measured: f64,
    budget: u32,
    step: u32,
    calls: u32,
    total: u64,
    observed: ObservedRange,
    commitment_counts: BTreeMap<u32, u32>,
    records: Vec<StepRecord>,
    call: Option<Call>,
    started: Instant,
    /// `None`: a single robot, owning its belief. `Some(r)`: robot r of a fleet
    /// ([`crate::fleet`]), whose belief the fleet owns, observes and may swap per call.
    robot: Option<u32>,
}

impl Episode {
    /// Opens the episode's belief on `backend` and takes the first sample (step 0).
    pub fn start(
        scenario: &Scenario,
        seed: u64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Self, EpisodeError> {
        // A named start of a single robot (`fleet.starts`), else the environment's.
        let cell = scenario.fleet.starts[0];
        let truth = scenario.env.truth(cell);
        let value = crate::sensor::measure(truth, scenario.sensor_noise, seed, 0);
        Self::start_at(scenario, seed, backend, cell, Some(truth), value)
    }

    /// Opens the episode's belief with a first sample given by the caller (a live robot's
    /// first measurement `value` at `cell`, `truth` = `None`: the ground truth there is
    /// not known) instead of the environment's start and ground truth.
    pub fn start_at(
        scenario: &Scenario,
        seed: u64,
        backend: &mut dyn RolloutBackend,
        cell: CellId,
        truth: Option<f64>,
        value: f64,
    ) -> Result<Self, EpisodeError> {
        if !value.is_finite() {
            return Err(EpisodeError::NonFiniteReward {
                step: 0,
                value,
                accumulated: value,
            });
        }
        let belief =
            backend.open_belief(scenario.env.grid(), scenario.hyperparams, scenario.reward)?;
        backend.observe(belief, cell, value)?;
        Ok(Self::assemble(
            scenario, seed, belief, cell, truth, value, None, None,
        ))
    }

    /// Robot `robot` of a fleet, whose first sample (`value` at `cell`, ground truth
    /// `truth` where known) the fleet's belief `belief` has taken; `lawnmower` is its
    /// share of the field's sweep.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn member(
        scenario: &Scenario,
        seed: u64,
        robot: u32,
        belief: BeliefId,
        cell: CellId,
        truth: Option<f64>,
        value: f64,
        lawnmower: Vec<usize>,
    ) -> Self {
        let l = Some(lawnmower);
        Self::assemble(scenario, seed, belief, cell, truth, value, l, Some(robot))
    }

    #[allow(clippy::too_many_arguments)]
    fn assemble(
        scenario: &Scenario,
        seed: u64,
        belief: BeliefId,
        cell: CellId,
        truth: Option<f64>,
        value: f64,
        lawnmower: Option<Vec<usize>>,
        robot: Option<u32>,
    ) -> Self {
        let started = Instant::now();
        let env = scenario.env.clone();
        let grid = env.grid().clone();
        let settings = scenario.settings;
        let planner = scenario.planner;
        let lawnmower_plan = match (planner, lawnmower) {
            (PlannerKind::Lawnmower, Some(plan)) => plan,
            (PlannerKind::Lawnmower, None) => {
                baselines::lawnmower_actions(&grid, cell, scenario.steps as usize - 1)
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
            truth,
            accumulated_reward: truth.unwrap_or(value),
            planning_call: None,
            simulations: 0,
            total_simulations: 0,
            committed_steps: None,
            commit_tests: String::new(),
            planning_seconds: 0.0,
            robot,
        }];
        Self {
            seed,
            settings,
            allocation: scenario.allocation,
            commitment: scenario.commitment,
            planner,
            lawnmower_plan,
            scenario: scenario.clone(),
            env,
            grid,
            belief,
            cell,
            accumulated: truth.unwrap_or(value),
            measured: value,
            budget: scenario.steps,
            step: 0,
            calls: 0,
            total: 0,
            observed: ObservedRange::default(),
            commitment_counts: BTreeMap::new(),
            records,
            call: None,
            started,
            robot,
        }
    }

    /// Appends the next wave of simulation requests to `out` (W simulations × K rollouts
    /// of the current planning call, see [`Search::next_wave`]); returns `false` once the
    /// episode is over. Records of the steps executed on the way are passed to `on_step`.
    pub fn next_wave(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
        out: &mut Vec<SimRequest>,
    ) -> Result<bool, EpisodeError> {
        loop {
            if self.call.is_some() {
                if self.continue_wave(out) {
                    return Ok(true);
                }
                let call = self.call.take().expect("checked above");
                self.finish_call(call, backend, on_step)?;
            }
            if self.budget <= 1 {
                return Ok(false);
            }
            self.start_call(backend);
        }
    }

    /// The next wave of the planning call in progress, if it has one, without touching the
    /// backend: what [`Self::next_wave`] appends when no call ends or starts on the way.
    /// Returns `false` where the episode needs [`Self::next_wave`] (a call ends, starts, or
    /// the episode is over). Episodes can run this in parallel: it only walks their trees.
    pub fn continue_wave(&mut self, out: &mut Vec<SimRequest>) -> bool {
        let Some(call) = &mut self.call else {
            return false;
        };
        match &mut call.planning {
            Planning::Pomcp(search) => {
                // Between waves only: a wave in flight is always backed up whole.
                if let Some(stop) = call
                    .stop
                    .as_mut()
                    .filter(|s| s.is_due(search.simulations()))
                {
                    let tree = &search.tree;
                    let arms: Vec<_> = tree.children(0).map(|c| tree.stats[c as usize]).collect();
                    if stop.should_stop(search.simulations(), &arms, search.exploration_constant())
                    {
                        return false;
                    }
                }
                if let Some(ms) = self.settings.time_budget_ms {
                    // The deadline cuts a call short, never below the allocation's floor
                    // (A + 2, or the whole allocation where that is smaller).
                    let floor = search.budget().min(self.grid.num_actions() as u32 + 2);
                    if search.simulations() >= floor
                        && call.started.elapsed().as_secs_f64() * 1e3 >= ms
                    {
                        return false;
                    }
                }
                search.next_wave(&self.grid, out) > 0
            }
            Planning::Greedy(greedy) => match greedy.next_request() {
                Some(req) => {
                    out.push(req);
                    true
                }
                None => false,
            },
            Planning::Chosen(_) => false,
        }
    }

    /// Backs up the rewards of the requests [`Self::next_wave`] appended last, in order.
    pub fn backup_wave(&mut self, rewards: &[Vec<f64>]) {
        match &mut self.call.as_mut().expect("a wave is in flight").planning {
            Planning::Pomcp(search) => search.backup_wave(rewards),
            // The greedy planner hands out one request at a time.
            Planning::Greedy(greedy) => greedy.backup(&rewards[0]),
            Planning::Chosen(_) => unreachable!("a chosen action makes no requests"),
        }
    }

    /// Starts a planning call from the current cell (a fleet starts its members' calls one
    /// robot at a time, [`crate::fleet`]).
    pub(crate) fn start_call(&mut self, backend: &mut dyn RolloutBackend) {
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
            self.call = Some(Call {
                planning,
                started,
                stop: None,
            });
            return;
        }
        // Simulations end with the episode: no reward is collected past the budget.
        let remaining_actions = self.budget - 1;
        let max_depth = remaining_actions.min(self.settings.horizon);
        backend.begin_call(self.belief, self.cell, max_depth);
        let k = self.grid.num_actions();
        let n = self.allocation.allocate(
            self.step,
            self.scenario.steps,
            self.scenario.total_simulations,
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
        let stop = match self.allocation {
            RolloutAllocation::Adaptive(a) => Some(CallStop::new(
                &a,
                a.call_budget(
                    remaining_actions,
                    self.scenario.steps,
                    self.scenario.total_simulations,
                    self.total,
                    k,
                ),
            )),
            _ => None,
        };
        self.call = Some(Call {
            planning: Planning::Pomcp(Box::new(search)),
            started,
            stop,
        });
    }

    fn finish_call(
        &mut self,
        call: Call,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
    ) -> Result<(), EpisodeError> {
        let plan = self.conclude_call(call);
        for i in 0..plan.actions.len() {
            let cell = self.grid.transition(self.cell, plan.actions[i]);
            let (truth, sigma) = (self.env.truth(cell), self.scenario.sensor_noise);
            let value = crate::sensor::measure(truth, sigma, self.seed, self.step + 1);
            let rec = self.take_sample(Some((&plan, i)), cell, Some(truth), value, backend)?;
            on_step(&rec);
        }
        Ok(())
    }

    /// Ends the planning call in progress (its waves done or stopped): its committed
    /// actions, counted but not executed yet.
    pub(crate) fn end_call(&mut self) -> CallPlan {
        let call = self.call.take().expect("a planning call is in progress");
        self.conclude_call(call)
    }

    /// The belief the next planning call searches (a fleet member's: the shared belief,
    /// or this call's fantasy belief).
    pub(crate) fn set_belief(&mut self, belief: BeliefId) {
        self.belief = belief;
    }

    /// Ends a planning call: its committed actions, counted but not executed yet.
    fn conclude_call(&mut self, call: Call) -> CallPlan {
        let remaining_actions = self.budget - 1;
        let (committed, simulations, root) = match call.planning {
            Planning::Pomcp(search) => {
                let out = search.finish(
                    self.commitment,
                    remaining_actions.min(self.settings.horizon),
                );
                self.observed = out.observed;
                (out.commitment, out.simulations, out.root)
            }
            // Baselines decide one step at a time.
            Planning::Greedy(greedy) => (
                Commitment {
                    actions: vec![greedy.best_action()],
                    tests: Vec::new(),
                },
                greedy.simulations(),
                Vec::new(),
            ),
            Planning::Chosen(action) => (
                Commitment {
                    actions: vec![action],
                    tests: Vec::new(),
                },
                0,
                Vec::new(),
            ),
        };
        let planning_seconds = call.started.elapsed().as_secs_f64();
        self.total += simulations as u64;
        *self
            .commitment_counts
            .entry(committed.actions.len() as u32)
            .or_insert(0) += 1;
        let plan = CallPlan {
            call: self.calls,
            actions: committed.actions,
            tests: committed.tests,
            simulations,
            planning_seconds,
            root,
        };
        self.calls += 1;
        plan
    }

    /// Runs one whole planning call from the current cell (alone on `backend`, as a batch
    /// of one) and returns its committed actions without executing them: the live-use
    /// hook ([`crate::live::planner`]), where the samples come from outside. `None` once the
    /// budget is spent.
    pub fn plan_call(
        &mut self,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Option<CallPlan>, EpisodeError> {
        self.plan_call_within(backend, None)
    }

    /// [`Self::plan_call`] with this call's deadline in milliseconds (`None`: the
    /// configured `planner.time_budget_ms`, if any), for a live caller that knows how much
    /// time its control loop has left.
    pub fn plan_call_within(
        &mut self,
        backend: &mut dyn RolloutBackend,
        time_budget_ms: Option<f64>,
    ) -> Result<Option<CallPlan>, EpisodeError> {
        let configured = self.settings.time_budget_ms;
        self.settings.time_budget_ms = time_budget_ms.or(configured);
        let plan = self.run_live_call(backend);
        self.settings.time_budget_ms = configured;
        plan
    }

    fn run_live_call(
        &mut self,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Option<CallPlan>, EpisodeError> {
        if self.budget <= 1 {
            return Ok(None);
        }
        self.start_call(backend);
        let mut reqs = Vec::new();
        let mut out = Vec::new();
        loop {
            reqs.clear();
            if !self.continue_wave(&mut reqs) {
                break;
            }
            out.resize_with(reqs.len(), Vec::new);
            backend.simulate(&reqs, &mut out[..reqs.len()])?;
            self.backup_wave(&out[..reqs.len()]);
        }
        Ok(Some(self.end_call()))
    }

    /// Takes a real sample: the robot is at `cell` and measured `value` there, where the
    /// ground truth is `truth` (`None` for a live caller's sample: not known). `planned`
    /// names the action of a [`CallPlan`] that brought it there (its index in the plan),
    /// or `None` for a sample no plan asked for (recorded without an action). Every sample
    /// after the first spends one step of the budget (never below the last one).
    pub fn take_sample(
        &mut self,
        planned: Option<(&CallPlan, usize)>,
        cell: CellId,
        truth: Option<f64>,
        value: f64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<StepRecord, EpisodeError> {
        let accumulated = self.accumulated + truth.unwrap_or(value);
        let measured = self.measured + value;
        if !(accumulated.is_finite() && measured.is_finite()) {
            return Err(EpisodeError::NonFiniteReward {
                step: self.step + 1,
                value,
                accumulated,
            });
        }
        // The episode moves only once the belief has taken the sample: a refused sample
        // leaves the episode where it was. A fleet observes its members' samples itself.
        if self.robot.is_none() {
            backend.observe(self.belief, cell, value)?;
        }
        self.cell = cell;
        self.accumulated = accumulated;
        self.measured = measured;
        self.budget = self.budget.saturating_sub(1).max(1);
        self.step += 1;
        let c = self.grid.coords(self.cell);
        let first = planned.is_some_and(|(_, i)| i == 0);
        let rec = StepRecord {
            step: self.step,
            action: planned.map(|(p, i)| p.actions[i] as u32),
            ix: c[0],
            iy: c[1],
            iz: c[2],
            value,
            truth,
            accumulated_reward: self.accumulated,
            planning_call: planned.map(|(p, _)| p.call),
            simulations: match planned {
                Some((p, 0)) => p.simulations,
                _ => 0,
            },
            total_simulations: self.total,
            committed_steps: planned
                .filter(|_| first)
                .map(|(p, _)| p.actions.len() as u32),
            commit_tests: match planned {
                Some((p, 0)) => p
                    .tests
                    .iter()
                    .map(|t| format!("{t:.6e}"))
                    .collect::<Vec<_>>()
                    .join(";"),
                _ => String::new(),
            },
            planning_seconds: match planned {
                Some((p, 0)) => p.planning_seconds,
                _ => 0.0,
            },
            robot: self.robot,
        };
        self.records.push(rec.clone());
        Ok(rec)
    }

    /// The grid the episode moves on.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The cell of the last sample (where the next planning call starts).
    pub fn cell(&self) -> CellId {
        self.cell
    }

    /// Steps of budget left (samples still to take, plus one).
    pub fn budget(&self) -> u32 {
        self.budget
    }

    /// Records of every sample so far, the first included.
    pub fn records(&self) -> &[StepRecord] {
        &self.records
    }

    /// A fleet member's records and totals (its belief is the fleet's to close).
    pub(crate) fn into_totals(self) -> MemberTotals {
        MemberTotals {
            records: self.records,
            steps: self.step,
            calls: self.calls,
            total: self.total,
            commitment_counts: self.commitment_counts,
            accumulated: self.accumulated,
            measured: self.measured,
        }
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
        let map = crate::metrics::map_errors(&*self.env, self.scenario.hyperparams, &samples).ok();
        let max_found = crate::metrics::max_found(&*self.env, &samples);
        let summary = EpisodeSummary {
            environment: self.env.name().to_string(),
            seed: self.seed,
            steps: self.step,
            planning_calls: self.calls,
            total_simulations: self.total,
            leaf_rollouts: self.total * self.settings.rollouts_per_leaf.max(1) as u64,
            commitment_counts: self.commitment_counts,
            accumulated_reward: self.accumulated,
            accumulated_measured: Some(self.measured),
            map_rmse: map.map(|m| m.rmse),
            map_mae: map.map(|m| m.mae),
            map_cells: map
                .filter(|_| self.grid.blocked.is_some())
                .map(|m| m.cells as u64),
            max_found: Some(max_found),
            regret: Some(crate::metrics::field_maximum(&*self.env) - max_found),
            wall_seconds,
            backend: backend.label(),
            time_budget_ms: self.settings.time_budget_ms,
            config: self.scenario.config_toml.to_string(),
            fleet: None,
        };
        EpisodeResult {
            records: self.records,
            summary,
        }
    }
}
