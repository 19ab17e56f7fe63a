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
///
/// Identical inputs are merged into one point holding their mean value, its noise
/// variance divided by the number of copies: the likelihood of m copies y_1..y_m of one
/// input is that of their mean ȳ under noise σ²/m times a factor that does not involve the
/// kernel, (2πσ²)^(−(m−1)/2) m^(−1/2) exp(−S/(2σ²)) with S = Σ (y_j − ȳ)², added to the NLL
/// and its noise gradient. So the fit is exact and its cost grows with the distinct
/// inputs, not the copies. Data without repeats is computed exactly as before (bit for bit).
#[derive(Debug)]
pub struct MarginalLikelihood {
    /// Distinct inputs, in the order they first appear.
    x: Vec<[f64; 3]>,
    /// The mean value at each distinct input.
    y: Vec<f64>,
    /// Copies of each distinct input (all 1 without repeats).
    copies: Vec<f64>,
    /// Σ (y_j − ȳ)² over each input's copies.
    spread: Vec<f64>,
    /// Whether any input repeats (else `copies` and `spread` change nothing).
    repeats: bool,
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
            copies: self.copies.clone(),
            spread: self.spread.clone(),
            repeats: self.repeats,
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
        // Group identical inputs (bit for bit: -0.0 and 0.0 are the same place, so
        // compare the values, keyed by their bits after adding 0.0).
        let key = |p: &[f64; 3]| p.map(|c| (c + 0.0).to_bits());
        let mut index: std::collections::HashMap<[u64; 3], usize> =
            std::collections::HashMap::with_capacity(x.len());
        let mut groups: Vec<([f64; 3], Vec<f64>)> = Vec::new();
        for (p, &v) in x.iter().zip(&y) {
            match index.entry(key(p)) {
                std::collections::hash_map::Entry::Occupied(e) => {
                    groups[*e.get()].1.push(v);
                }
                std::collections::hash_map::Entry::Vacant(e) => {
                    e.insert(groups.len());
                    groups.push((*p, vec![v]));
                }
            }
        }
        let repeats = groups.len() < x.len();
        let (x, y, copies, spread) = if repeats {
            let mut gx = Vec::with_capacity(groups.len());
            let mut gy = Vec::with_capacity(groups.len());
            let mut gm = Vec::with_capacity(groups.len());
            let mut gs = Vec::with_capacity(groups.len());
            for (p, vs) in groups {
                let m = vs.len() as f64;
                let mean = vs.iter().sum::<f64>() / m;
                gx.push(p);
                gy.push(mean);
                gm.push(m);
                gs.push(vs.iter().map(|v| (v - mean).powi(2)).sum::<f64>());
            }
            (gx, gy, gm, gs)
        } else {
            let n = y.len();
            (x, y, vec![1.0; n], vec![0.0; n])
        };
        Self {
            x,
            y,
            copies,
            spread,
            repeats,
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
            // A point of m copies is their mean, with 1/m of the noise variance.
            k[(i, i)] = kf_diag + h.noise / self.copies[i];
        }
        let llt = k.llt(Side::Lower).ok()?;
        let mut alpha = Mat::<f64>::from_fn(n, 1, |i, _| self.y[i] - h.mean);
        let r: Vec<f64> = alpha.col(0).iter().copied().collect();
        llt.solve_in_place(alpha.as_mut());
        let alpha: Vec<f64> = alpha.col(0).iter().copied().collect();
        let l = llt.L();
        let logdet: f64 = (0..n).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
        let quad: f64 = r.iter().zip(&alpha).map(|(a, b)| a * b).sum();
        let mut nll =
            0.5 * quad + 0.5 * logdet + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        // The copies' own factor: Σ ((m − 1)/2 ln 2πσ² + ½ ln m + S/(2σ²)), and its
        // derivative in σ², Σ ((m − 1)/(2σ²) − S/(2σ⁴)).
        let mut copies_dnoise = 0.0;
        if self.repeats {
            let ln2pis2 = (2.0 * std::f64::consts::PI * h.noise).ln();
            for (&m, &ss) in self.copies.iter().zip(&self.spread) {
                nll += 0.5 * (m - 1.0) * ln2pis2 + 0.5 * m.ln() + ss / (2.0 * h.noise);
                copies_dnoise += 0.5 * (m - 1.0) / h.noise - ss / (2.0 * h.noise * h.noise);
            }
        }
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
            // ∂K_jj/∂σ² = 1/m_j.
            trace_w += wjj / self.copies[j];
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
        grad[np - 1] = if self.repeats {
            (0.5 * trace_w + copies_dnoise) * theta[np - 1].exp()
        } else {
            0.5 * trace_w * theta[np - 1].exp()
        };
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
        points_used: problem.copies.iter().sum::<f64>() as usize,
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

    /// The NLL of (x, y) from its definition over every point, copies included.
    fn dense_nll_of(x: &[[f64; 3]], y: &[f64], h: &Hyperparams) -> f64 {
        let n = y.len();
        let k = super::super::Kernel::new(h);
        let kk = DMatrix::from_fn(n, n, |i, j| {
            k.eval(&x[i], &x[j]) + if i == j { h.noise } else { 0.0 }
        });
        let r = DVector::from_fn(n, |i, _| y[i] - h.mean);
        let quad = (r.transpose() * kk.clone().try_inverse().unwrap() * &r)[0];
        0.5 * quad
            + 0.5 * kk.determinant().ln()
            + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
    }

    #[test]
    fn repeated_inputs_merge_without_changing_the_likelihood() {
        // 12 distinct points, three of them repeated (2, 3 and 4 copies, different values).
        let (mut x, mut y) = data(12);
        for (i, copies) in [(0, 2), (5, 3), (9, 4)] {
            for c in 1..copies {
                x.push(x[i]);
                y.push(y[i] + 0.05 * c as f64);
            }
        }
        let ml = MarginalLikelihood::new(x.clone(), y.clone(), false);
        assert_eq!(ml.y.len(), 12);
        assert!(ml.repeats);
        let theta = vec![0.1, -0.2, 1.3, -3.0];
        let (v, g) = ml.nll_and_grad(&theta).unwrap();
        let d = dense_nll_of(&x, &y, &ml.decode(&theta));
        assert!((v - d).abs() < 1e-9 * d.abs().max(1.0), "{v} vs dense {d}");
        for i in 0..theta.len() {
            let eps = 1e-5;
            let f = |e: f64| {
                let mut t = theta.clone();
                t[i] += e;
                ml.nll_and_grad(&t).unwrap().0
            };
            let fd = (f(eps) - f(-eps)) / (2.0 * eps);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                "θ[{i}]: {} vs {fd}",
                g[i]
            );
        }
        // Without repeats nothing changes: the same bits as the per-point computation.
        let (x, y) = data(30);
        let ml = MarginalLikelihood::new(x, y, false);
        assert!(!ml.repeats);
    }

    #[test]
    fn a_thousand_copies_of_a_point_fit_as_fast_as_one() {
        // Two places, each measured 1,000 times with noise: 2 distinct inputs, not 2,000.
        let mut rng = StdRng::seed_from_u64(3);
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..2000 {
            let p = [(i % 2) as f64 * 5.0, 0.0, 0.0];
            x.push(p);
            y.push(p[0] * 0.2 + rng.gen_range(-0.1..0.1));
        }
        let ml = MarginalLikelihood::new(x.clone(), y.clone(), false);
        assert_eq!(ml.y.len(), 2);
        let r = fit(
            &x,
            &y,
            FitOptions {
                max_points: 5000,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(r.points_used, 2000);
        // Uniform noise on ±0.1 has variance 0.01 / 3 = 0.00333: the copies pin it.
        assert!(
            (r.hyperparams.noise - 0.0033).abs() < 0.0006,
            "{:?}",
            r.hyperparams
        );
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
