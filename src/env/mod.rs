//! Environments: a grid state space, its actions, a start cell and a ground-truth field.
//!
//! Nothing here knows about POMCP; the planner and the rollout backends only read the
//! [`Grid`] (to move) and the episode reads [`Environment::truth`] (to sample).

pub mod dynamic;
pub mod field;
pub mod loaders;
pub mod obstacles;
pub mod synth;

/// Linear index of a grid cell: `ix + nx * (iy + ny * iz)`.
pub type CellId = u32;

/// A regular 3-D grid with a finite action set.
///
/// A 2-D environment uses `dims[2] == 1`; a time-varying one advances its time axis with
/// every action (the action offsets say so explicitly). It serialises as its four fields
/// (`dims`, `origin`, `step`, `actions`): what `serve`'s `info` and Python's
/// `Planner.grid` show, plus `blocked` (the sorted ids of the blocked cells) where the
/// environment has obstacles.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Grid {
    /// Number of cells along each axis.
    pub dims: [u32; 3],
    /// Coordinates (workspace units) of cell (0, 0, 0).
    pub origin: [f64; 3],
    /// Distance between neighbouring cells along each axis.
    pub step: [f64; 3],
    /// Cell offset of each action; action 0 must be "stay" (the fallback of off-grid moves).
    pub actions: Vec<[i32; 3]>,
    /// Cells the robot may not enter ([`obstacles`]); `None`: every cell is free.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "serialize_blocked"
    )]
    pub blocked: Option<std::sync::Arc<obstacles::CellMask>>,
}

// serde's `rc` feature would serialise any Arc; this is the one place that needs it.
fn serialize_blocked<S: serde::Serializer>(
    b: &Option<std::sync::Arc<obstacles::CellMask>>,
    s: S,
) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&b.as_deref(), s)
}

impl Grid {
    /// Number of actions K.
    pub fn num_actions(&self) -> usize {
        self.actions.len()
    }

    /// Number of cells.
    pub fn num_cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// The id of the cell at integer coordinates `c` (which must lie on the grid).
    pub fn cell(&self, c: [u32; 3]) -> CellId {
        debug_assert!((0..3).all(|i| c[i] < self.dims[i]));
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// Integer coordinates of `cell`.
    pub fn coords(&self, cell: CellId) -> [u32; 3] {
        let ix = cell % self.dims[0];
        let rest = cell / self.dims[0];
        [ix, rest % self.dims[1], rest / self.dims[1]]
    }

    /// Workspace coordinates of the centre of `cell` (the GP's input space).
    pub fn point(&self, cell: CellId) -> [f64; 3] {
        let c = self.coords(cell);
        std::array::from_fn(|i| self.origin[i] + self.step[i] * c[i] as f64)
    }

    /// Whether `cell` is blocked by an obstacle.
    #[inline]
    pub fn is_blocked(&self, cell: CellId) -> bool {
        self.blocked.as_ref().is_some_and(|m| m.contains(cell))
    }

    /// The cell at `off` from `c`, if it is on the grid, blocked or not.
    fn on_grid(&self, c: [u32; 3], off: [i32; 3]) -> Option<[u32; 3]> {
        let mut out = [0u32; 3];
        for i in 0..3 {
            let v = c[i] as i64 + off[i] as i64;
            if v < 0 || v >= self.dims[i] as i64 {
                return None;
            }
            out[i] = v as u32;
        }
        Some(out)
    }

    /// The cell at `off` from `c`, if it is on the grid and free.
    fn offset(&self, c: [u32; 3], off: [i32; 3]) -> Option<[u32; 3]> {
        let out = self.on_grid(c, off)?;
        match &self.blocked {
            Some(m) if m.contains(self.cell(out)) => None,
            _ => Some(out),
        }
    }

    /// The cell `action` aims at from `cell`, if it is on the grid, blocked or not.
    pub fn target(&self, cell: CellId, action: usize) -> Option<CellId> {
        self.on_grid(self.coords(cell), self.actions[action])
            .map(|c| self.cell(c))
    }

    /// The cell reached by taking `action` in `cell`.
    ///
    /// A move that would leave the grid, or enter a blocked cell, becomes "stay" (action
    /// 0), as in the paper. If even "stay" would leave the grid (the time axis past its
    /// last slice, which the planner never asks for because simulations end with the
    /// episode's budget) the robot keeps its cell, so the function is total.
    pub fn transition(&self, cell: CellId, action: usize) -> CellId {
        self.cell(self.transition_coords(self.coords(cell), action))
    }

    /// [`Self::transition`] on integer coordinates (a walk kept in coordinates needs no
    /// division per step to find them).
    pub fn transition_coords(&self, c: [u32; 3], action: usize) -> [u32; 3] {
        self.offset(c, self.actions[action])
            .or_else(|| self.offset(c, self.actions[0]))
            .unwrap_or(c)
    }
}

/// A sampling environment: where the robot can go and what it measures there.
pub trait Environment: Send + Sync {
    /// A short name for summaries.
    fn name(&self) -> &str;
    /// The state space and its actions.
    fn grid(&self) -> &Grid;
    /// The cell the robot starts in.
    fn start(&self) -> CellId;
    /// The ground-truth field value at `cell` (what a real sample measures).
    fn truth(&self, cell: CellId) -> f64;

    /// The ground truth of every cell, in cell-id order (what the map metrics compare
    /// against). Environments with a cheaper bulk form override it; the values must equal
    /// [`Environment::truth`]'s.
    fn truth_all(&self) -> Vec<f64> {
        (0..self.grid().num_cells() as CellId)
            .map(|c| self.truth(c))
            .collect()
    }
}
