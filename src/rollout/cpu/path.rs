//! One simulation's fantasy variances, all steps at once: the arithmetic of
//! [`crate::gp::fantasy::PathConditioner`] (see there for the math), scheduled for the CPU.
//!
//! `PathConditioner::push` solves w = M⁻¹ c_j step after step; each entry waits for the
//! previous one (a dot product, a subtraction and a division: ~30 cycles of latency), so a
//! 24-step path is ~276 such waits in a row. The same entries can be computed column by
//! column: once row a of M is known (its w and pivot), entry a of every later step's w
//! needs only rows ≤ a, so the entries of one column are independent of each other and
//! run as one multi-operand kernel call sharing row a. Each entry is still the same dot
//! product of the same operands, the same subtraction and division: the same bits. The
//! entries of one column are the lanes of one SIMD register ([`solve_column`]).

use crate::gp::dot;
use crate::simd::{solve_column, Simd};

/// Lanes past the last step that a column's registers may cover (the widest register).
const PAD: usize = 8;

/// The path's posterior covariances and the solve's scratch, reused across simulations.
///
/// Both matrices are stored with row stride `d + PAD`, transposed so that one row holds
/// entry i of every later step (the lanes of [`solve_column`]). Entries that are never
/// written — the pads, the lower triangle of `kn` — stay zero; the pad lanes a register
/// computes then come out ±0, so nothing but zeros ever lands there. The buffers are
/// zeroed only when the path length changes, not per simulation (zeroing them each time
/// was 8 % of an episode).
#[derive(Debug, Default)]
pub struct PathSolver {
    d: usize,
    stride: usize,
    /// kn(x_a, x_j) at `kn[a * stride + j]` for a < j.
    kn: Vec<f64>,
    /// Entry i of step j's w = M⁻¹ c_j at `wt[i * stride + j]` (i < j).
    wt: Vec<f64>,
    /// Row a of M (w of step a), gathered from column a of `wt`.
    row: Vec<f64>,
}

impl PathSolver {
    /// Starts a path of `d` steps: returns the buffer for its covariances, `kn(x_a, x_j)`
    /// to be written at `[a * stride + j]` for every a < j < d, and the stride. Every such
    /// entry must be written before [`Self::solve`]; no other entry may be.
    pub fn begin(&mut self, d: usize) -> (&mut [f64], usize) {
        let stride = d + PAD;
        if d != self.d || self.kn.len() != d * stride {
            self.d = d;
            self.stride = stride;
            self.kn.clear();
            self.kn.resize(d * stride, 0.0);
            self.wt.clear();
            self.wt.resize(d * stride, 0.0);
        }
        (&mut self.kn, stride)
    }

    /// The clamped latent variance of every step of the path [`Self::begin`] started,
    /// conditioned on the real data and the earlier steps: exactly what `d` calls of
    /// `PathConditioner::push(&kn[..j], kn_self[j], noise)` return, where kn is what the
    /// caller wrote and `kn_self[j]` = kn(x_j, x_j).
    pub fn solve(&mut self, simd: Simd, kn_self: &[f64], noise: f64, var: &mut Vec<f64>) {
        let (d, stride) = (self.d, self.stride);
        assert!(kn_self.len() >= d, "one kn_self per step");
        var.clear();
        for (a, &kn_aa) in kn_self[..d].iter().enumerate() {
            self.row.clear();
            self.row.extend((0..a).map(|i| self.wt[i * stride + a]));
            // Step a's variance and M's pivot, as `push` computes them after its solve.
            let var_a = (kn_aa - dot(&self.row, &self.row)).max(0.0);
            // var ≥ 0 and noise > 0, so the pivot is at least sqrt(noise).
            let pivot = (var_a + noise).sqrt();
            var.push(var_a);
            // Entry a of every later step's w: (c_j[a] − M[a][..a] · w_j[..a]) / M[a][a].
            let (rows, rest) = self.wt.split_at_mut(a * stride);
            solve_column(
                simd,
                &self.row,
                rows,
                stride,
                &self.kn[a * stride..(a + 1) * stride],
                pivot,
                &mut rest[..stride],
                (a + 1, d),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::fantasy::PathConditioner;
    use rand::{Rng, SeedableRng};

    #[test]
    fn column_order_equals_the_step_by_step_conditioner_bit_for_bit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut solver = PathSolver::default();
        // Growing, shrinking and repeated path lengths: a solver reused across simulations
        // must not see an earlier path's entries.
        for d in (0..=30).chain([30, 3, 17, 17, 1, 24, 9]) {
            // A posterior covariance of d points: kn = B Bᵀ for a random B (positive
            // semi-definite, with near-dependent rows when d is large), small noise.
            let b: Vec<f64> = (0..d * 6).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let kn_full =
                |x: usize, y: usize| dot(&b[x * 6..x * 6 + 6], &b[y * 6..y * 6 + 6]) * 0.03;
            let kn = |a: usize, j: usize| kn_full(a, j);
            let kn_self: Vec<f64> = (0..d).map(|j| kn_full(j, j)).collect();
            let noise = 1e-3;
            let mut reference = PathConditioner::new();
            let want: Vec<u64> = (0..d)
                .map(|j| {
                    let prev: Vec<f64> = (0..j).map(|a| kn(a, j)).collect();
                    reference.push(&prev, kn_self[j], noise).to_bits()
                })
                .collect();
            for simd in Simd::available() {
                let mut var = Vec::new();
                let (buf, stride) = solver.begin(d);
                for a in 0..d {
                    for j in a + 1..d {
                        buf[a * stride + j] = kn(a, j);
                    }
                }
                solver.solve(simd, &kn_self, noise, &mut var);
                let got: Vec<u64> = var.iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, want, "d = {d}, level {}", simd.level());
                // The pad lanes the registers computed stayed zero.
                for i in 0..d {
                    for j in d..solver.stride {
                        assert_eq!(solver.wt[i * solver.stride + j], 0.0, "wt pad ({i}, {j})");
                        assert_eq!(solver.kn[i * solver.stride + j], 0.0, "kn pad ({i}, {j})");
                    }
                }
            }
        }
    }
}
