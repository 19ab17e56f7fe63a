//! The paper's dynamic function (eq. 2): a Gaussian bump circling a fixed point twelve
//! times over the episode, sampled on a 50 × 50 × 200 grid over (x, y, t) ∈ [0, 30]³.

use super::{CellId, Environment, Grid};

/// Workspace edge length; eq. 2 is written on coordinates normalised by it.
const WORKSPACE: f64 = 30.0;

/// The dynamic-function environment.
#[derive(Debug, Clone)]
pub struct DynamicFunction {
    grid: Grid,
}

impl Default for DynamicFunction {
    fn default() -> Self {
        Self::new()
    }
}

impl DynamicFunction {
    /// The environment exactly as REFERENCE.md gives it: steps 0.6, 0.6, 0.15; five
    /// actions (stay, +x, −x, +y, −y), each also advancing t by one step.
    pub fn new() -> Self {
        let grid = Grid {
            dims: [50, 50, 200],
            origin: [0.0; 3],
            step: [0.6, 0.6, 0.15],
            actions: vec![[0, 0, 1], [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1]],
        };
        Self { grid }
    }

    /// Eq. 2 at workspace coordinates (x, y, t) ∈ [0, 30]³.
    pub fn value(x: f64, y: f64, t: f64) -> f64 {
        let (xn, yn, tn) = (x / WORKSPACE, y / WORKSPACE, t / WORKSPACE);
        let phase = 2.0 * std::f64::consts::PI * 12.0 * tn;
        let gx = (5.0 * xn - 2.0 - 1.5 * phase.sin()) / 0.7;
        let gy = (5.0 * yn - 2.0 - 1.5 * phase.cos()) / 0.7;
        (-gx * gx).exp() * (-gy * gy).exp()
    }
}

impl Environment for DynamicFunction {
    fn name(&self) -> &str {
        "dynamic"
    }

    fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Centre of the x-y plane at t = 0: (15, 15, 0).
    fn start(&self) -> CellId {
        self.grid.cell([25, 25, 0])
    }

    fn truth(&self, cell: CellId) -> f64 {
        let p = self.grid.point(cell);
        Self::value(p[0], p[1], p[2])
    }
}
