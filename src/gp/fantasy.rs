//! Fantasy-conditioned variance along a simulated path.
//!
//! Inside a simulation each visited point x_j is "observed" at its posterior mean, which
//! leaves every posterior mean unchanged, so only the variance moves. With the posterior
//! covariance kn of the real-data GP, the points x_1..x_{j−1} already on the path, and
//! S = [kn(x_a, x_b)] + s² I = M Mᵀ (fantasies are noisy observations, as the published
//! code treats them):
//!
//!   c_j = [kn(x_a, x_j)]_{a<j},  w = M⁻¹ c_j,  var_j = kn(x_j, x_j) − w · w,
//!
//! and M gains the row [w, sqrt(kn(x_j, x_j) + s² − w · w)]: O(j²) per step, no O(n²) work.

use super::dot;

/// The small Cholesky factor M over one simulated path, grown one row per step.
#[derive(Debug, Clone, Default)]
pub struct PathConditioner {
    /// Packed lower-triangular rows of M (row j at j(j+1)/2).
    m: Vec<f64>,
    len: usize,
    /// Scratch for w.
    w: Vec<f64>,
}

impl PathConditioner {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the path (the GP returns to the real data).
    pub fn clear(&mut self) {
        self.m.clear();
        self.len = 0;
    }

    /// Number of points on the path so far.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds the next path point and returns its latent variance conditioned on the real
    /// data and the earlier path points (clamped at 0).
    ///
    /// `kn_prev[a]` = kn(x_a, x_j) for every earlier point a; `kn_self` = kn(x_j, x_j);
    /// `noise` = s².
    pub fn push(&mut self, kn_prev: &[f64], kn_self: f64, noise: f64) -> f64 {
        debug_assert_eq!(kn_prev.len(), self.len);
        self.w.clear();
        for a in 0..self.len {
            let start = a * (a + 1) / 2;
            let row = &self.m[start..start + a + 1];
            let wa = (kn_prev[a] - dot(&row[..a], &self.w[..a])) / row[a];
            self.w.push(wa);
        }
        let ww = dot(&self.w, &self.w);
        let var = (kn_self - ww).max(0.0);
        // var ≥ 0 and noise > 0, so the pivot is at least sqrt(noise).
        let pivot = (var + noise).sqrt();
        self.m.extend_from_slice(&self.w);
        self.m.push(pivot);
        self.len += 1;
        var
    }
}
