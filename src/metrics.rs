//! How well a belief maps the field: errors of the GP posterior mean against the ground
//! truth over every free cell of the environment's grid (space–time cells for the
//! dynamic function; a blocked cell is land, where no map is wanted).
//!
//! Exact and batched: with α = K⁻¹(y − m) the mean at x is m + Σ_j α_j k(x, x_j), O(n)
//! per cell. The RBF kernel factorises over the axes of a regular grid,
//! k(x, x_j) = s · e_x(ix, j) · e_y(iy, j) · e_z(iz, j), so the exponentials are tabulated
//! once per axis ((nx + ny + nz) · n of them) and each cell costs one n-long dot product
//! in [`crate::gp::dot`]'s fixed summation order, so the figures are the same bits on
//! every machine — a BLAS-style GEMM picks its kernel (and so its rounding) by CPU
//! features. The x rows of a slice share their other operand, so they run as one
//! multi-operand call of the CPU backend's SIMD kernels
//! ([`crate::simd::dots`], the same bits as `gp::dot` at every level).

use rayon::prelude::*;

use crate::env::{CellId, Environment};

use crate::gp::{Gp, GpError, Hyperparams};
use crate::simd::{dots, Simd, Strided};

/// Errors of the posterior mean over every cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapErrors {
    /// Root mean squared error.
    pub rmse: f64,
    /// Mean absolute error.
    pub mae: f64,
    /// Cells compared.
    pub cells: usize,
}

/// The posterior given `samples` (cell, value), in order.
fn posterior(
    env: &dyn Environment,
    hyp: Hyperparams,
    samples: &[(CellId, f64)],
) -> Result<Gp, GpError> {
    let mut gp = Gp::new(hyp)?;
    for &(cell, value) in samples {
        gp.push(env.grid().point(cell), value)?;
    }
    Ok(gp)
}

/// [`MapErrors`] of the posterior mean after `samples`, over every free cell of `env`'s
/// grid.
pub fn map_errors(
    env: &dyn Environment,
    hyp: Hyperparams,
    samples: &[(CellId, f64)],
) -> Result<MapErrors, GpError> {
    let gp = posterior(env, hyp, samples)?;
    let alpha = gp.alpha();
    let n = alpha.len();
    let grid = env.grid();
    let [nx, ny, nz] = grid.dims.map(|d| d as usize);
    // table[axis][c * n + j] = exp(−(coord_c − x_j)² / (2 l²)) along that axis.
    let table = |axis: usize, len: usize| -> Vec<f64> {
        let f = -0.5 / (hyp.lengthscales[axis] * hyp.lengthscales[axis]);
        let mut t = Vec::with_capacity(len * n);
        for c in 0..len {
            let coord = grid.origin[axis] + grid.step[axis] * c as f64;
            t.extend(gp.inputs().iter().map(|x| {
                let d = coord - x[axis];
                crate::gp::kexp(f * d * d)
            }));
        }
        t
    };
    let (ty, tz) = (table(1, ny), table(2, nz));
    // The x factors, row ix = e_x(ix, ·): each cell's mean is the dot product of its row
    // with the slice's column w(iy, ·).
    let tx = table(0, nx);
    let weighted: Vec<f64> = alpha.iter().map(|a| a * hyp.outputscale).collect();
    let truth = env.truth_all();
    let simd = Simd::from_env_or_best();
    let x_rows = Strided {
        data: &tx,
        stride: n,
        count: nx,
    };
    // One (squared, absolute) error sum per time/depth slice, summed in slice order so the
    // result does not depend on how rayon splits the work.
    let per_slice: Vec<(f64, f64)> = (0..nz)
        .into_par_iter()
        .map(|iz| {
            let (mut sq, mut abs) = (0.0, 0.0);
            let mut w = vec![0.0; n];
            let mut row_dots = vec![0.0; nx];
            for iy in 0..ny {
                // w_j = s · α_j · e_y(iy, j) · e_z(iz, j)
                for (j, wj) in w.iter_mut().enumerate() {
                    *wj = weighted[j] * ty[iy * n + j] * tz[iz * n + j];
                }
                dots(simd, &w, &x_rows, &mut row_dots);
                for (ix, &row_dot) in row_dots.iter().enumerate() {
                    let cell = (iz * ny + iy) * nx + ix;
                    if grid.is_blocked(cell as CellId) {
                        continue;
                    }
                    let mean = hyp.mean + row_dot;
                    let e = mean - truth[cell];
                    sq += e * e;
                    abs += e.abs();
                }
            }
            (sq, abs)
        })
        .collect();
    let cells = nx * ny * nz - grid.blocked.as_ref().map_or(0, |m| m.count());
    let (sq, abs) = per_slice
        .iter()
        .fold((0.0, 0.0), |(a, b), &(s, t)| (a + s, b + t));
    Ok(MapErrors {
        rmse: (sq / cells as f64).sqrt(),
        mae: abs / cells as f64,
        cells,
    })
}

/// The highest ground-truth value at the sampled cells (−∞ for no samples). The truth,
/// not the sampled value: what an objective that hunts the maximum found, whatever the
/// sensor read.
pub fn max_found(env: &dyn Environment, samples: &[(CellId, f64)]) -> f64 {
    samples
        .iter()
        .map(|&(cell, _)| env.truth(cell))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The field's maximum over every free cell of the grid (regret's reference: a blocked
/// cell's value is never there to be found).
pub fn field_maximum(env: &dyn Environment) -> f64 {
    let grid = env.grid();
    env.truth_all()
        .iter()
        .enumerate()
        .filter(|&(c, _)| !grid.is_blocked(c as CellId))
        .map(|(_, &v)| v)
        .fold(f64::NEG_INFINITY, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Grid;

    struct Toy {
        grid: Grid,
    }

    impl Environment for Toy {
        fn name(&self) -> &str {
            "toy"
        }
        fn grid(&self) -> &Grid {
            &self.grid
        }
        fn start(&self) -> CellId {
            0
        }
        fn truth(&self, cell: CellId) -> f64 {
            let p = self.grid.point(cell);
            (0.7 * p[0]).sin() + 0.3 * p[1] - 0.2 * p[2] * p[2]
        }
    }

    #[test]
    fn map_errors_match_a_dense_reference() {
        let env = Toy {
            grid: Grid {
                dims: [7, 5, 4],
                origin: [-1.0, 0.5, 2.0],
                step: [0.8, 1.1, 0.6],
                actions: vec![[0, 0, 0]],
                blocked: None,
            },
        };
        let hyp = Hyperparams {
            mean: 0.3,
            outputscale: 1.7,
            lengthscales: [1.3, 2.1, 0.9],
            noise: 0.05,
        };
        // Samples at scattered cells, one repeated (the noise keeps K + s²I regular).
        let cells: Vec<CellId> = vec![0, 17, 33, 33, 60, 91, 102, 139, 5, 77];
        let samples: Vec<(CellId, f64)> = cells
            .iter()
            .map(|&c| (c, env.truth(c) + 0.01 * c as f64))
            .collect();
        let got = map_errors(&env, hyp, &samples).unwrap();
        // Dense reference: the mean by a fresh solve at every cell, errors summed plainly.
        let gp = posterior(&env, hyp, &samples).unwrap();
        let n = env.grid.num_cells();
        let errs: Vec<f64> = (0..n as CellId)
            .map(|c| gp.mean(&env.grid.point(c)) - env.truth(c))
            .collect();
        let rmse = (errs.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        let mae = errs.iter().map(|e| e.abs()).sum::<f64>() / n as f64;
        assert_eq!(got.cells, 140);
        assert!(
            (got.rmse - rmse).abs() < 1e-12 * rmse,
            "{} vs {rmse}",
            got.rmse
        );
        assert!((got.mae - mae).abs() < 1e-12 * mae, "{} vs {mae}", got.mae);
        // And the figure is not trivially zero: the map is wrong away from the samples.
        assert!(rmse > 0.1);
        // With no samples the mean is the prior constant everywhere.
        let prior = map_errors(&env, hyp, &[]).unwrap();
        let want = ((0..n as CellId)
            .map(|c| (0.3 - env.truth(c)).powi(2))
            .sum::<f64>()
            / n as f64)
            .sqrt();
        assert!((prior.rmse - want).abs() < 1e-12);
    }
}
