//! The live planner of a fleet (`[fleet] robots` > 1): [`super::planner::Planner`] hands
//! the requests that name a `robot` here. One shared belief holds every robot's samples in
//! the order they arrive; each robot is an [`Episode`] member with its own budget, seed,
//! calls and commitment, as in a fleet episode ([`crate::fleet`]).
//!
//! `plan` for robot i under `sequential` searches a fantasy belief: the real samples plus
//! the teammates' latest plans — first the cells of every teammate executing (or about to
//! execute) an earlier call's commitment, in robot order, then the cells of the teammates
//! that planned since their last sample, in robot order — each valued at the real samples'
//! posterior mean. The move yields to "stay" where a teammate's latest plan targets the
//! cell, or where a teammate without a plan would stay. Called in the order a fleet
//! episode runs (every robot's `plan` in robot order, then every robot's `observe` in robot
//! order), fed the ground truth, this is `gpomcp run`'s fleet episode bit for bit
//! (tests/it/online.rs checks it).

use super::answers::{check_plan, Committed, OnlineError, Plan};
use crate::env::{CellId, Grid};
use crate::episode::{Episode, EpisodeError, StepRecord};
use crate::fleet::spec::{robot_seed, Coordination};
use crate::fleet::starts::strip_lawnmower;
use crate::gp::Gp;
use crate::planner::baselines::PlannerKind;
use crate::rollout::{BackendError, BeliefId, RolloutBackend};
use crate::scenario::Scenario;

/// A plan handed out and not yet sampled.
struct Awaiting {
    plan: Plan,
    /// The index of its action in the committed plan.
    index: usize,
    target: CellId,
    /// What the robot's teammates fantasise of it meanwhile.
    cells: Vec<CellId>,
}

#[derive(Default)]
struct Robot {
    /// Started by the robot's first sample.
    episode: Option<Episode>,
    committed: Option<Committed>,
    awaiting: Option<Awaiting>,
}

/// A live fleet: its shared belief and its robots.
pub(crate) struct FleetPlanner {
    scenario: Scenario,
    seed: u64,
    grid: Grid,
    shared: Option<BeliefId>,
    /// The real samples in the order the shared belief took them.
    samples: Vec<(CellId, f64)>,
    robots: Vec<Robot>,
    /// Every robot's records in the order they arrived.
    records: Vec<StepRecord>,
}

impl FleetPlanner {
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        Self {
            grid: scenario.env.grid().clone(),
            robots: (0..scenario.fleet.robots)
                .map(|_| Robot::default())
                .collect(),
            scenario: scenario.clone(),
            seed,
            shared: None,
            samples: Vec::new(),
            records: Vec::new(),
        }
    }

    /// Starts over: an empty belief, no robot started.
    pub fn reset(&mut self, seed: u64, backend: &mut dyn RolloutBackend) {
        if let Some(b) = self.shared.take() {
            backend.close_belief(b);
        }
        *self = Self::new(&self.scenario, seed);
    }

    pub fn records(&self) -> &[StepRecord] {
        &self.records
    }

    /// Robot `r`'s budget of steps left (`episode.steps` before its first sample).
    pub fn budget(&self, r: usize) -> u32 {
        let ep = self.robots[r].episode.as_ref();
        ep.map_or(self.scenario.steps, |e| e.budget())
    }

    /// The index in its committed plan of the action robot `r`'s sample at `cell`
    /// executes, if it is the cell the robot's last plan targeted.
    pub fn awaited(&self, r: usize, cell: CellId) -> Option<usize> {
        let a = self.robots[r].awaiting.as_ref()?;
        (a.target == cell).then_some(a.index)
    }

    /// Robot `r`'s sample: its first starts it (and the shared belief with the fleet's
    /// first), a later one is a step of its episode (`index`: the planned action it
    /// executes). The shared belief takes it once the robot's episode has.
    pub fn take_sample(
        &mut self,
        r: usize,
        index: Option<usize>,
        cell: CellId,
        value: f64,
        backend: &mut dyn RolloutBackend,
    ) -> Result<StepRecord, OnlineError> {
        let shared = match self.shared {
            Some(b) => b,
            None => {
                let s = &self.scenario;
                backend
                    .open_belief(&self.grid, s.hyperparams, s.reward)
                    .map_err(be)?
            }
        };
        self.shared = Some(shared);
        let s = &self.scenario;
        let robot = &mut self.robots[r];
        let rec = match robot.episode.as_mut() {
            None => {
                let (r32, seed) = (r as u32, robot_seed(self.seed, r as u32));
                let lawnmower = match s.planner {
                    PlannerKind::Lawnmower => {
                        let n = s.steps as usize - 1;
                        strip_lawnmower(&self.grid, cell, r32, s.fleet.robots, n)
                    }
                    _ => Vec::new(),
                };
                let ep = Episode::member(s, seed, r32, shared, cell, None, value, lawnmower);
                robot.episode.insert(ep).records()[0].clone()
            }
            Some(ep) => {
                let planned = index.and_then(|i| robot.committed.as_ref().map(|c| (&c.plan, i)));
                ep.take_sample(planned, cell, None, value, backend)?
            }
        };
        backend.observe(shared, cell, value).map_err(be)?;
        robot.awaiting = None;
        if index.is_none() {
            robot.committed = None;
        }
        self.samples.push((cell, value));
        self.records.push(rec.clone());
        Ok(rec)
    }

    /// The action robot `r` takes now (see the module's doc); `gp` is the real samples'
    /// posterior (the fantasies' values).
    pub fn plan(
        &mut self,
        r: usize,
        gp: &Gp,
        time_budget_ms: Option<f64>,
        backend: &mut dyn RolloutBackend,
    ) -> Result<Plan, OnlineError> {
        if self.robots[r].episode.is_none() {
            return Err(OnlineError::NoObservation);
        }
        if let Some(a) = &self.robots[r].awaiting {
            return Ok(a.plan.clone());
        }
        let pending =
            (self.robots[r].committed.as_ref()).is_some_and(|c| c.next < c.plan.actions.len());
        if !pending {
            let plan = self.call(r, gp, time_budget_ms, backend)?;
            self.robots[r].committed = Some(Committed { plan, next: 0 });
        }
        let taken: Vec<CellId> = (self.robots.iter().enumerate())
            .filter(|&(j, _)| j != r)
            .filter_map(|(_, t)| match (&t.awaiting, &t.episode) {
                (Some(a), _) => Some(a.target),
                (None, Some(ep)) => Some(self.grid.transition(ep.cell(), 0)),
                (None, None) => None,
            })
            .collect();
        let robot = &mut self.robots[r];
        let ep = robot.episode.as_ref().expect("checked above");
        let c = robot.committed.as_mut().expect("set above");
        let i = c.next;
        c.next += 1;
        let from = ep.cell();
        let stay = self.grid.transition(from, 0);
        let mut cells = Vec::new();
        let mut at = from;
        for &a in &c.plan.actions[i..] {
            at = self.grid.transition(at, a);
            cells.push(at);
        }
        let mut target = cells[0];
        if target != stay && taken.contains(&target) {
            c.plan.actions.truncate(i + 1);
            c.plan.actions[i] = 0;
            target = stay;
            if i == 0 {
                cells = vec![stay];
            }
        }
        let plan = Plan::of_call(&self.grid, &c.plan, i, target, ep.records().len() as u32);
        robot.awaiting = Some(Awaiting {
            plan: plan.clone(),
            index: i,
            target,
            cells,
        });
        Ok(plan)
    }

    /// Robot `r`'s planning call, on the shared belief or its fantasy belief (opened for
    /// the call and closed after it).
    fn call(
        &mut self,
        r: usize,
        gp: &Gp,
        time_budget_ms: Option<f64>,
        backend: &mut dyn RolloutBackend,
    ) -> Result<crate::episode::CallPlan, OnlineError> {
        let shared = self.shared.expect("a robot has sampled");
        let fantasies = match self.scenario.fleet.coordination {
            Coordination::Sequential => self.fantasies(r),
            Coordination::Independent => Vec::new(),
        };
        let belief = if fantasies.is_empty() {
            shared
        } else {
            let s = &self.scenario;
            let b = backend
                .open_belief(&self.grid, s.hyperparams, s.reward)
                .map_err(be)?;
            for &(cell, value) in &self.samples {
                backend.observe(b, cell, value).map_err(be)?;
            }
            for &cell in &fantasies {
                let mean = gp.mean(&self.grid.point(cell));
                backend.observe(b, cell, mean).map_err(be)?;
            }
            b
        };
        let ep = self.robots[r].episode.as_mut().expect("checked by plan");
        ep.set_belief(belief);
        let made = ep.plan_call_within(backend, time_budget_ms);
        ep.set_belief(shared);
        if belief != shared {
            backend.close_belief(belief);
        }
        let budget = self.scenario.steps;
        let plan = made?.ok_or(OnlineError::BudgetSpent(budget))?;
        check_plan(&plan)?;
        Ok(plan)
    }

    /// Robot `r`'s fantasies, in a fleet episode's order: the teammates executing an
    /// earlier call's commitment (robot order), then those that planned since their last
    /// sample (robot order).
    fn fantasies(&self, r: usize) -> Vec<CellId> {
        let mut committed: Vec<CellId> = Vec::new();
        let mut fresh: Vec<CellId> = Vec::new();
        for (j, t) in self.robots.iter().enumerate() {
            if j == r {
                continue;
            }
            match (&t.awaiting, &t.committed, &t.episode) {
                (Some(a), _, _) if a.index == 0 => fresh.extend(&a.cells),
                (Some(a), _, _) => committed.extend(&a.cells),
                (None, Some(c), Some(ep)) if c.next > 0 && c.next < c.plan.actions.len() => {
                    let mut at = ep.cell();
                    for &a in &c.plan.actions[c.next..] {
                        at = self.grid.transition(at, a);
                        committed.push(at);
                    }
                }
                _ => {}
            }
        }
        committed.extend(fresh);
        committed
    }
}

/// A backend's refusal, as the episode's error it is.
fn be(e: BackendError) -> OnlineError {
    OnlineError::Episode(EpisodeError::Backend(e))
}
