//! Maximum-marginal-likelihood fitting of [`Hyperparams`] (the paper's offline fit).
//!
//! Parameters are optimised unconstrained: θ = [m, ln s, ln l (1 or 3), ln(s² − floor)],
//! where the noise floor (1e-6 × the sample variance of y, and at least the validity bound
//! of [`Hyperparams::validate`]) keeps the fit of noise-free data (the analytic dynamic
//! function) factorisable. The objective is the negative log marginal likelihood
//!
//!   NLL = ½ (y − m)ᵀ K⁻¹ (y − m) + ½ ln|K| + (n/2) ln 2π,
//!
//! with its analytic gradient ½ tr((K⁻¹ − α αᵀ) ∂K/∂θ_i) and ∂NLL/∂m = −Σ α. L-BFGS (argmin)
//! runs from several deterministic starting points; the best end point wins.

use argmin::core::{CostFunction, Executor, Gradient};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use std::sync::Mutex;

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use rayon::prelude::*;

use super::{Hyperparams, MIN_NOISE_RATIO};

/// Options of [`fit`].
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    /// One lengthscale per input dimension instead of one for all.
    pub per_dimension: bool,
    /// L-BFGS iterations per start.
    pub max_iters: u64,
    /// Above this many points, fit on an evenly strided subsample of this size
    /// (the cost is O(n³) per evaluation).
    pub max_points: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            per_dimension: false,
            max_iters: 100,
            max_points: 1500,
        }
    }
}

/// Result of a fit.
#[derive(Debug, Clone, Copy)]
pub struct FitResult {
    pub hyperparams: Hyperparams,
    /// Log marginal likelihood at the optimum (higher is better).
    pub log_marginal_likelihood: f64,
    /// Points actually used (after subsampling).
    pub points_used: usize,
}

/// Errors of [`fit`].
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("need at least 2 samples to fit a GP, got {0}")]
    TooFewSamples(usize),
    #[error("sample {index} is not finite")]
    NonFinite { index: usize },
    #[error("all sample values are identical ({0}); the outputscale cannot be fitted")]
    ConstantValues(f64),
    #[error("the optimiser failed from every starting point: {0}")]
    Optimiser(String),
}

/// The marginal-likelihood problem over a fixed data set.
///
/// argmin asks for the cost and the gradient of one θ in separate calls; both come from
/// one factorisation, so the last θ's result is cached and the second call is free.
#[derive(Debug)]
pub struct MarginalLikelihood {
    x: Vec<[f64; 3]>,
    y: Vec<f64>,
    per_dimension: bool,
    noise_floor: f64,
    last: Mutex<Option<CachedEval>>,
}

/// θ and what [`MarginalLikelihood::nll_and_grad`] returned for it.
type CachedEval = (Vec<f64>, Option<(f64, Vec<f64>)>);

/// An end point of the optimiser: (NLL, θ).
type Optimum = (f64, Vec<f64>);

impl Clone for MarginalLikelihood {
    fn clone(&self) -> Self {
        Self {
            x: self.x.clone(),
            y: self.y.clone(),
            per_dimension: self.per_dimension,
            noise_floor: self.noise_floor,
            last: Mutex::new(None),
        }
    }
}

impl MarginalLikelihood {
    pub fn new(x: Vec<[f64; 3]>, y: Vec<f64>, per_dimension: bool) -> Self {
        let n = y.len().max(1) as f64;
        let mean = y.iter().sum::<f64>() / n;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        Self {
            x,
            y,
            per_dimension,
            noise_floor: (1e-6 * var).max(f64::MIN_POSITIVE),
            last: Mutex::new(None),
        }
    }

    /// Number of entries of θ.
    pub fn num_params(&self) -> usize {
        if self.per_dimension {
            6
        } else {
            4
        }
    }

    /// θ → hyperparameters.
    pub fn decode(&self, theta: &[f64]) -> Hyperparams {
        let outputscale = theta[1].exp();
        let lengthscales = if self.per_dimension {
            [theta[2].exp(), theta[3].exp(), theta[4].exp()]
        } else {
            [theta[2].exp(); 3]
        };
        let floor = self.noise_floor.max(MIN_NOISE_RATIO * outputscale * 1.0001);
        Hyperparams {
            mean: theta[0],
            outputscale,
            lengthscales,
            noise: floor + theta[self.num_params() - 1].exp(),
        }
    }

    /// [`Self::nll_and_grad`] through the one-entry cache.
    fn cached(&self, theta: &[f64]) -> Option<(f64, Vec<f64>)> {
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((t, r)) = last.as_ref() {
            if t.as_slice() == theta {
                return r.clone();
            }
        }
        let r = self.nll_and_grad(theta);
        *last = Some((theta.to_vec(), r.clone()));
        r
    }

    /// NLL and its gradient at θ; `None` where K is not numerically positive definite.
    ///
    /// One blocked Cholesky of K (faer), α = K⁻¹ r by two triangular solves, and K⁻¹ from
    /// the factor; the gradient's traces tr(W ∂K/∂θ_i), W = K⁻¹ − α αᵀ, are then one pass
    /// over the lower triangle (W and ∂K are symmetric).
    pub fn nll_and_grad(&self, theta: &[f64]) -> Option<(f64, Vec<f64>)> {
        let h = self.decode(theta);
        let n = self.y.len();
        let kern = super::Kernel::new(&h);
        // The noise-free kernel matrix, lower triangle only (faer's Cholesky reads no more).
        let mut k = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            let col = k
                .col_mut(j)
                .try_as_col_major_mut()
                .expect("Mat columns are contiguous");
            let col = col.as_slice_mut();
            for (i, c) in col.iter_mut().enumerate().skip(j) {
                *c = kern.eval(&self.x[i], &self.x[j]);
            }
        }
        let kf_diag = kern.diag();
        for i in 0..n {
            k[(i, i)] = kf_diag + h.noise;
        }
        let llt = k.llt(Side::Lower).ok()?;
        let mut alpha = Mat::<f64>::from_fn(n, 1, |i, _| self.y[i] - h.mean);
        let r: Vec<f64> = alpha.col(0).iter().copied().collect();
        llt.solve_in_place(alpha.as_mut());
        let alpha: Vec<f64> = alpha.col(0).iter().copied().collect();
        let l = llt.L();
        let logdet: f64 = (0..n).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
        let quad: f64 = r.iter().zip(&alpha).map(|(a, b)| a * b).sum();
        let nll = 0.5 * quad + 0.5 * logdet + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        if !nll.is_finite() {
            return None;
        }
        let kinv = llt.inverse();
        let np = self.num_params();
        let mut grad = vec![0.0; np];
        grad[0] = -alpha.iter().sum::<f64>();
        // inv_l2[d] = 1 / l_d²; the lengthscale entries are Σ W_ij kf_ij d_ij² / l².
        let inv_l2 = h.lengthscales.map(|l| 1.0 / (l * l));
        // Sums over the strict lower triangle (counted twice below) and the diagonal.
        let mut s_out = 0.0;
        let mut s_len = [0.0f64; 3];
        let mut trace_w = 0.0;
        for j in 0..n {
            let kc = kinv
                .col(j)
                .try_as_col_major()
                .expect("contiguous")
                .as_slice();
            let fc = k.col(j).try_as_col_major().expect("contiguous").as_slice();
            let xj = self.x[j];
            let aj = alpha[j];
            let wjj = kc[j] - aj * aj;
            trace_w += wjj;
            s_out += 0.5 * wjj * kf_diag;
            for i in j + 1..n {
                let wk = (kc[i] - alpha[i] * aj) * fc[i];
                s_out += wk;
                let xi = self.x[i];
                for d in 0..3 {
                    let diff = xi[d] - xj[d];
                    s_len[d] += wk * diff * diff;
                }
            }
        }
        grad[1] = s_out;
        if self.per_dimension {
            for d in 0..3 {
                grad[2 + d] = s_len[d] * inv_l2[d];
            }
        } else {
            grad[2] = (0..3).map(|d| s_len[d] * inv_l2[d]).sum();
        }
        grad[np - 1] = 0.5 * trace_w * theta[np - 1].exp();
        Some((nll, grad))
    }
}

impl CostFunction for MarginalLikelihood {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.cached(p)
            .map(|(v, _)| v)
            .ok_or_else(|| argmin::core::Error::msg("kernel matrix not positive definite"))
    }
}

impl Gradient for MarginalLikelihood {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, p: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        self.cached(p)
            .map(|(_, g)| g)
            .ok_or_else(|| argmin::core::Error::msg("kernel matrix not positive definite"))
    }
}

/// Fits hyperparameters to (x, y) by maximum marginal likelihood.
pub fn fit(x: &[[f64; 3]], y: &[f64], opts: FitOptions) -> Result<FitResult, FitError> {
    if y.len() < 2 {
        return Err(FitError::TooFewSamples(y.len()));
    }
    for (i, (p, v)) in x.iter().zip(y).enumerate() {
        if !v.is_finite() || p.iter().any(|c| !c.is_finite()) {
            return Err(FitError::NonFinite { index: i });
        }
    }
    let (xs, ys): (Vec<_>, Vec<_>) = if y.len() > opts.max_points {
        let stride = y.len() as f64 / opts.max_points as f64;
        (0..opts.max_points)
            .map(|i| {
                let j = (i as f64 * stride) as usize;
                (x[j], y[j])
            })
            .unzip()
    } else {
        (x.to_vec(), y.to_vec())
    };
    let n = ys.len() as f64;
    let mean = ys.iter().sum::<f64>() / n;
    let var = ys.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if var == 0.0 {
        return Err(FitError::ConstantValues(mean));
    }
    // The data's extent sets the scale of the lengthscale starts.
    let extent = (0..3)
        .map(|d| {
            let lo = xs.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min);
            let hi = xs.iter().map(|p| p[d]).fold(f64::NEG_INFINITY, f64::max);
            hi - lo
        })
        .fold(0.0, f64::max)
        .max(1e-3);
    let problem = MarginalLikelihood::new(xs, ys, opts.per_dimension);
    let np = problem.num_params();
    // The starts are independent: run them on all cores (each one sequential inside, so
    // the result does not depend on the number of threads), then take the best in start
    // order, as a sequential loop would.
    let starts = [(0.1, 0.1), (0.3, 0.01), (1.0, 0.1), (0.05, 0.3)];
    // Each start: its best (cost, θ), none if not finite, or the optimiser's error.
    let runs: Vec<Result<Option<Optimum>, String>> = starts
        .par_iter()
        .map(|&(ls_frac, noise_frac)| {
            let mut init = vec![mean, var.ln()];
            init.extend(std::iter::repeat_n((ls_frac * extent).ln(), np - 3));
            init.push((noise_frac * var).ln());
            let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7)
                .with_tolerance_cost(1e-10)
                .expect("a positive tolerance is valid");
            let run = Executor::new(problem.clone(), solver)
                .configure(|s| s.param(init).max_iters(opts.max_iters))
                .run();
            match run {
                Ok(res) => {
                    let state = res.state();
                    Ok(state
                        .best_param
                        .clone()
                        .map(|p| (state.best_cost, p))
                        .filter(|(c, _)| c.is_finite()))
                }
                Err(e) => Err(e.to_string()),
            }
        })
        .collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut last_err = String::from("no start converged");
    for run in runs {
        match run {
            Ok(Some((c, p))) => {
                if best.as_ref().is_none_or(|(b, _)| c < *b) {
                    best = Some((c, p));
                }
            }
            Ok(None) => {}
            Err(e) => last_err = e,
        }
    }
    let (nll, theta) = best.ok_or(FitError::Optimiser(last_err))?;
    Ok(FitResult {
        hyperparams: problem.decode(&theta),
        log_marginal_likelihood: -nll,
        points_used: problem.y.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{rngs::StdRng, Rng, SeedableRng};

    fn data(n: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rng = StdRng::seed_from_u64(5);
        let x: Vec<[f64; 3]> = (0..n)
            .map(|_| {
                [
                    rng.gen_range(0.0..20.0),
                    rng.gen_range(0.0..20.0),
                    rng.gen_range(0.0..4.0),
                ]
            })
            .collect();
        let y = x
            .iter()
            .map(|p| (0.3 * p[0]).sin() + 0.2 * p[1] - 0.5 * p[2] + rng.gen_range(-0.1..0.1))
            .collect();
        (x, y)
    }

    /// The NLL from its definition with nalgebra's dense inverse and determinant.
    fn dense_nll(ml: &MarginalLikelihood, theta: &[f64]) -> f64 {
        let h = ml.decode(theta);
        let n = ml.y.len();
        let k = super::super::Kernel::new(&h);
        let kk = DMatrix::from_fn(n, n, |i, j| {
            k.eval(&ml.x[i], &ml.x[j]) + if i == j { h.noise } else { 0.0 }
        });
        let r = DVector::from_fn(n, |i, _| ml.y[i] - h.mean);
        let quad = (r.transpose() * kk.clone().try_inverse().unwrap() * &r)[0];
        0.5 * quad
            + 0.5 * kk.determinant().ln()
            + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
    }

    #[test]
    fn nll_matches_the_dense_definition() {
        let (x, y) = data(60);
        let ml = MarginalLikelihood::new(x, y, true);
        let theta = [0.1, 0.2, 1.1, 0.8, 0.3, -2.5];
        let (v, _) = ml.nll_and_grad(&theta).unwrap();
        let d = dense_nll(&ml, &theta);
        assert!((v - d).abs() < 1e-9 * d.abs().max(1.0), "{v} vs {d}");
    }

    /// The analytic gradient against central finite differences of the NLL, at n = 500
    /// (the blocked factorisation and the one-pass traces at a realistic size).
    #[test]
    fn gradient_matches_finite_differences_at_n_500() {
        let (x, y) = data(500);
        for per_dim in [false, true] {
            let ml = MarginalLikelihood::new(x.clone(), y.clone(), per_dim);
            let theta: Vec<f64> = if per_dim {
                vec![0.2, -0.3, 1.4, 1.0, 0.4, -4.0]
            } else {
                vec![0.2, -0.3, 1.2, -4.0]
            };
            let (_, g) = ml.nll_and_grad(&theta).unwrap();
            for i in 0..theta.len() {
                let eps = 1e-5;
                let f = |d: f64| {
                    let mut t = theta.clone();
                    t[i] += d;
                    ml.nll_and_grad(&t).unwrap().0
                };
                let fd = (f(eps) - f(-eps)) / (2.0 * eps);
                assert!(
                    (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "per_dim {per_dim}, θ[{i}]: analytic {} vs fd {fd}",
                    g[i]
                );
            }
        }
    }

    #[test]
    fn the_cache_returns_the_same_result_and_follows_theta() {
        let (x, y) = data(40);
        let ml = MarginalLikelihood::new(x, y, false);
        let a = vec![0.0, 0.0, 1.0, -3.0];
        let b = vec![0.0, 0.0, 1.5, -3.0];
        let ra = ml.cached(&a).unwrap();
        assert_eq!(ml.cached(&a).unwrap(), ra);
        let rb = ml.cached(&b).unwrap();
        assert_ne!(ra.0, rb.0);
        assert_eq!(rb, ml.nll_and_grad(&b).unwrap());
    }
}
