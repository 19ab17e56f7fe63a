//! Live planning: a [`Planner`] holds an episode's belief and commitment between calls, so
//! a robot (or a notebook) can ask "here is what I measured, where next?".
//!
//! It is the [`Episode`] state machine with the samples coming from the caller instead of
//! the environment's ground truth: [`Planner::plan`] runs a planning call (or hands out
//! the next action of a committed plan without replanning, as episodes do), and
//! [`Planner::observe`] conditions the belief on a measurement. Fed the environment's own
//! ground truth at the cells it plans, a `plan`/`observe` loop is `gpomcp run`'s episode
//! step for step (`tests/it/online.rs` checks it bit for bit).
//!
//! Rules of the live loop:
//! - The first observation is the start sample (step 0); planning before it is an error.
//! - A sample at the cell the last plan targeted executes that action. Any other sample
//!   (the robot went elsewhere, or measured again) is recorded without an action and
//!   cancels the rest of a committed plan: the next `plan` replans from where it was taken.
//! - Every sample after the first spends one step of the budget (`episode.steps`); once
//!   one step is left, `plan` and `observe` are errors until [`Planner::reset`] (an
//!   episode of `episode.steps` samples, as `gpomcp run` takes).
//! - `plan` called again before the targeted sample arrives returns the same plan.
//! - Positions snap to the nearest cell centre; a position more than half a cell outside
//!   the grid, a non-finite coordinate or value, a value beyond ±[`MAX_OBSERVED_VALUE`],
//!   a value that would make the belief at its cell non-finite, or a wrong number of
//!   coordinates is an error.
//! - An error changes nothing: everything that can refuse a sample is checked before the
//!   belief, the episode or the commitment changes (a bit-identical belief afterwards).
//! - No answer carries a non-finite number where a number is due: a belief or a plan
//!   whose numbers are not finite is an error instead (a plan's commitment tests may be
//!   NaN or +∞, "no test possible": that is their meaning, not an overflow).

use std::sync::Arc;

use crate::config::Config;
use crate::env::{CellId, Environment, Grid};
use crate::episode::{Episode, StepRecord};
// The answers' and errors' types live in their own file (the fleet planner uses them too).
use super::answers::Committed;
pub use super::answers::{check_plan, Observed, OnlineError, Plan};
use super::fleet::FleetPlanner;
use crate::gp::Gp;
use crate::limits::MAX_OBSERVED_VALUE;
use crate::rollout::cpu::CpuBackend;
use crate::rollout::RolloutBackend;
use crate::scenario::Scenario;

/// A live POMCP planner over a GP belief (see the module docs for its rules).
pub struct Planner {
    cfg: Config,
    scenario: Scenario,
    seed: u64,
    env: Arc<dyn Environment>,
    grid: Grid,
    backend: Box<dyn RolloutBackend + Send>,
    /// The real samples' GP, mirrored here to answer belief queries on any backend.
    gp: Gp,
    episode: Option<Episode>,
    committed: Option<Committed>,
    /// The plan handed out last and the index of its action, until its sample arrives.
    awaiting: Option<(Plan, usize)>,
    /// A fleet's robots (`[fleet] robots` > 1), which then hold the episodes instead.
    fleet: Option<FleetPlanner>,
}

impl Planner {
    /// A planner for `cfg` with rollout seed `seed` on a single-thread CPU backend (a
    /// planning call is one sequential search, so more threads or a GPU would not help it).
    pub fn new(cfg: &Config, seed: u64) -> Result<Self, OnlineError> {
        Self::with_backend(cfg, seed, Box::new(CpuBackend::new(1)))
    }

    /// A planner on a given backend.
    pub fn with_backend(
        cfg: &Config,
        seed: u64,
        backend: Box<dyn RolloutBackend + Send>,
    ) -> Result<Self, OnlineError> {
        let scenario = cfg.build()?;
        let env = scenario.env.clone();
        let fleet = scenario
            .fleet
            .is_fleet()
            .then(|| FleetPlanner::new(&scenario, seed));
        Ok(Self {
            fleet,
            grid: env.grid().clone(),
            gp: Gp::new(scenario.hyperparams)?,
            cfg: cfg.clone(),
            scenario,
            seed,
            env,
            backend,
            episode: None,
            committed: None,
            awaiting: None,
        })
    }

    /// Starts over with an empty belief (and a new rollout seed).
    pub fn reset(&mut self, seed: u64) -> Result<(), OnlineError> {
        if let Some(ep) = self.episode.take() {
            ep.finish(self.backend.as_mut());
        }
        self.gp = Gp::new(self.scenario.hyperparams)?;
        self.seed = seed;
        self.committed = None;
        self.awaiting = None;
        if let Some(f) = self.fleet.as_mut() {
            f.reset(seed, self.backend.as_mut());
        }
        Ok(())
    }

    /// Each robot's start cell (`[fleet] starts` or the default spread; a single robot's
    /// is [`Self::start_cell`]'s, or its named start).
    pub fn start_cells(&self) -> &[CellId] {
        &self.scenario.fleet.starts
    }

    /// Robots driven: `[fleet] robots` (1 for a single robot).
    pub fn robots(&self) -> u32 {
        self.scenario.fleet.robots
    }

    /// A request's `robot` checked: a fleet's requests name one of its robots; a single
    /// robot's may name robot 0 or none.
    fn robot_index(&self, robot: Option<u32>) -> Result<Option<usize>, OnlineError> {
        let n = self.robots();
        match (self.fleet.is_some(), robot) {
            (false, None | Some(0)) => Ok(None),
            (false, Some(r)) => Err(OnlineError::Robot(format!(
                "robot {r}: this planner drives one robot (robot 0); [fleet] robots = N plans for N"
            ))),
            (true, Some(r)) if r < n => Ok(Some(r as usize)),
            (true, Some(r)) => Err(OnlineError::Robot(format!(
                "robot {r}: the fleet has robots 0 to {}",
                n - 1
            ))),
            (true, None) => Err(OnlineError::Robot(format!(
                "this planner drives a fleet of {n} robots: name the `robot` (0 to {})",
                n - 1
            ))),
        }
    }

    /// The rollout seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The grid the planner moves on.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The environment's start cell (where a simulated robot begins).
    pub fn start_cell(&self) -> CellId {
        self.env.start()
    }

    /// The environment's ground truth at `cell` (for simulated robots and tests).
    pub fn truth(&self, cell: CellId) -> f64 {
        self.env.truth(cell)
    }

    /// Steps of budget left: samples still to take, plus one (`episode.steps` before the
    /// first sample); a fleet's most of any robot ([`Self::robot_budget`]).
    pub fn budget(&self) -> u32 {
        if let Some(f) = &self.fleet {
            return (0..self.robots() as usize)
                .map(|r| f.budget(r))
                .max()
                .unwrap_or(1);
        }
        self.episode
            .as_ref()
            .map_or(self.cfg.episode.steps, |e| e.budget())
    }

    /// Robot `robot`'s budget left ([`Self::budget`] for a single robot).
    pub fn robot_budget(&self, robot: Option<u32>) -> Result<u32, OnlineError> {
        Ok(match (self.robot_index(robot)?, &self.fleet) {
            (Some(r), Some(f)) => f.budget(r),
            _ => self.budget(),
        })
    }

    /// Records of every sample so far (the same rows as `steps.csv`; a fleet's in the
    /// order they arrived).
    pub fn records(&self) -> &[StepRecord] {
        if let Some(f) = &self.fleet {
            return f.records();
        }
        self.episode.as_ref().map_or(&[], |e| e.records())
    }

    /// The cell whose centre is nearest to `position` (2 coordinates on a 2-D grid, or
    /// 3), or an error when it is more than half a cell outside the grid.
    pub fn cell_at(&self, position: &[f64]) -> Result<CellId, OnlineError> {
        cell_at(&self.grid, position)
    }

    /// The cell at integer grid coordinates, checked.
    pub fn cell_of(&self, c: [u32; 3]) -> Result<CellId, OnlineError> {
        if (0..3).all(|d| c[d] < self.grid.dims[d]) {
            Ok(self.grid.cell(c))
        } else {
            Err(OnlineError::Cell {
                cell: c,
                dims: self.grid.dims,
            })
        }
    }

    /// The action to take now: the next action of a committed plan, or a new planning
    /// call from the last sample's cell.
    pub fn plan(&mut self) -> Result<Plan, OnlineError> {
        self.plan_within(None)
    }

    /// [`Self::plan`], a new planning call stopping at `time_budget_ms` milliseconds
    /// (between waves, after at least the allocation's floor, never beyond the allocation;
    /// `None`: `planner.time_budget_ms`, if set). A plan still being executed is handed
    /// out without a call, whatever the deadline.
    pub fn plan_within(&mut self, time_budget_ms: Option<f64>) -> Result<Plan, OnlineError> {
        self.plan_robot(None, time_budget_ms)
    }

    /// [`Self::plan_within`] for robot `robot` of a fleet (a fleet's teammates' latest
    /// plans are its fantasies, `fleet.rs`); `None` or 0 for a single robot.
    pub fn plan_robot(
        &mut self,
        robot: Option<u32>,
        time_budget_ms: Option<f64>,
    ) -> Result<Plan, OnlineError> {
        if let Some(ms) = time_budget_ms {
            crate::limits::time_budget_ms("time_budget_ms", ms)?;
        }
        if let Some(r) = self.robot_index(robot)? {
            let f = self.fleet.as_mut().expect("a robot index is a fleet's");
            return f.plan(r, &self.gp, time_budget_ms, self.backend.as_mut());
        }
        let Some(ep) = self.episode.as_mut() else {
            return Err(OnlineError::NoObservation);
        };
        if let Some((p, _)) = &self.awaiting {
            return Ok(p.clone());
        }
        let pending = self
            .committed
            .as_ref()
            .is_some_and(|c| c.next < c.plan.actions.len());
        if !pending {
            match ep.plan_call_within(self.backend.as_mut(), time_budget_ms)? {
                Some(plan) => {
                    // Checked before the plan is kept: a plan with an overflowed statistic
                    // is never handed out (and the next `plan` searches again).
                    check_plan(&plan)?;
                    self.committed = Some(Committed { plan, next: 0 });
                }
                None => return Err(OnlineError::BudgetSpent(self.cfg.episode.steps)),
            }
        }
        let c = self.committed.as_mut().expect("set above");
        let i = c.next;
        c.next += 1;
        let action = c.plan.actions[i];
        let target = self.grid.transition(ep.cell(), action);
        let plan = Plan::of_call(&self.grid, &c.plan, i, target, ep.records().len() as u32);
        self.awaiting = Some((plan.clone(), i));
        Ok(plan)
    }

    /// Conditions the belief on `value` measured at `position` (snapped to its cell).
    pub fn observe(&mut self, position: &[f64], value: f64) -> Result<Observed, OnlineError> {
        let cell = self.cell_at(position)?;
        self.observe_cell(cell, value)
    }

    /// [`Self::observe`] for robot `robot` of a fleet (`None` or 0 for a single robot).
    pub fn observe_robot(
        &mut self,
        robot: Option<u32>,
        position: &[f64],
        value: f64,
    ) -> Result<Observed, OnlineError> {
        let cell = self.cell_at(position)?;
        self.observe_robot_cell(robot, cell, value)
    }

    /// Conditions the belief on `value` measured at `cell`.
    ///
    /// Everything that can refuse the sample is checked first; an error leaves the belief,
    /// the samples and the commitment as they were.
    pub fn observe_cell(&mut self, cell: CellId, value: f64) -> Result<Observed, OnlineError> {
        self.observe_robot_cell(None, cell, value)
    }

    /// [`Self::observe_cell`] for robot `robot` of a fleet (`None` or 0 for a single
    /// robot): the same checks, the sample appended to the fleet's shared belief.
    pub fn observe_robot_cell(
        &mut self,
        robot: Option<u32>,
        cell: CellId,
        value: f64,
    ) -> Result<Observed, OnlineError> {
        let robot = self.robot_index(robot)?;
        if !value.is_finite() {
            return Err(OnlineError::NonFiniteValue(value));
        }
        if value.abs() > MAX_OBSERVED_VALUE {
            return Err(OnlineError::ValueOutOfRange {
                value,
                limit: MAX_OBSERVED_VALUE,
            });
        }
        if cell as usize >= self.grid.num_cells() {
            return Err(OnlineError::Cell {
                cell: self.grid.coords(cell),
                dims: self.grid.dims,
            });
        }
        let spent = match (robot, &self.fleet) {
            (Some(r), Some(f)) => f.budget(r) <= 1,
            _ => self.episode.as_ref().is_some_and(|ep| ep.budget() <= 1),
        };
        if spent {
            return Err(OnlineError::BudgetSpent(self.cfg.episode.steps));
        }
        let x = self.grid.point(cell);
        // The sample's new entry of β is its standardised innovation (value − μ(x)) / σ(x):
        // it and the posterior there must stay finite numbers (they can only overflow for
        // extreme GP scales: the bound above keeps them finite for sane ones).
        let (mean, var) = (self.gp.mean(&x), self.gp.predictive_var(&x));
        let innovation = (value - mean) / var.sqrt();
        if !(mean.is_finite() && var.is_finite() && innovation.is_finite()) {
            return Err(OnlineError::Unrepresentable {
                cell: self.grid.coords(cell),
                value,
                mean,
                std: var.sqrt(),
            });
        }
        // Whether this sample executes the plan handed out last (read, not taken: taken
        // only once the sample is in).
        let index = match (&self.awaiting, robot, &self.fleet) {
            (_, Some(r), Some(f)) => f.awaited(r, cell),
            (Some((p, i)), ..) if self.grid.cell(p.cell) == cell => Some(*i),
            _ => None,
        };
        // The mirror first (its push checks before it changes anything); should the
        // episode then refuse the sample, the mirror is rebuilt from the samples it held.
        self.gp.push(x, value)?;
        if let (Some(r), Some(f)) = (robot, self.fleet.as_mut()) {
            let rec = match f.take_sample(r, index, cell, value, self.backend.as_mut()) {
                Ok(rec) => rec,
                Err(e) => {
                    self.rebuild_mirror();
                    return Err(e);
                }
            };
            return Ok(Observed {
                cell: self.grid.coords(cell),
                position: self.grid.point(cell),
                step: rec.step,
                planned: index.is_some(),
                accumulated_reward: rec.accumulated_reward,
                budget: f.budget(r),
            });
        }
        if let Err(e) = self.take_sample(index, cell, value) {
            self.rebuild_mirror();
            return Err(e);
        }
        self.awaiting = None;
        if index.is_none() {
            self.committed = None;
        }
        let ep = self.episode.as_ref().expect("started above");
        let last = ep.records().last().expect("the start sample at least");
        Ok(Observed {
            cell: self.grid.coords(cell),
            position: self.grid.point(cell),
            step: last.step,
            planned: index.is_some(),
            accumulated_reward: last.accumulated_reward,
            budget: ep.budget(),
        })
    }

    /// Hands the sample to the episode (starting it with the first one).
    fn take_sample(
        &mut self,
        index: Option<usize>,
        cell: CellId,
        value: f64,
    ) -> Result<(), OnlineError> {
        match self.episode.as_mut() {
            None => {
                self.episode = Some(Episode::start_at(
                    &self.scenario,
                    self.seed,
                    self.backend.as_mut(),
                    cell,
                    None,
                    value,
                )?);
            }
            Some(ep) => {
                let planned = index.and_then(|i| self.committed.as_ref().map(|c| (&c.plan, i)));
                ep.take_sample(planned, cell, None, value, self.backend.as_mut())?;
            }
        }
        Ok(())
    }

    /// The mirror GP again from the episode's samples, in their order: the same pushes
    /// of the same numbers, so the same bits as before the refused sample.
    fn rebuild_mirror(&mut self) {
        let mut gp = Gp::new(self.scenario.hyperparams).expect("validated at construction");
        for r in self.records() {
            let x = self.grid.point(self.grid.cell([r.ix, r.iy, r.iz]));
            gp.push(x, r.value)
                .expect("these samples were pushed in this order before");
        }
        self.gp = gp;
    }

    /// The belief (posterior mean and predictive standard deviation, the σ of the reward)
    /// at each cell.
    pub fn belief_cells(&self, cells: &[CellId]) -> (Vec<f64>, Vec<f64>) {
        cells
            .iter()
            .map(|&c| {
                let x = self.grid.point(c);
                (self.gp.mean(&x), self.gp.predictive_var(&x).sqrt())
            })
            .unzip()
    }

    /// The belief at each position's cell; an error if a number of it is not finite.
    pub fn belief(&self, positions: &[Vec<f64>]) -> Result<(Vec<f64>, Vec<f64>), OnlineError> {
        let cells = positions
            .iter()
            .map(|p| self.cell_at(p))
            .collect::<Result<Vec<_>, _>>()?;
        let (mean, std) = self.belief_cells(&cells);
        for ((&c, &m), &s) in cells.iter().zip(&mean).zip(&std) {
            if !(m.is_finite() && s.is_finite()) {
                return Err(OnlineError::NonFiniteBelief {
                    cell: self.grid.coords(c),
                    mean: m,
                    std: s,
                });
            }
        }
        Ok((mean, std))
    }
}

/// The cell whose centre is nearest to `position`; see [`Planner::cell_at`].
pub fn cell_at(grid: &Grid, position: &[f64]) -> Result<CellId, OnlineError> {
    let bad = |message: String| OnlineError::Position {
        position: position.to_vec(),
        message,
    };
    let flat = grid.dims[2] == 1;
    let pos: [f64; 3] = match position {
        [x, y] if flat => [*x, *y, grid.origin[2]],
        [x, y, z] => [*x, *y, *z],
        _ => {
            return Err(bad(format!(
                "expected {} coordinates, got {}",
                if flat { "2 or 3" } else { "3" },
                position.len()
            )))
        }
    };
    let mut c = [0u32; 3];
    for d in 0..3 {
        if !pos[d].is_finite() {
            return Err(bad(format!("coordinate {d} is not finite")));
        }
        let u = (pos[d] - grid.origin[d]) / grid.step[d];
        let n = grid.dims[d] as f64;
        if !(-0.5..=n - 0.5).contains(&u) {
            let lo = grid.origin[d] - 0.5 * grid.step[d];
            let hi = grid.origin[d] + (n - 0.5) * grid.step[d];
            return Err(bad(format!(
                "coordinate {d} = {} is outside the workspace [{lo}, {hi}]",
                pos[d]
            )));
        }
        c[d] = (u.round().max(0.0) as u32).min(grid.dims[d] - 1);
    }
    Ok(grid.cell(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid {
            dims: [4, 3, 1],
            origin: [10.0, -2.0, 0.0],
            step: [2.0, 0.5, 1.0],
            actions: vec![[0, 0, 0], [1, 0, 0]],
            blocked: None,
        }
    }

    #[test]
    fn positions_snap_to_the_nearest_cell_centre() {
        let g = grid();
        // x: (12.9 − 10) / 2 = 1.45 → 1; y: (−1.2 + 2) / 0.5 = 1.6 → 2.
        assert_eq!(cell_at(&g, &[12.9, -1.2]).unwrap(), g.cell([1, 2, 0]));
        assert_eq!(cell_at(&g, &[13.1, -1.2, 0.3]).unwrap(), g.cell([2, 2, 0]));
        // Half a cell beyond the last centre is still the last cell.
        assert_eq!(cell_at(&g, &[17.0, -2.25]).unwrap(), g.cell([3, 0, 0]));
    }

    #[test]
    fn off_workspace_and_non_finite_positions_are_errors() {
        let g = grid();
        for p in [
            vec![17.01, -1.5],
            vec![8.99, -1.5],
            vec![10.0, -2.26],
            vec![10.0, -0.74],
            vec![f64::NAN, -1.5],
            vec![10.0, f64::INFINITY],
            vec![10.0, -1.5, 0.6],
            vec![10.0],
            vec![10.0, -1.5, 0.0, 0.0],
        ] {
            let e = cell_at(&g, &p).unwrap_err();
            assert!(matches!(e, OnlineError::Position { .. }), "{p:?}: {e}");
        }
    }

    #[test]
    fn the_rebuilt_mirror_is_the_same_bits() {
        // The rollback of a sample the episode refuses: the same pushes, the same bits.
        let cfg = Config::from_toml(
            "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 0.03\nlengthscale = 4.0\nnoise = 0.003\n[episode]\nsteps = 10\ntotal_simulations = 20\n",
            std::path::Path::new("<test>"),
        )
        .unwrap();
        let mut p = Planner::new(&cfg, 0).unwrap();
        for (c, v) in [([3, 4, 0], 0.3), ([3, 5, 1], -1.25), ([3, 4, 0], 1e-3)] {
            let cell = p.cell_of(c).unwrap();
            p.observe_cell(cell, v).unwrap();
        }
        let cells: Vec<CellId> = (0..500).map(|i| i * 997).collect();
        let bits = |p: &Planner| {
            let (m, s) = p.belief_cells(&cells);
            m.iter().chain(&s).map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        let before = bits(&p);
        p.rebuild_mirror();
        assert_eq!(bits(&p), before);
        assert_eq!(p.gp.len(), 3);
    }

    #[test]
    fn a_three_d_grid_needs_three_coordinates() {
        let mut g = grid();
        g.dims[2] = 5;
        let e = cell_at(&g, &[10.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("expected 3 coordinates, got 2"), "{e}");
    }
}
