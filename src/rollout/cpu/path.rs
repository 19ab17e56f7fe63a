//! One simulation's fantasy variances, all steps at once: the arithmetic of
//! [`crate::gp::fantasy::PathConditioner`] (see there for the math), scheduled for the CPU.
//!
//! `PathConditioner::push` solves w = M⁻¹ c_j step after step; each entry waits for the
//! previous one (a dot product, a subtraction and a division: ~30 cycles of latency), so a
//! 24-step path is ~276 such waits in a row. The same entries can be computed column by
//! column: once row a of M is known (its w and pivot), entry a of every later step's w
//! needs only rows ≤ a, so the entries of one column are independent of each other and
//! run as one multi-operand kernel call sharing row a. Each entry is still the same dot
//! product of the same operands, the same subtraction and division: the same bits.

use super::kernel::{dots, Simd, Strided};
use crate::gp::dot;

/// Scratch for [`PathSolver::solve`], reused across simulations.
#[derive(Debug, Default)]
pub struct PathSolver {
    /// w of step j in row j (entries 0..j), row stride = the path length.
    w: Vec<f64>,
    /// Row a of M (w of step a), copied out so later rows can be written meanwhile.
    row: Vec<f64>,
    col: Vec<f64>,
}

impl PathSolver {
    /// The clamped latent variance of every step of a path of `d` steps, conditioned on
    /// the real data and the earlier steps: exactly what `d` calls of
    /// `PathConditioner::push(&kn[..j], kn_self[j], noise)` return, where `kn[a * d + j]`
    /// (a < j) is kn(x_a, x_j) and `kn_self[j]` = kn(x_j, x_j).
    pub fn solve(
        &mut self,
        simd: Simd,
        d: usize,
        kn: &[f64],
        kn_self: &[f64],
        noise: f64,
        var: &mut Vec<f64>,
    ) {
        assert!(kn.len() >= d * d && kn_self.len() >= d);
        var.clear();
        self.w.clear();
        self.w.resize(d * d, 0.0);
        for a in 0..d {
            self.row.clear();
            self.row.extend_from_slice(&self.w[a * d..a * d + a]);
            let row = &self.row;
            // Step a's variance and M's pivot, as `push` computes them after its solve.
            let var_a = (kn_self[a] - dot(row, row)).max(0.0);
            // var ≥ 0 and noise > 0, so the pivot is at least sqrt(noise).
            let pivot = (var_a + noise).sqrt();
            var.push(var_a);
            // Entry a of every later step's w: (c_j[a] − M[a][..a] · w_j[..a]) / M[a][a].
            let later = d - a - 1;
            self.col.resize(later, 0.0);
            let later_rows = Strided {
                data: &self.w[((a + 1) * d).min(d * d)..],
                stride: d,
                count: later,
            };
            dots(simd, row, &later_rows, &mut self.col);
            for (k, &m_w) in self.col.iter().enumerate() {
                let j = a + 1 + k;
                self.w[j * d + a] = (kn[a * d + j] - m_w) / pivot;
            }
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
        for d in 0..=30 {
            // A posterior covariance of d points: kn = B Bᵀ for a random B (positive
            // semi-definite, with near-dependent rows when d is large), small noise.
            let b: Vec<f64> = (0..d * 6).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let kn_full =
                |x: usize, y: usize| dot(&b[x * 6..x * 6 + 6], &b[y * 6..y * 6 + 6]) * 0.03;
            let mut kn = vec![0.0; d * d];
            for a in 0..d {
                for j in a + 1..d {
                    kn[a * d + j] = kn_full(a, j);
                }
            }
            let kn_self: Vec<f64> = (0..d).map(|j| kn_full(j, j)).collect();
            let noise = 1e-3;
            let mut reference = PathConditioner::new();
            let want: Vec<u64> = (0..d)
                .map(|j| {
                    let prev: Vec<f64> = (0..j).map(|a| kn[a * d + j]).collect();
                    reference.push(&prev, kn_self[j], noise).to_bits()
                })
                .collect();
            for simd in Simd::available() {
                let mut var = Vec::new();
                solver.solve(simd, d, &kn, &kn_self, noise, &mut var);
                let got: Vec<u64> = var.iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, want, "d = {d}, level {}", simd.level());
            }
        }
    }
}
