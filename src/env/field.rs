//! Static fields from survey data: a grid over the data's bounding box, 2-D (x, y; 5
//! actions) or 3-D (x, y, depth; 7 actions), with ground truth between scattered samples
//! from the mean of the k nearest samples (the published code, k = 10) or a GP's posterior
//! mean (the paper), and for a raster its own values ([`StaticField::from_gridded`]:
//! exact on the raster's cells, bilinear between them).
//!
//! Cells are `cell_size` apart (3 m, as in the paper) from the bounding box's minimum
//! corner, or a given number per axis spanning the box; the robot starts at the centre of
//! the x-y extent at the shallowest depth (z index 0) unless a start cell is given. Every cell of the box is reachable; the ground truth of a cell far from
//! any sample is what the interpolation gives there (kNN: its nearest samples' mean; GP:
//! a value falling back to the prior mean; raster: its nearest data's).

use super::loaders::{Gridded, Samples};
use super::{CellId, Environment, Grid};
use crate::gp::{Gp, GpError, Hyperparams};

/// The GP ground truth fits on at most this many samples (an evenly strided subset):
/// its cost is O(n²) per sample added.
pub const MAX_GP_SAMPLES: usize = 1500;

/// How the field is interpolated between samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interpolation {
    /// Mean of the `k` nearest samples (Euclidean, workspace units).
    Knn { k: usize },
    /// Posterior mean of a GP with these hyperparameters.
    Gp(Hyperparams),
}

/// How the grid's cells are laid out over the data's bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GridSize {
    /// Cells this far apart (metres), from the minimum corner.
    CellSize(f64),
    /// This many cells per axis (x, y, depth), spanning the box exactly.
    Counts([u32; 3]),
}

/// Errors of building a field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FieldError {
    #[error("cell size must be finite and > 0, got {0}")]
    CellSize(f64),
    #[error("k must be >= 1")]
    ZeroK,
    #[error("cell counts {0:?}: need >= 1 per axis, and >= 2 on an axis the data spans")]
    Counts([u32; 3]),
    #[error("start cell {start:?} is outside the grid of {dims:?} cells")]
    Start { start: [u32; 3], dims: [u32; 3] },
    #[error("the grid would have {0} cells (more than 2^24); use a larger cell size")]
    TooLarge(u64),
    #[error("time_step must be finite, > 0 and at most the frames' time span, got {0}")]
    TimeStep(f64),
    #[error("the raster has no cell with data")]
    NoData,
    #[error("GP ground truth: {0}")]
    Gp(#[from] GpError),
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

/// A static field on a grid.
#[derive(Debug, Clone)]
pub struct StaticField {
    name: String,
    grid: Grid,
    start: CellId,
    truth: Vec<f64>,
}

impl StaticField {
    /// Builds the grid over `samples`' bounding box and interpolates the ground truth.
    pub fn new(
        name: &str,
        samples: &Samples,
        size: GridSize,
        start: Option<[u32; 3]>,
        how: Interpolation,
    ) -> Result<Self, FieldError> {
        Self::with_truth_limit(
            name,
            samples,
            size,
            start,
            how,
            crate::limits::MAX_TRUTH_COST,
        )
    }

    /// As [`StaticField::new`], refusing (before any interpolation) a ground truth whose
    /// cost exceeds `max_truth_cost` ([`crate::limits::truth_cost`]).
    pub fn with_truth_limit(
        name: &str,
        samples: &Samples,
        size: GridSize,
        start: Option<[u32; 3]>,
        how: Interpolation,
        max_truth_cost: f64,
    ) -> Result<Self, FieldError> {
        let (lo, hi) = samples.bounds();
        let (grid, start) = layout(lo, hi, samples.three_d, size, start, false)?;
        let cells = grid.num_cells() as u64;
        // Cells are independent, so the ground truth is computed in parallel: each cell's
        // value is the same arithmetic as one after another (bit for bit), only sooner.
        use rayon::prelude::*;
        let truth = match how {
            Interpolation::Knn { k } => {
                if k == 0 {
                    return Err(FieldError::ZeroK);
                }
                crate::limits::truth_cost(cells, samples.len() as u64, false, max_truth_cost)?;
                (0..grid.num_cells() as u32)
                    .into_par_iter()
                    .map(|c| knn_mean(samples, &grid.point(c), k))
                    .collect()
            }
            Interpolation::Gp(h) => {
                let stride = samples.len().div_ceil(MAX_GP_SAMPLES).max(1);
                let used = samples.len().div_ceil(stride) as u64;
                crate::limits::truth_cost(cells, used, true, max_truth_cost)?;
                let mut gp = Gp::new(h)?;
                for i in (0..samples.len()).step_by(stride) {
                    gp.push(samples.points[i], samples.values[i])?;
                }
                let points: Vec<[f64; 3]> = (0..grid.num_cells() as u32)
                    .map(|c| grid.point(c))
                    .collect();
                let simd = crate::simd::Simd::from_env_or_best();
                points
                    .par_chunks(MEAN_BLOCK)
                    .flat_map_iter(|block| gp_means(&gp, block, simd))
                    .collect()
            }
        };
        Ok(Self {
            name: name.to_string(),
            grid,
            start,
            truth,
        })
    }
}

impl StaticField {
    /// A time-varying field from frames (like the paper's eq. 2): the grid is the frames'
    /// cells over (x, y, t), t advancing by `time_step` (the data's time units) with every
    /// action; between frames the value is interpolated linearly in time. The robot starts
    /// at `start` = [ix, iy] (default: the x-y centre) at t = 0. The ground truth is
    /// precomputed per cell, so the field is a [`StaticField`] over a space-time grid.
    pub fn time_varying(
        name: &str,
        frames: &super::loaders::Frames,
        time_step: f64,
        start: Option<[u32; 3]>,
    ) -> Result<Self, FieldError> {
        if !(time_step.is_finite() && time_step > 0.0) {
            return Err(FieldError::TimeStep(time_step));
        }
        let span = frames.span();
        // The last slice is the last frame's time (a rounding hair over it still counts).
        let slices = (span / time_step * (1.0 + 1e-12)).floor() + 1.0;
        let cells = frames.nx as f64 * frames.ny as f64 * slices;
        if cells > (1u64 << 24) as f64 {
            return Err(FieldError::TooLarge(cells as u64));
        }
        if slices < 2.0 {
            return Err(FieldError::TimeStep(time_step));
        }
        let dims = [frames.nx as u32, frames.ny as u32, slices as u32];
        let grid = Grid {
            dims,
            origin: [0.0; 3],
            step: [frames.cell, frames.cell, time_step],
            actions: vec![[0, 0, 1], [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1]],
            blocked: None,
        };
        let start = match start {
            None => grid.cell([dims[0] / 2, dims[1] / 2, 0]),
            Some(c) if c[0] < dims[0] && c[1] < dims[1] && c[2] == 0 => grid.cell(c),
            Some(c) => return Err(FieldError::Start { start: c, dims }),
        };
        let truth = (0..grid.num_cells() as u32)
            .map(|c| {
                let [ix, iy, it] = grid.coords(c);
                frame_value(frames, iy as usize, ix as usize, it as f64 * time_step)
            })
            .collect();
        Ok(Self {
            name: name.to_string(),
            grid,
            start,
            truth,
        })
    }
}

/// The grid over the bounding box `lo`..`hi` of a field's data (2-D or, `three_d`, with
/// depth) and its start cell: [`StaticField::new`]'s layout, shared by every interpolation.
/// With `snap` (a raster's cells), an extent a rounding short of a whole number of cells
/// (within [`COINCIDENCE`] of a cell) still gets its last cell: 0.3 + 4 × 0.1 − 0.3 is
/// 3.9999999999999996 cells of 0.1, and the raster's last column must not be dropped.
fn layout(
    lo: [f64; 3],
    hi: [f64; 3],
    three_d: bool,
    size: GridSize,
    start: Option<[u32; 3]>,
    snap: bool,
) -> Result<(Grid, CellId), FieldError> {
    let axes = if three_d { 3 } else { 2 };
    let mut dims = [1u32; 3];
    let mut step = [1.0f64; 3];
    match size {
        GridSize::CellSize(cell) => {
            if !(cell.is_finite() && cell > 0.0) {
                return Err(FieldError::CellSize(cell));
            }
            for d in 0..axes {
                // In f64 and checked: a tiny cell or a far sample must not wrap.
                let extent = match snap {
                    true => hi[d] - lo[d] + cell * COINCIDENCE,
                    false => hi[d] - lo[d],
                };
                dims[d] = crate::limits::cells_along("environment.cell_size", extent, cell)?;
                step[d] = cell;
            }
        }
        GridSize::Counts(counts) => {
            for d in 0..axes {
                let extent = hi[d] - lo[d];
                // An axis with extent needs two cells to span it; one without, one.
                if counts[d] == 0 || (extent > 0.0 && counts[d] < 2) {
                    return Err(FieldError::Counts(counts));
                }
                dims[d] = counts[d];
                step[d] = if counts[d] > 1 {
                    extent / (counts[d] - 1) as f64
                } else {
                    1.0
                };
            }
        }
    }
    let cells: u64 = dims.iter().map(|&d| d as u64).product();
    if cells > 1 << 24 {
        return Err(FieldError::TooLarge(cells));
    }
    let mut actions = vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]];
    if three_d {
        actions.extend([[0, 0, 1], [0, 0, -1]]);
    }
    let grid = Grid {
        dims,
        origin: [lo[0], lo[1], if three_d { lo[2] } else { 0.0 }],
        step,
        actions,
        blocked: None,
    };
    let start = match start {
        None => grid.cell([dims[0] / 2, dims[1] / 2, 0]),
        Some(c) if (0..3).all(|d| c[d] < dims[d]) => grid.cell(c),
        Some(c) => return Err(FieldError::Start { start: c, dims }),
    };
    Ok((grid, start))
}

/// A planning cell whose centre is within this fraction of the spacing of the raster cells
/// around it, on every axis, coincides with a raster cell and takes its value exactly.
pub const COINCIDENCE: f64 = 1e-6;

/// When a no-data cell is filled, the data cells within this relative distance of the
/// nearest one are tied with it (the four neighbours of a cell in a 0.1 m raster are not
/// all exactly 0.1 m away in floating point).
const TIE: f64 = 1e-9;

impl StaticField {
    /// A field whose ground truth is a raster's own values (`interpolation = "raster"`):
    /// the grid is laid out as [`StaticField::new`] lays it over the cells with data. A
    /// planning cell that coincides with a raster cell (its centre within [`COINCIDENCE`]
    /// of the raster spacing on every axis) takes that cell's value bit for bit; one
    /// between raster cells, the bilinear interpolation of the four around it (trilinear
    /// with depth: eight). A no-data cell is first given the mean of the data cells
    /// nearest to it (Euclidean, in the data's units; ties averaged), then interpolated
    /// like any other. Refused when that filling's cost (no-data cells × data cells)
    /// exceeds `max_truth_cost`.
    pub fn from_gridded(
        name: &str,
        data: &Gridded,
        size: GridSize,
        start: Option<[u32; 3]>,
        max_truth_cost: f64,
    ) -> Result<Self, FieldError> {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for c in (0..data.values.len()).filter(|&c| !data.values[c].is_nan()) {
            let p = data.point(c);
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        if lo[0] > hi[0] {
            return Err(FieldError::NoData);
        }
        let (grid, start) = layout(lo, hi, data.three_d, size, start, true)?;
        let filled = fill_no_data(data, max_truth_cost)?;
        // A cell's bracket on one axis depends on its index on that axis only. The
        // positions are `Grid::point`'s arithmetic, so the same bits.
        let brackets: [Vec<Bracket>; 3] = std::array::from_fn(|d| {
            (0..grid.dims[d])
                .map(|i| bracket(&data.axes[d], grid.origin[d] + grid.step[d] * i as f64))
                .collect()
        });
        let [nx, ny, _] = data.dims();
        let truth = (0..grid.num_cells() as u32)
            .map(|c| {
                let [ix, iy, iz] = grid.coords(c).map(|i| i as usize);
                lerp(brackets[2][iz], |k| {
                    lerp(brackets[1][iy], |i| {
                        lerp(brackets[0][ix], |j| filled[(k * ny + i) * nx + j])
                    })
                })
            })
            .collect();
        Ok(Self {
            name: name.to_string(),
            grid,
            start,
            truth,
        })
    }
}

/// Where a position falls along one raster axis: between cells `lo` and `hi` at weight
/// `w` from `lo`, or on one cell (`lo == hi`).
#[derive(Debug, Clone, Copy)]
struct Bracket {
    lo: usize,
    hi: usize,
    w: f64,
}

/// The [`Bracket`] of position `p` on the strictly increasing cell centres `c`: the two
/// cells around it (the end cells for a position past either end), or the one it
/// coincides with (within [`COINCIDENCE`] of the spacing).
fn bracket(c: &[f64], p: f64) -> Bracket {
    let n = c.len();
    if n == 1 {
        return Bracket {
            lo: 0,
            hi: 0,
            w: 0.0,
        };
    }
    let a = c.partition_point(|&x| x <= p).clamp(1, n - 1) - 1;
    let w = ((p - c[a]) / (c[a + 1] - c[a])).clamp(0.0, 1.0);
    if w <= COINCIDENCE {
        Bracket {
            lo: a,
            hi: a,
            w: 0.0,
        }
    } else if w >= 1.0 - COINCIDENCE {
        Bracket {
            lo: a + 1,
            hi: a + 1,
            w: 0.0,
        }
    } else {
        Bracket {
            lo: a,
            hi: a + 1,
            w,
        }
    }
}

/// Linear interpolation of `f` over a [`Bracket`]: `f(lo)` itself on a coinciding cell
/// (no arithmetic, so the raster's bits, −0.0 included), else (1 − w)·f(lo) + w·f(hi).
fn lerp(b: Bracket, f: impl Fn(usize) -> f64) -> f64 {
    if b.lo == b.hi {
        f(b.lo)
    } else {
        (1.0 - b.w) * f(b.lo) + b.w * f(b.hi)
    }
}

/// `data`'s values with every no-data (NaN) cell given the mean of the data cells nearest
/// to it (Euclidean distance between cell centres; every cell within [`TIE`] of the
/// nearest distance averaged, in storage order). Its cost, no-data cells × data cells, is
/// checked against `max_truth_cost` first.
fn fill_no_data(data: &Gridded, max_truth_cost: f64) -> Result<Vec<f64>, FieldError> {
    let holes: Vec<usize> = (0..data.values.len())
        .filter(|&c| data.values[c].is_nan())
        .collect();
    if holes.is_empty() {
        return Ok(data.values.clone());
    }
    let known: Vec<([f64; 3], f64)> = (0..data.values.len())
        .filter(|&c| !data.values[c].is_nan())
        .map(|c| (data.point(c), data.values[c]))
        .collect();
    let cost = holes.len() as f64 * known.len() as f64;
    if cost > max_truth_cost {
        return Err(FieldError::Limit(crate::limits::LimitError::new(
            "environment",
            format!(
                "filling the raster's no-data cells costs no-data cells × data cells = {} × {} = {cost:.3e}, over the limit of {max_truth_cost:.3e}; crop or downsample the raster, or set limits.max_truth_cost to raise it",
                holes.len(),
                known.len()
            ),
        )));
    }
    use rayon::prelude::*;
    let fills: Vec<f64> = holes
        .par_iter()
        .map(|&c| {
            let p = data.point(c);
            let d2 = |q: &[f64; 3]| (0..3).map(|i| (q[i] - p[i]).powi(2)).sum::<f64>();
            let nearest = known
                .iter()
                .map(|(q, _)| d2(q))
                .fold(f64::INFINITY, f64::min);
            let (sum, n) = known
                .iter()
                .filter(|(q, _)| d2(q) <= nearest * (1.0 + TIE))
                .fold((0.0, 0usize), |(s, n), (_, v)| (s + v, n + 1));
            sum / n as f64
        })
        .collect();
    let mut out = data.values.clone();
    for (&c, v) in holes.iter().zip(fills) {
        out[c] = v;
    }
    Ok(out)
}

/// Cells whose posterior means [`gp_means`] computes together.
const MEAN_BLOCK: usize = 32;

/// [`Gp::mean`] at every point of `points`, bit for bit, computed together: the forward
/// substitution v = L⁻¹ k(X, x) of all the points shares row i of L at its i-th step, so
/// the points' dot products with it run as one multi-operand kernel ([`crate::simd::dots`])
/// instead of one latency-bound `gp::dot` after another (the ground truth of a GP-
/// interpolated field was 87 % of a lake episode). Every entry is the arithmetic of
/// [`Gp::extend_v`] and the mean that of [`Gp::mean`] (`dot(v, β)` = `dot(β, v)`: the
/// same products summed in the same order).
fn gp_means(gp: &Gp, points: &[[f64; 3]], simd: crate::simd::Simd) -> Vec<f64> {
    let n = gp.len();
    let m = points.len();
    let kernel = gp.kernel();
    // v of point k is vs[k * n .. k * n + n], filled row by row.
    let mut vs = vec![0.0; m * n];
    let mut row = vec![0.0; m];
    for i in 0..n {
        let li = gp.factor_row(i);
        let ops = crate::simd::Strided {
            data: &vs,
            stride: n,
            count: m,
        };
        crate::simd::dots(simd, &li[..i], &ops, &mut row);
        let xi = &gp.inputs()[i];
        for (k, (p, &d)) in points.iter().zip(&row).enumerate() {
            vs[k * n + i] = (kernel.eval(xi, p) - d) / li[i];
        }
    }
    let ops = crate::simd::Strided {
        data: &vs,
        stride: n,
        count: m,
    };
    crate::simd::dots(simd, gp.beta(), &ops, &mut row);
    row.iter().map(|&vb| gp.hyperparams().mean + vb).collect()
}

/// The value of cell (i, j) at time `t`: linear in time between the frames around it.
pub fn frame_value(frames: &super::loaders::Frames, i: usize, j: usize, t: f64) -> f64 {
    if let Some(ts) = &frames.times {
        // Uneven frames: the two frames around t, found by bisection.
        let f1 = ts.partition_point(|&x| x <= t);
        if f1 == 0 {
            return frames.at(0, i, j);
        }
        if f1 >= frames.nt {
            return frames.at(frames.nt - 1, i, j);
        }
        let f0 = f1 - 1;
        let w = (t - ts[f0]) / (ts[f1] - ts[f0]);
        return (1.0 - w) * frames.at(f0, i, j) + w * frames.at(f1, i, j);
    }
    let u = (t / frames.interval).max(0.0);
    let f0 = (u.floor() as usize).min(frames.nt - 1);
    if f0 + 1 >= frames.nt {
        return frames.at(frames.nt - 1, i, j);
    }
    let w = u - f0 as f64;
    (1.0 - w) * frames.at(f0, i, j) + w * frames.at(f0 + 1, i, j)
}

/// Mean value of the `k` samples nearest to `p` (all of them if fewer).
pub fn knn_mean(samples: &Samples, p: &[f64; 3], k: usize) -> f64 {
    let mut d: Vec<(f64, f64)> = samples
        .points
        .iter()
        .zip(&samples.values)
        .map(|(q, &v)| ((0..3).map(|i| (q[i] - p[i]).powi(2)).sum::<f64>(), v))
        .collect();
    let k = k.min(d.len());
    d.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    d[..k].iter().map(|x| x.1).sum::<f64>() / k as f64
}

impl Environment for StaticField {
    fn name(&self) -> &str {
        &self.name
    }
    fn grid(&self) -> &Grid {
        &self.grid
    }
    fn start(&self) -> CellId {
        self.start
    }
    fn truth(&self, cell: CellId) -> f64 {
        self.truth[cell as usize]
    }
}

#[cfg(test)]
mod mean_tests {
    use super::gp_means;
    use crate::gp::{Gp, Hyperparams};
    use crate::simd::Simd;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    /// The blocked means are `Gp::mean`'s bits, at every instruction-set level, for sample
    /// counts around the kernels' 8-lane body and blocks of 1, 5, 8 and 40 points.
    #[test]
    fn blocked_means_are_gp_mean_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(7);
        for n in [1usize, 7, 8, 9, 23, 64] {
            let mut gp = Gp::new(Hyperparams {
                mean: 0.4,
                outputscale: 1.3,
                lengthscales: [2.0, 1.5, 3.0],
                noise: 0.01,
            })
            .unwrap();
            for _ in 0..n {
                let x = [
                    rng.gen_range(0.0..10.0),
                    rng.gen_range(0.0..10.0),
                    rng.gen_range(0.0..2.0),
                ];
                gp.push(x, rng.gen_range(-1.0..1.0)).unwrap();
            }
            let points: Vec<[f64; 3]> = (0..40)
                .map(|_| {
                    [
                        rng.gen_range(-1.0..11.0),
                        rng.gen_range(-1.0..11.0),
                        rng.gen_range(0.0..2.0),
                    ]
                })
                .collect();
            let want: Vec<u64> = points.iter().map(|p| gp.mean(p).to_bits()).collect();
            for simd in Simd::available() {
                for block in [1, 5, 8, 40] {
                    let got: Vec<u64> = points
                        .chunks(block)
                        .flat_map(|b| gp_means(&gp, b, simd))
                        .map(f64::to_bits)
                        .collect();
                    assert_eq!(got, want, "n = {n}, {simd:?}, block {block}");
                }
            }
        }
    }
}
