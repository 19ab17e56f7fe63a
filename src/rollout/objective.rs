//! How a simulated step is scored: the reward kinds, their parameters, and the per-call
//! state (the incumbent, the sampled maxima) both backends compute identically on the host.
//!
//! Every step hands the objective the real-data posterior mean μ at the step's cell and its
//! latent variance σ² conditioned on the real samples and the path's earlier fantasies
//! ([`crate::gp::fantasy`]); σ²ₙ is the noise variance. The reward is then a pure function
//! of (μ, σ², σ²ₙ, the spec, this call's [`CallParams`]) made of + − × ÷, sqrt and
//! [`crate::gp::special`] — the shader's `step_reward` is the same arithmetic, so the CPU
//! and the f64 GPU give the same bits.

use serde::{Deserialize, Serialize};

use crate::env::{CellId, Grid};
use crate::gp::special::{ei_unit, ln, mes_term, PDF_ZERO};
use crate::gp::{dot, max_value, Gp};
use crate::rollout::rng::pcg_hash;

/// How a visited cell is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RewardKind {
    /// μ + c·σ with σ the predictive standard deviation (the paper; default).
    #[default]
    MeanPlusCStd,
    /// μ + c·σ² with σ² the predictive variance (what the published code computes).
    MeanPlusCVar,
    /// ½ ln(σ²ₜ/σ²ₙ), σ²ₜ = σ² + σ²ₙ the step's predictive variance: by the chain rule of
    /// mutual information a path's undiscounted sum is I(y_path; f), the information its
    /// observations carry about the field (for mapping; no c).
    InformationGain,
    /// Expected improvement over the incumbent y*: (μ − y* − ξ)Φ(z) + σφ(z),
    /// z = (μ − y* − ξ)/σ, with σ the latent (noise-free) standard deviation: what is
    /// scored is the field's value at the cell, not a noisy reading of it, so the
    /// improvement is that of f, and a cell the path already fantasised has less left.
    ExpectedImprovement,
    /// Max-value entropy search (Wang & Jegelka 2017): Σₖ [γₖφ(γₖ)/(2Φ(γₖ)) − ln Φ(γₖ)]/M,
    /// γₖ = (y*ₖ − μ)/σ (latent σ), over M maxima y*ₖ sampled once per planning call.
    MaxValueEntropy,
}

/// The incumbent y* of expected improvement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Incumbent {
    /// The largest value sampled so far (default).
    #[default]
    BestObserved,
    /// The largest posterior mean at a sampled location (less swayed by one noisy reading).
    BestMean,
}

/// Default number of sampled maxima of max-value entropy.
pub const DEFAULT_MES_SAMPLES: u32 = 10;
/// The most sampled maxima a belief holds (they travel in the shader's per-belief data).
pub const MAX_MES_SAMPLES: u32 = 64;
/// The most cells max-value entropy's maximum is taken over: the nearest of the call's
/// reach (its breadth-first order). Its cost is O(n²) per cell per planning call: the
/// dynamic function's whole 24-step reach (≈ 9,800 space-time cells) made an episode 98 s
/// instead of 3 s.
pub const MES_CANDIDATES: usize = 1024;

/// The reward function of a belief.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardSpec {
    pub kind: RewardKind,
    /// Exploration weight c of the `mean_plus_c_*` kinds (10 for the dynamic function, 100
    /// for the lake data).
    pub c: f64,
    /// Expected improvement's incumbent.
    pub incumbent: Incumbent,
    /// Expected improvement's margin ξ.
    pub xi: f64,
    /// Max-value entropy's number of sampled maxima M (1..=[`MAX_MES_SAMPLES`]).
    pub samples: u32,
}

impl Default for RewardSpec {
    fn default() -> Self {
        Self {
            kind: RewardKind::default(),
            c: 10.0,
            incumbent: Incumbent::default(),
            xi: 0.0,
            samples: DEFAULT_MES_SAMPLES,
        }
    }
}

impl RewardSpec {
    /// A `mean_plus_c_*` spec.
    pub fn mean_plus_c(kind: RewardKind, c: f64) -> Self {
        Self {
            kind,
            c,
            ..Self::default()
        }
    }
}

/// What a planning call's rewards depend on besides the step's posterior.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CallParams {
    /// Expected improvement's y*.
    pub incumbent: f64,
    /// Max-value entropy's sampled maxima.
    pub maxima: Vec<f64>,
}

/// Expected improvement of a step with margin d = μ − y* − ξ and latent variance `var`.
pub fn expected_improvement(d: f64, var: f64) -> f64 {
    if var.is_nan() || var <= 0.0 {
        return d.max(0.0);
    }
    let sd = var.sqrt();
    let z = d / sd;
    // Beyond ±40, Φ(z) is 0 or 1 and φ(z) 0 in f64 (and d/σ may have overflowed).
    if z > PDF_ZERO {
        d
    } else if z < -PDF_ZERO {
        0.0
    } else {
        sd * ei_unit(z)
    }
}

/// Max-value entropy of a step with mean `mean` and latent variance `var`.
pub fn max_value_entropy(mean: f64, var: f64, maxima: &[f64]) -> f64 {
    if var.is_nan() || var <= 0.0 {
        // A known value carries no information about the maximum.
        return 0.0;
    }
    let sd = var.sqrt();
    let mut acc = 0.0;
    for &y in maxima {
        acc += mes_term((y - mean) / sd);
    }
    acc / maxima.len() as f64
}

/// One belief's objective: its spec and the state its per-call parameters come from.
#[derive(Debug, Clone)]
pub struct Objective {
    spec: RewardSpec,
    /// The largest real sample so far (−∞ before the first).
    best_observed: f64,
    /// The bits of the latest real sample (keys the sampled maxima).
    last_bits: u64,
    call: CallParams,
}

impl Objective {
    pub fn new(spec: RewardSpec) -> Self {
        Self {
            spec,
            best_observed: f64::NEG_INFINITY,
            last_bits: 0,
            call: CallParams::default(),
        }
    }

    pub fn spec(&self) -> &RewardSpec {
        &self.spec
    }

    /// This call's parameters (after [`Self::begin_call`]).
    pub fn call(&self) -> &CallParams {
        &self.call
    }

    /// Takes a real sample's value.
    pub fn observe(&mut self, value: f64) {
        self.best_observed = self.best_observed.max(value);
        self.last_bits = value.to_bits();
    }

    /// Computes this call's parameters from the real-data GP: the incumbent for expected
    /// improvement; for max-value entropy M maxima sampled from the Gumbel fit
    /// ([`max_value`]) of the maximum over `cells()` — the cells this call's simulations
    /// can reach (what the planner can still find), in breadth-first order, the first
    /// [`MES_CANDIDATES`] of them — keyed by the number of samples, the latest sample's
    /// bits and the root so that a run repeats exactly. Other kinds need nothing (and
    /// `cells` is not called).
    pub fn begin_call(
        &mut self,
        gp: &Gp,
        grid: &Grid,
        root: CellId,
        cells: impl FnOnce() -> Vec<CellId>,
    ) {
        match self.spec.kind {
            RewardKind::ExpectedImprovement => {
                self.call.incumbent = match (gp.is_empty(), self.spec.incumbent) {
                    // Nothing sampled yet: the prior mean is the best guess of any value.
                    (true, _) => gp.hyperparams().mean,
                    (false, Incumbent::BestObserved) => self.best_observed,
                    (false, Incumbent::BestMean) => best_mean(gp),
                };
            }
            RewardKind::MaxValueEntropy => {
                let mut cells = cells();
                cells.truncate(MES_CANDIDATES);
                let (mut mean, mut var) = (Vec::new(), Vec::new());
                let diag = gp.kernel().diag();
                for &c in &cells {
                    let v = gp.solve_v(&grid.point(c));
                    mean.push(gp.hyperparams().mean + dot(&v, gp.beta()));
                    var.push((diag - dot(&v, &v)).max(0.0));
                }
                let n = gp.len() as u32;
                let key = pcg_hash(
                    pcg_hash(pcg_hash(n) ^ self.last_bits as u32) ^ (self.last_bits >> 32) as u32,
                ) ^ pcg_hash(root);
                self.call.maxima =
                    max_value::sample_maxima(&mean, &var, self.spec.samples as usize, key);
            }
            RewardKind::MeanPlusCStd | RewardKind::MeanPlusCVar | RewardKind::InformationGain => {}
        }
    }

    /// The reward of a step with posterior mean `mean`, latent variance `var` (conditioned
    /// on the path's earlier fantasies) and noise variance `noise`.
    #[inline]
    pub fn step_reward(&self, mean: f64, var: f64, noise: f64) -> f64 {
        let s = &self.spec;
        match s.kind {
            RewardKind::MeanPlusCStd => mean + s.c * (var + noise).sqrt(),
            RewardKind::MeanPlusCVar => mean + s.c * (var + noise),
            RewardKind::InformationGain => 0.5 * ln((var + noise) / noise),
            RewardKind::ExpectedImprovement => {
                expected_improvement((mean - self.call.incumbent) - s.xi, var)
            }
            RewardKind::MaxValueEntropy => max_value_entropy(mean, var, &self.call.maxima),
        }
    }
}

/// The largest posterior mean at a sampled location: μ(xᵢ) = m + Σⱼ k(xⱼ, xᵢ) αⱼ.
fn best_mean(gp: &Gp) -> f64 {
    let alpha = gp.alpha();
    let x = gp.inputs();
    let k = gp.kernel();
    x.iter()
        .map(|xi| {
            let kx: Vec<f64> = x.iter().map(|xj| k.eval(xj, xi)).collect();
            gp.hyperparams().mean + dot(&kx, &alpha)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expected_improvement_at_its_limits_and_at_zero_margin() {
        // No uncertainty: the improvement itself, or nothing.
        assert_eq!(expected_improvement(0.25, 0.0), 0.25);
        assert_eq!(expected_improvement(-0.25, 0.0), 0.0);
        // A margin of 0: σ φ(0) = σ/√(2π) (σ = 0.2; 1/√(2π) = 0.3989422804014327).
        let want = 0.2 * 0.3989422804014327;
        assert!((expected_improvement(0.0, 0.04) - want).abs() < 1e-16);
        // Far above or below the incumbent in units of σ (d/σ would overflow here).
        assert_eq!(expected_improvement(1.0, 1e-300), 1.0);
        assert_eq!(expected_improvement(-1.0, 1e-300), 0.0);
    }

    #[test]
    fn max_value_entropy_of_maxima_at_the_mean_is_ln_2() {
        // γ = 0 for every sample: 0·φ(0)/(2Φ(0)) − ln Φ(0) = ln 2.
        let got = max_value_entropy(1.5, 0.09, &[1.5; 7]);
        assert!((got - std::f64::consts::LN_2).abs() < 1e-15, "{got}");
        // A known value teaches nothing.
        assert_eq!(max_value_entropy(1.5, 0.0, &[3.0]), 0.0);
    }
}
