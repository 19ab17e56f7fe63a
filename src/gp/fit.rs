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
use nalgebra::{DMatrix, DVector};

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
#[derive(Debug, Clone)]
pub struct MarginalLikelihood {
    x: Vec<[f64; 3]>,
    y: Vec<f64>,
    per_dimension: bool,
    noise_floor: f64,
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

    /// NLL and its gradient at θ; `None` where K is not numerically positive definite.
    pub fn nll_and_grad(&self, theta: &[f64]) -> Option<(f64, Vec<f64>)> {
        let h = self.decode(theta);
        let n = self.y.len();
        let kern = super::Kernel::new(&h);
        let kf = DMatrix::from_fn(n, n, |i, j| kern.eval(&self.x[i], &self.x[j]));
        let mut k = kf.clone();
        for i in 0..n {
            k[(i, i)] += h.noise;
        }
        let chol = k.cholesky()?;
        let r = DVector::from_iterator(n, self.y.iter().map(|v| v - h.mean));
        let alpha = chol.solve(&r);
        let logdet: f64 = chol
            .l_dirty()
            .diagonal()
            .iter()
            .map(|d| d.ln())
            .sum::<f64>()
            * 2.0;
        let nll =
            0.5 * r.dot(&alpha) + 0.5 * logdet + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        if !nll.is_finite() {
            return None;
        }
        // W = K⁻¹ − α αᵀ; each gradient entry is ½ Σ_jk W_jk ∂K_jk.
        let mut w = chol.inverse();
        w -= &alpha * alpha.transpose();
        let mut grad = vec![0.0; self.num_params()];
        grad[0] = -alpha.sum();
        grad[1] = 0.5 * w.component_mul(&kf).sum();
        let dims: Vec<Vec<usize>> = if self.per_dimension {
            vec![vec![0], vec![1], vec![2]]
        } else {
            vec![vec![0, 1, 2]]
        };
        for (g, ds) in dims.iter().enumerate() {
            let mut acc = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let mut s = 0.0;
                    for &d in ds {
                        let diff = self.x[i][d] - self.x[j][d];
                        s += diff * diff / (h.lengthscales[d] * h.lengthscales[d]);
                    }
                    acc += w[(i, j)] * kf[(i, j)] * s;
                }
            }
            grad[2 + g] = 0.5 * acc;
        }
        let np = self.num_params();
        grad[np - 1] = 0.5 * w.trace() * theta[np - 1].exp();
        Some((nll, grad))
    }
}

impl CostFunction for MarginalLikelihood {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.nll_and_grad(p)
            .map(|(v, _)| v)
            .ok_or_else(|| argmin::core::Error::msg("kernel matrix not positive definite"))
    }
}

impl Gradient for MarginalLikelihood {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, p: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        self.nll_and_grad(p)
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
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut last_err = String::from("no start converged");
    for (ls_frac, noise_frac) in [(0.1, 0.1), (0.3, 0.01), (1.0, 0.1), (0.05, 0.3)] {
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
                if let Some(p) = state.best_param.clone() {
                    let c = state.best_cost;
                    if c.is_finite() && best.as_ref().is_none_or(|(b, _)| c < *b) {
                        best = Some((c, p));
                    }
                }
            }
            Err(e) => last_err = e.to_string(),
        }
    }
    let (nll, theta) = best.ok_or(FitError::Optimiser(last_err))?;
    Ok(FitResult {
        hyperparams: problem.decode(&theta),
        log_marginal_likelihood: -nll,
        points_used: problem.y.len(),
    })
}
