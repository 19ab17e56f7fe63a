//! A fleet episode: `[fleet] robots` robots, one shared GP belief of all their real
//! samples, plans that account for each other (README: "Fleets").
//!
//! Each step the robots decide in robot order. A robot with committed actions left takes
//! its next one; the others run a planning call — each robot is an [`Episode`] member whose
//! calls this machine starts one at a time. Under `sequential` coordination the call
//! searches a *fantasy belief*: the shared samples plus the cells the robots before it
//! chose this step and every committed robot's next cells, each fantasised at the shared
//! posterior mean (appending y = μ(x) leaves the mean unchanged and only shrinks the
//! variance, as a simulation's own fantasies do). Under `independent` it searches the
//! shared belief. Once every robot has decided, all execute, sample, and the shared
//! belief takes their samples in robot order.
//!
//! A move into a cell that a robot earlier in the order has chosen, or into the cell a
//! later robot would keep by staying, becomes "stay" (action 0), and the rest of that
//! robot's commitment is dropped: no two robots ever end a step in one cell (they start in
//! distinct cells; the proof is in the README).
//!
//! [`Fleet`] has [`Episode`]'s lockstep shape (`continue_wave`, `next_wave`,
//! `backup_wave`, `finish`), so [`crate::runner::lockstep`] batches fleets as it batches
//! episodes: a wave holds each fleet's current robot, robot i's search starting once
//! robot i − 1's is done.

mod batched;
pub mod spec;
pub mod starts;

pub use batched::Batched;

use std::collections::BTreeMap;
use std::time::Instant;

use crate::env::{CellId, Grid};
use crate::episode::{CallPlan, Episode, EpisodeError, EpisodeResult, StepRecord};
use crate::gp::Gp;
use crate::planner::baselines::PlannerKind;
use crate::records::{EpisodeSummary, FleetSummary, RobotSummary};
use crate::rollout::{BackendError, BeliefId, RolloutBackend, SimRequest};
use crate::scenario::Scenario;
use spec::{robot_seed, Coordination};

/// A robot's decision of the step being planned: where it ends the step and the plan (and
/// the index in it) of the action that takes it there.
struct Decision {
    cell: CellId,
    plan: CallPlan,
    index: usize,
}

/// One fleet episode as a state machine (see the module's doc).
pub struct Fleet {
    scenario: Scenario,
    seed: u64,
    grid: Grid,
    robots: Vec<Episode>,
    seeds: Vec<u64>,
    starts: Vec<CellId>,
    shared: BeliefId,
    /// The real samples in the order the shared belief took them (a fantasy belief takes
    /// them again).
    samples: Vec<(CellId, f64)>,
    /// A host copy of the shared belief's GP (`sequential` only): the fantasies' values.
    host: Option<Gp>,
    /// Each robot's plan its next action comes from, with that action's index.
    plans: Vec<Option<(CallPlan, usize)>>,
    /// This step's decisions so far, by robot.
    decided: Vec<Option<Decision>>,
    /// This step's fantasised cells, in the order the fantasy belief takes them.
    fantasies: Vec<CellId>,
    /// This step's fantasy belief, with how many of `fantasies` it has taken.
    fantasy: Option<(BeliefId, usize)>,
    /// The next robot to decide this step.
    next: usize,
    /// The robot whose planning call is in progress.
    planning: Option<usize>,
    yielded: Vec<u32>,
    started: Instant,
}

impl Fleet {
    /// Opens the shared belief on `backend` and takes every robot's first sample (step 0),
    /// in robot order.
    pub fn start(
        scenario: &Scenario,
        seed: u64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Self, EpisodeError> {
        let started = Instant::now();
        let spec = &scenario.fleet;
        let grid = scenario.env.grid().clone();
        let n = spec.robots;
        let hyp = scenario.hyperparams;
        let mut host = match spec.coordination {
            Coordination::Sequential => Some(Gp::new(hyp).map_err(BackendError::from)?),
            Coordination::Independent => None,
        };
        let seeds: Vec<u64> = (0..n).map(|r| robot_seed(seed, r)).collect();
        let mut first = Vec::with_capacity(n as usize);
        for (&cell, &robot_seed) in spec.starts.iter().zip(&seeds) {
            let truth = scenario.env.truth(cell);
            let value = crate::sensor::measure(truth, scenario.sensor_noise, robot_seed, 0);
            if !value.is_finite() {
                return Err(EpisodeError::NonFiniteReward {
                    step: 0,
                    value,
                    accumulated: value,
                });
            }
            first.push((cell, truth, value));
        }
        let shared = backend.open_belief(&grid, hyp, scenario.reward)?;
        let mut samples = Vec::new();
        let mut robots = Vec::with_capacity(n as usize);
        for (r, &(cell, truth, value)) in first.iter().enumerate() {
            backend.observe(shared, cell, value)?;
            if let Some(gp) = host.as_mut() {
                gp.push(grid.point(cell), value)
                    .map_err(BackendError::from)?;
            }
            samples.push((cell, value));
            let lawnmower = match scenario.planner {
                PlannerKind::Lawnmower => {
                    let steps = scenario.steps as usize - 1;
                    starts::strip_lawnmower(&grid, cell, r as u32, n, steps)
                }
                _ => Vec::new(),
            };
            let (s, r32) = (seeds[r], r as u32);
            let ep = Episode::member(
                scenario,
                s,
                r32,
                shared,
                cell,
                Some(truth),
                value,
                lawnmower,
            );
            robots.push(ep);
        }
        let mut fleet = Self {
            scenario: scenario.clone(),
            seed,
            grid,
            robots,
            seeds,
            starts: spec.starts.clone(),
            shared,
            samples,
            host,
            plans: (0..n).map(|_| None).collect(),
            decided: (0..n).map(|_| None).collect(),
            fantasies: Vec::new(),
            fantasy: None,
            next: 0,
            planning: None,
            yielded: vec![0; n as usize],
            started,
        };
        fleet.begin_step();
        Ok(fleet)
    }

    /// Appends the next wave of the planning call in progress to `out`, deciding,
    /// executing and starting calls on the way (as [`Episode::next_wave`]); `false` once
    /// the episode is over. Every robot's executed steps go to `on_step`, in robot order.
    pub fn next_wave(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
        out: &mut Vec<SimRequest>,
    ) -> Result<bool, EpisodeError> {
        loop {
            if let Some(i) = self.planning {
                if self.robots[i].continue_wave(out) {
                    return Ok(true);
                }
                let plan = self.robots[i].end_call();
                self.planning = None;
                self.plans[i] = Some((plan, 0));
                self.decide(i);
                self.next = i + 1;
            }
            // The robots share one budget of steps: they move together.
            if self.robots[0].budget() <= 1 {
                return Ok(false);
            }
            while self.next < self.robots.len() {
                let i = self.next;
                if self.plans[i].is_none() {
                    let belief = self.belief_for_call(backend)?;
                    self.robots[i].set_belief(belief);
                    self.robots[i].start_call(backend);
                    self.planning = Some(i);
                    break;
                }
                self.decide(i);
                self.next += 1;
            }
            if self.planning.is_none() {
                self.execute(backend, on_step)?;
            }
        }
    }

    /// The next wave of the call in progress without touching the backend (see
    /// [`Episode::continue_wave`]); `false` where the fleet needs [`Self::next_wave`].
    pub fn continue_wave(&mut self, out: &mut Vec<SimRequest>) -> bool {
        match self.planning {
            Some(i) => self.robots[i].continue_wave(out),
            None => false,
        }
    }

    /// Backs up the rewards of the requests the last wave appended, in order.
    pub fn backup_wave(&mut self, rewards: &[Vec<f64>]) {
        let i = self.planning.expect("a wave is in flight");
        self.robots[i].backup_wave(rewards);
    }

    /// A new step: under `sequential`, the committed robots' next cells are the first
    /// fantasies (every robot that plans this step sees them).
    fn begin_step(&mut self) {
        self.next = 0;
        self.fantasies.clear();
        if self.scenario.fleet.coordination != Coordination::Sequential {
            return;
        }
        for (r, slot) in self.plans.iter().enumerate() {
            if let Some((plan, index)) = slot {
                let mut cell = self.robots[r].cell();
                for &a in &plan.actions[*index..] {
                    cell = self.grid.transition(cell, a);
                    self.fantasies.push(cell);
                }
            }
        }
    }

    /// The belief the next planning call searches: the shared one, or (`sequential`, with
    /// fantasies) this step's fantasy belief, opened on first use with every real sample
    /// and given the fantasies it has not taken yet.
    fn belief_for_call(
        &mut self,
        backend: &mut dyn RolloutBackend,
    ) -> Result<BeliefId, BackendError> {
        if self.fantasies.is_empty() {
            return Ok(self.shared);
        }
        let s = &self.scenario;
        let (belief, taken) = match self.fantasy {
            Some(f) => f,
            None => {
                let b = backend.open_belief(&self.grid, s.hyperparams, s.reward)?;
                for &(cell, value) in &self.samples {
                    backend.observe(b, cell, value)?;
                }
                (b, 0)
            }
        };
        let host = self.host.as_ref().expect("sequential keeps a host GP");
        for &cell in &self.fantasies[taken..] {
            backend.observe(belief, cell, host.mean(&self.grid.point(cell)))?;
        }
        self.fantasy = Some((belief, self.fantasies.len()));
        Ok(belief)
    }

    /// Robot `i` takes its next action, or "stay" where a teammate has the cell (see the
    /// module's doc); a robot that has just planned adds the cells of its plan to the
    /// fantasies of the robots after it.
    fn decide(&mut self, i: usize) {
        let (mut plan, index) = self.plans[i].take().expect("robot i has a plan");
        let from = self.robots[i].cell();
        let stay = self.grid.transition(from, 0);
        let target = self.grid.transition(from, plan.actions[index]);
        let earlier = self.decided[..i].iter().flatten().any(|d| d.cell == target);
        let later = self.robots[i + 1..]
            .iter()
            .any(|r| self.grid.transition(r.cell(), 0) == target);
        let yields = target != stay && (earlier || later);
        let sequential = self.scenario.fleet.coordination == Coordination::Sequential;
        if yields {
            self.yielded[i] += 1;
            plan.actions.truncate(index + 1);
            plan.actions[index] = 0;
            if sequential && index == 0 {
                self.fantasies.push(stay);
            }
        } else if sequential && index == 0 {
            let mut cell = from;
            for &a in &plan.actions {
                cell = self.grid.transition(cell, a);
                self.fantasies.push(cell);
            }
        }
        let cell = if yields { stay } else { target };
        if index + 1 < plan.actions.len() {
            self.plans[i] = Some((plan.clone(), index + 1));
        }
        self.decided[i] = Some(Decision { cell, plan, index });
    }

    /// Every robot has decided: all execute and sample, the shared belief takes the
    /// samples in robot order, and the next step begins.
    fn execute(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(&StepRecord),
    ) -> Result<(), EpisodeError> {
        if let Some((b, _)) = self.fantasy.take() {
            backend.close_belief(b);
        }
        let sigma = self.scenario.sensor_noise;
        for i in 0..self.robots.len() {
            let d = self.decided[i].take().expect("every robot decided");
            let truth = self.scenario.env.truth(d.cell);
            let step = self.robots[i].records().len() as u32;
            let value = crate::sensor::measure(truth, sigma, self.seeds[i], step);
            let planned = Some((&d.plan, d.index));
            let rec = self.robots[i].take_sample(planned, d.cell, Some(truth), value, backend)?;
            backend.observe(self.shared, d.cell, value)?;
            if let Some(gp) = self.host.as_mut() {
                gp.push(self.grid.point(d.cell), value)
                    .map_err(BackendError::from)?;
            }
            self.samples.push((d.cell, value));
            on_step(&rec);
        }
        self.begin_step();
        Ok(())
    }

    /// Closes the beliefs and returns every robot's records (step by step, robot order
    /// within a step) and the fleet's summary.
    pub fn finish(self, backend: &mut dyn RolloutBackend) -> EpisodeResult {
        backend.close_belief(self.shared);
        if let Some((b, _)) = self.fantasy {
            backend.close_belief(b);
        }
        let wall_seconds = self.started.elapsed().as_secs_f64();
        let env = &*self.scenario.env;
        let hyp = self.scenario.hyperparams;
        let map = crate::metrics::map_errors(env, hyp, &self.samples).ok();
        let max_found = crate::metrics::max_found(env, &self.samples);
        let totals: Vec<_> = self.robots.into_iter().map(|r| r.into_totals()).collect();
        let mut counts = BTreeMap::new();
        let mut per_robot = Vec::with_capacity(totals.len());
        for (r, t) in totals.iter().enumerate() {
            for (&k, &v) in &t.commitment_counts {
                *counts.entry(k).or_insert(0) += v;
            }
            per_robot.push(RobotSummary {
                robot: r as u32,
                start: self.grid.coords(self.starts[r]),
                planning_calls: t.calls,
                total_simulations: t.total,
                accumulated_reward: t.accumulated,
                accumulated_measured: t.measured,
                yielded_moves: self.yielded[r],
            });
        }
        let total: u64 = totals.iter().map(|t| t.total).sum();
        let settings = &self.scenario.settings;
        let spec = &self.scenario.fleet;
        let summary = EpisodeSummary {
            environment: env.name().to_string(),
            seed: self.seed,
            steps: totals[0].steps,
            planning_calls: totals.iter().map(|t| t.calls).sum(),
            total_simulations: total,
            leaf_rollouts: total * settings.rollouts_per_leaf.max(1) as u64,
            commitment_counts: counts,
            accumulated_reward: totals.iter().map(|t| t.accumulated).sum(),
            accumulated_measured: Some(totals.iter().map(|t| t.measured).sum()),
            map_rmse: map.map(|m| m.rmse),
            map_mae: map.map(|m| m.mae),
            map_cells: map
                .filter(|_| self.grid.blocked.is_some())
                .map(|m| m.cells as u64),
            max_found: Some(max_found),
            regret: Some(crate::metrics::field_maximum(env) - max_found),
            wall_seconds,
            backend: backend.label(),
            time_budget_ms: settings.time_budget_ms,
            config: self.scenario.config_toml.to_string(),
            fleet: Some(FleetSummary {
                robots: spec.robots,
                coordination: spec.coordination.name().to_string(),
                per_robot,
            }),
        };
        let steps = totals[0].records.len();
        let mut records = Vec::with_capacity(steps * totals.len());
        let mut rows: Vec<_> = totals.into_iter().map(|t| t.records.into_iter()).collect();
        for _ in 0..steps {
            records.extend(rows.iter_mut().filter_map(Iterator::next));
        }
        EpisodeResult { records, summary }
    }
}
