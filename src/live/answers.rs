//! What the live planners answer and how they fail: [`Plan`], [`Observed`],
//! [`OnlineError`] — shared by the one-robot [`super::planner::Planner`] and the fleet's
//! [`super::fleet`] (so neither file imports the other's types).

use serde::Serialize;

use crate::env::{CellId, Grid};
use crate::episode::{CallPlan, EpisodeError, RootArm};
use crate::gp::GpError;

/// Errors of the live planner. None of them changes the belief, the samples or the
/// commitment ([`OnlineError::NonFinitePlan`] spends the planning call that found it).
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    #[error("position {position:?}: {message}")]
    Position { position: Vec<f64>, message: String },
    #[error("cell {cell:?} is outside the grid of {dims:?} cells")]
    Cell { cell: [u32; 3], dims: [u32; 3] },
    #[error("observed value {0} is not finite")]
    NonFiniteValue(f64),
    #[error(
        "observed value {value:e} is beyond ±{limit:e}, the limit on a live observation's magnitude"
    )]
    ValueOutOfRange { value: f64, limit: f64 },
    /// The sample would make the belief non-finite (extreme values for the GP's scale).
    #[error(
        "observed value {value:e} at cell {cell:?} would make the belief there not a finite number (posterior mean {mean:e}, std {std:e} before it)"
    )]
    Unrepresentable {
        cell: [u32; 3],
        value: f64,
        mean: f64,
        std: f64,
    },
    #[error("the belief at cell {cell:?} is not a finite number (mean {mean}, std {std})")]
    NonFiniteBelief { cell: [u32; 3], mean: f64, std: f64 },
    /// A planning call's statistics overflowed; the call is spent, nothing is handed out.
    #[error("the planning call's {what} is not a finite number; no action is handed out")]
    NonFinitePlan { what: String },
    #[error("no observation yet: observe the robot's first sample before planning")]
    NoObservation,
    /// A request's `robot` that this planner has not (a fleet needs it on every request
    /// that concerns one robot; a single robot is robot 0).
    #[error("{0}")]
    Robot(String),
    #[error("the budget of {0} steps (episode.steps) is spent; reset to start a new episode")]
    BudgetSpent(u32),
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error("belief: {0}")]
    Gp(#[from] GpError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A request's argument out of its range (a deadline), named by its key.
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

/// The planner's answer: the action to take now and where it leads.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Plan {
    /// Index into the environment's action list.
    pub action: u32,
    /// The action's cell offset (x, y, third axis).
    pub offset: [i32; 3],
    /// Grid coordinates of the target cell.
    pub cell: [u32; 3],
    /// Workspace coordinates of the target cell's centre.
    pub position: [f64; 3],
    /// Steps of this plan still to execute, this one included (1 = replan next time).
    pub committed_steps: u32,
    /// Whether this call ran a search (false: the next action of a committed plan).
    pub replanned: bool,
    /// The planning call that chose the action (0-based).
    pub planning_call: u32,
    /// Simulations of that call.
    pub simulations: u32,
    /// Wall time of that call, seconds.
    pub planning_seconds: f64,
    /// The call's root arms in action order (visits, mean discounted return).
    pub root: Vec<RootArm>,
    /// The commitment statistic at each level the call tested.
    pub commit_tests: Vec<f64>,
    /// The step the target sample will be (the start sample is step 0).
    pub step: u32,
}

impl Plan {
    /// The answer for the `i`-th committed action of `p`, which leads to `target`, asked
    /// at step `step` (one robot's or a fleet robot's planner alike).
    pub(super) fn of_call(grid: &Grid, p: &CallPlan, i: usize, target: CellId, step: u32) -> Self {
        let action = p.actions[i];
        Plan {
            action: action as u32,
            offset: grid.actions[action],
            cell: grid.coords(target),
            position: grid.point(target),
            committed_steps: (p.actions.len() - i) as u32,
            replanned: i == 0,
            planning_call: p.call,
            simulations: p.simulations,
            planning_seconds: p.planning_seconds,
            root: p.root.clone(),
            commit_tests: p.tests.clone(),
            step,
        }
    }
}

/// What [`Planner::observe`] did with a sample.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Observed {
    /// The cell the sample was snapped to.
    pub cell: [u32; 3],
    /// That cell's centre.
    pub position: [f64; 3],
    /// The sample's step (0 = the start sample).
    pub step: u32,
    /// Whether it executed the last plan's action (false: an unplanned sample).
    pub planned: bool,
    /// Sum of all sample values so far.
    pub accumulated_reward: f64,
    /// Steps of budget left (1 = spent).
    pub budget: u32,
}

/// A committed plan being handed out action by action.
pub(crate) struct Committed {
    pub plan: CallPlan,
    /// Index of the next action to hand out.
    pub next: usize,
}

/// A planning call's numbers that must be finite: the root arms' mean returns and the
/// wall time. The commitment tests are exempt: NaN (no second arm to test against) and +∞
/// (UGapE's bound with an arm never pulled) are what those statistics say.
pub fn check_plan(plan: &CallPlan) -> Result<(), OnlineError> {
    if let Some(a) = plan.root.iter().find(|a| !a.mean.is_finite()) {
        return Err(OnlineError::NonFinitePlan {
            what: format!("mean return of action {} ({})", a.action, a.mean),
        });
    }
    if !plan.planning_seconds.is_finite() {
        return Err(OnlineError::NonFinitePlan {
            what: format!("wall time ({})", plan.planning_seconds),
        });
    }
    Ok(())
}
