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
            blocked: None,
        };
        Self { grid }
    }

    /// Eq. 2 at workspace coordinates (x, y, t) ∈ [0, 30]³, with `libm`'s sin, cos and
    /// exp (the same bits on every CPU; glibc's pick FMA variants at run time).
    pub fn value(x: f64, y: f64, t: f64) -> f64 {
        let (xn, yn, tn) = (x / WORKSPACE, y / WORKSPACE, t / WORKSPACE);
        let phase = 2.0 * std::f64::consts::PI * 12.0 * tn;
        let gx = (5.0 * xn - 2.0 - 1.5 * libm::sin(phase)) / 0.7;
        let gy = (5.0 * yn - 2.0 - 1.5 * libm::cos(phase)) / 0.7;
        libm::exp(-gx * gx) * libm::exp(-gy * gy)
    }
}

/// Inputs and values of eq. 2 on a `points`³ grid spanning the workspace [0, 30]³ (the
/// reference procedure fits the GP on 10³ such points); `None` below 2 points per axis.
pub fn oracle_grid(points: usize) -> Option<(Vec<[f64; 3]>, Vec<f64>)> {
    if points < 2 {
        return None;
    }
    let axis: Vec<f64> = (0..points)
        .map(|i| WORKSPACE * i as f64 / (points - 1) as f64)
        .collect();
    let mut x = Vec::with_capacity(points.pow(3));
    let mut y = Vec::with_capacity(points.pow(3));
    for &t in &axis {
        for &py in &axis {
            for &px in &axis {
                x.push([px, py, t]);
                y.push(DynamicFunction::value(px, py, t));
            }
        }
    }
    Some((x, y))
}

/// The largest value over time of every (x, y) cell of an environment's grid, rows = y:
/// the track of a moving feature (the bump's circle, for the dynamic function).
pub fn max_over_time(env: &dyn Environment) -> Vec<Vec<f64>> {
    let g = env.grid();
    (0..g.dims[1])
        .map(|iy| {
            (0..g.dims[0])
                .map(|ix| {
                    (0..g.dims[2])
                        .map(|it| env.truth(g.cell([ix, iy, it])))
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .collect()
        })
        .collect()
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

    /// Eq. 2 is a product of an (x, t) and a (y, t) factor: 2 × 50 exponentials per time
    /// slice instead of 2 × 2,500, with [`Self::value`]'s arithmetic, so the values are
    /// bit for bit [`Environment::truth`]'s.
    fn truth_all(&self) -> Vec<f64> {
        let g = &self.grid;
        let [nx, ny, nt] = g.dims.map(|d| d as usize);
        let coord = |axis: usize, i: usize| g.origin[axis] + g.step[axis] * i as f64;
        let mut out = Vec::with_capacity(nx * ny * nt);
        let (mut ex, mut ey) = (vec![0.0; nx], vec![0.0; ny]);
        for it in 0..nt {
            let tn = coord(2, it) / WORKSPACE;
            let phase = 2.0 * std::f64::consts::PI * 12.0 * tn;
            let (s, c) = (libm::sin(phase), libm::cos(phase));
            for (ix, e) in ex.iter_mut().enumerate() {
                let gx = (5.0 * (coord(0, ix) / WORKSPACE) - 2.0 - 1.5 * s) / 0.7;
                *e = libm::exp(-gx * gx);
            }
            for (iy, e) in ey.iter_mut().enumerate() {
                let gy = (5.0 * (coord(1, iy) / WORKSPACE) - 2.0 - 1.5 * c) / 0.7;
                *e = libm::exp(-gy * gy);
            }
            for &y in &ey {
                out.extend(ex.iter().map(|&x| x * y));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Environment;

    #[test]
    fn dynamic_function_matches_eq2_by_hand() {
        // (15, 15, 0): normalised (0.5, 0.5, 0); sin 0 = 0, cos 0 = 1:
        // exp(-((2.5-2)/0.7)^2) * exp(-((2.5-2-1.5)/0.7)^2) = exp(-(0.25 + 1)/0.49).
        let v = DynamicFunction::value(15.0, 15.0, 0.0);
        assert!((v - (-(0.25 + 1.0) / 0.49f64).exp()).abs() < 1e-15);
        // t = 30/48 → 24π t_n = π/2... t_n = 1/48: sin = 1, cos = 0. At x_n = 0.7 (5x−2 = 1.5),
        // y_n = 0.4 (5y−2 = 0): the bump's centre, value 1.
        let v = DynamicFunction::value(21.0, 12.0, 30.0 / 48.0);
        assert!((v - 1.0).abs() < 1e-12, "{v}");
        // (0, 0, 0): (−2/0.7)^2 + (−3.5/0.7)^2 = 8.1633 + 25.
        let v = DynamicFunction::value(0.0, 0.0, 0.0);
        assert!((v - (-(4.0 + 12.25) / 0.49f64).exp()).abs() < 1e-20);
    }

    #[test]
    fn grid_and_start_as_reference_gives() {
        let env = DynamicFunction::new();
        let g = env.grid();
        assert_eq!(g.dims, [50, 50, 200]);
        assert_eq!(g.point(env.start()), [15.0, 15.0, 0.0]);
        let last = g.cell([49, 49, 199]);
        let p = g.point(last);
        assert!((p[0] - 29.4).abs() < 1e-12 && (p[2] - 29.85).abs() < 1e-12);
        assert_eq!(
            env.truth(env.start()),
            DynamicFunction::value(15.0, 15.0, 0.0)
        );
    }

    #[test]
    fn transitions_at_the_edges_become_stay() {
        let env = DynamicFunction::new();
        let g = env.grid();
        // Actions: 0 stay, 1 +x, 2 −x, 3 +y, 4 −y; each advances t by one.
        let corner = g.cell([0, 0, 5]);
        assert_eq!(g.coords(g.transition(corner, 2)), [0, 0, 6]);
        assert_eq!(g.coords(g.transition(corner, 4)), [0, 0, 6]);
        assert_eq!(g.coords(g.transition(corner, 1)), [1, 0, 6]);
        assert_eq!(g.coords(g.transition(corner, 3)), [0, 1, 6]);
        let far = g.cell([49, 49, 7]);
        assert_eq!(g.coords(g.transition(far, 1)), [49, 49, 8]);
        assert_eq!(g.coords(g.transition(far, 3)), [49, 49, 8]);
        assert_eq!(g.coords(g.transition(far, 2)), [48, 49, 8]);
        // Past the last time slice nothing can move: the cell is kept.
        let end = g.cell([10, 10, 199]);
        assert_eq!(g.transition(end, 1), end);
    }

    #[test]
    fn truth_all_equals_truth_bit_for_bit() {
        let env = DynamicFunction::new();
        let all = env.truth_all();
        assert_eq!(all.len(), 500_000);
        for (c, v) in all.iter().enumerate() {
            assert_eq!(v.to_bits(), env.truth(c as CellId).to_bits(), "cell {c}");
        }
    }

    #[test]
    fn the_oracle_grid_spans_the_workspace_with_eq_2_values() {
        assert!(oracle_grid(1).is_none());
        let (x, y) = oracle_grid(3).unwrap();
        assert_eq!(x.len(), 27);
        assert_eq!(x[0], [0.0, 0.0, 0.0]);
        assert_eq!(x[26], [30.0, 30.0, 30.0]);
        // x varies fastest, then y, then t.
        assert_eq!(x[1], [15.0, 0.0, 0.0]);
        assert_eq!(x[3], [0.0, 15.0, 0.0]);
        assert_eq!(x[9], [0.0, 0.0, 15.0]);
        // At t = 0 the bump is centred at x_n = 0.4, y_n = 0.7: (12, 21) in workspace
        // units, so (15, 15, 0) sees exp(-(0.5/0.7)^2) * exp(-(-1)^2/0.7^2).
        let want = (-(0.5f64 / 0.7).powi(2)).exp() * (-(1.0f64 / 0.7).powi(2)).exp();
        assert!((y[4] - want).abs() < 1e-15, "{} vs {want}", y[4]);
    }

    #[test]
    fn the_maximum_over_time_bounds_every_slice() {
        let env = DynamicFunction::new();
        let m = max_over_time(&env);
        assert_eq!((m.len(), m[0].len()), (50, 50));
        let g = env.grid();
        for &(ix, iy) in &[(0u32, 0u32), (20, 35), (49, 10)] {
            let best = (0..g.dims[2])
                .map(|t| env.truth(g.cell([ix, iy, t])))
                .fold(0.0, f64::max);
            assert_eq!(m[iy as usize][ix as usize], best);
        }
        // The bump's peak (1 at its centre) passes close to some cell.
        let top = m.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
        assert!(top > 0.9 && top <= 1.0, "{top}");
    }
}
