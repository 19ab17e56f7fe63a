//! Samples of the field's maximum y* = max_x f(x) for max-value entropy search (Wang &
//! Jegelka 2017, §3.1, "Gumbel sampling").
//!
//! Over a finite set of cells, with the latent posterior's means μᵢ and standard deviations
//! σᵢ and the cells taken as independent, Pr[y* < z] ≈ F(z) = Πᵢ Φ((z − μᵢ)/σᵢ). Wang &
//! Jegelka fit a Gumbel distribution G(z) = exp(−exp(−(z − a)/b)) to F by its quartiles
//! and sample G by inversion: y* = a − b ln(−ln u), u uniform. Here the quartiles of F are
//! found by bisection on ln F (a fixed number of halvings, so the result is a pure function
//! of the inputs), every `ln`/ln Φ is [`super::special`]'s, and u comes from the caller's
//! counter-based key: the same inputs give the same maxima on every machine, which both
//! rollout backends rely on (the maxima are computed once per planning call on the host
//! and handed to the CPU's and the shader's reward alike).

use super::special::{ln, ln_norm_cdf};
use crate::rollout::rng::pcg_hash;

/// Halvings of each quartile's bracket: its width shrinks by 2^-48, below the spread of
/// any sample that matters.
const BISECTIONS: u32 = 48;
/// A cell with (z − μ)/σ above this for every z the search visits contributes
/// ln Φ > −1e-16 to ln F: it is left out.
const NEGLIGIBLE_Z: f64 = 8.3;

/// ln F(z) = Σ ln Φ((z − μᵢ)/σᵢ); a cell with σ = 0 is a step at μ.
fn ln_cdf_of_max(z: f64, mean: &[f64], sd: &[f64]) -> f64 {
    let mut acc = 0.0;
    for (&m, &s) in mean.iter().zip(sd) {
        if s > 0.0 {
            acc += ln_norm_cdf((z - m) / s);
        } else if z < m {
            return f64::NEG_INFINITY;
        }
    }
    acc
}

/// The z in [lo, hi] where ln F crosses `level` (ln F is nondecreasing).
fn quantile(level: f64, mut lo: f64, mut hi: f64, mean: &[f64], sd: &[f64]) -> f64 {
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if ln_cdf_of_max(mid, mean, sd) < level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The Gumbel fit (a, b) of the maximum of independent N(μᵢ, varᵢ) (varᵢ ≥ 0; at least one
/// cell): location a and scale b ≥ 0.
pub fn gumbel_fit(mean: &[f64], var: &[f64]) -> (f64, f64) {
    assert!(!mean.is_empty() && mean.len() == var.len());
    let sd: Vec<f64> = var.iter().map(|v| v.max(0.0).sqrt()).collect();
    let top = mean.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let spread = sd.iter().copied().fold(0.0, f64::max);
    let step = if spread > 0.0 { spread } else { 1.0 };
    let (q1, q2, q3) = (ln(0.25), ln(0.5), ln(0.75));
    // F(top) ≤ Φ(0) at the best mean's cell; step down until below the first quartile.
    let mut lo = top - step;
    let mut width = step;
    for _ in 0..64 {
        if ln_cdf_of_max(lo, mean, &sd) < q1 {
            break;
        }
        width *= 2.0;
        lo = top - width;
    }
    // Every factor is ≥ Φ(8.3) at hi, so F(hi) > 0.75 for any realistic number of cells.
    let hi = mean
        .iter()
        .zip(&sd)
        .map(|(m, s)| m + NEGLIGIBLE_Z * s)
        .fold(f64::NEG_INFINITY, f64::max);
    // Cells far above every z from lo on contribute nothing.
    let (mean, sd): (Vec<f64>, Vec<f64>) = mean
        .iter()
        .zip(&sd)
        .filter(|(m, s)| *m + NEGLIGIBLE_Z * *s > lo)
        .map(|(m, s)| (*m, *s))
        .unzip();
    let y1 = quantile(q1, lo, hi, &mean, &sd);
    let y2 = quantile(q2, lo, hi, &mean, &sd);
    let y3 = quantile(q3, lo, hi, &mean, &sd);
    // The Gumbel quantile is a − b ln(−ln q).
    let b = (y3 - y1) / (ln(-q1) - ln(-q3));
    (y2 + b * ln(-q2), b.max(0.0))
}

/// `samples` maxima from the Gumbel fit of [`gumbel_fit`], the k-th with u from `key` and k.
pub fn sample_maxima(mean: &[f64], var: &[f64], samples: usize, key: u32) -> Vec<f64> {
    let (a, b) = gumbel_fit(mean, var);
    (0..samples as u32)
        .map(|k| {
            // u in (0, 1), never 0 or 1: (h + 1/2) / 2^32.
            let u = (pcg_hash(key ^ pcg_hash(k)) as f64 + 0.5) * (1.0 / 4294967296.0);
            a - b * ln(-ln(u))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_cell_fits_its_own_normal_quartiles() {
        // The max of one N(2, 0.25) cell is that cell: F's quartiles are 2 ± 0.5·0.6745 and
        // its median 2 (z_0.75 = 0.6744897501960817, scipy.stats.norm.ppf(0.75)).
        let (a, b) = gumbel_fit(&[2.0], &[0.25]);
        let z75 = 0.6744897501960817;
        // b = (q3 − q1) / (ln(−ln ¼) − ln(−ln ¾)), a = median + b ln(−ln ½).
        let want_b = (2.0 * 0.5 * z75) / ((4f64.ln()).ln() - (-(0.75f64.ln())).ln());
        let want_a = 2.0 + want_b * (2f64.ln()).ln();
        assert!((b - want_b).abs() < 1e-12, "b = {b}, want {want_b}");
        assert!((a - want_a).abs() < 1e-12, "a = {a}, want {want_a}");
    }

    #[test]
    fn many_equal_cells_match_the_exact_distribution_of_their_maximum() {
        // 1000 iid N(0, 1) cells: F(z) = Φ(z)^1000, whose median solves Φ(z) = 0.5^(1/1000):
        // z = 3.1975894953840152 (mpmath: mp.sqrt(2)*mp.erfinv(2*mp.mpf(0.5)**(mp.mpf(1)/1000)-1)).
        let mean = vec![0.0; 1000];
        let var = vec![1.0; 1000];
        let (a, b) = gumbel_fit(&mean, &var);
        let median = a - b * (2f64.ln()).ln();
        assert!(
            (median - 3.1975894953840152).abs() < 1e-9,
            "median {median}"
        );
        // The samples are a pure function of the key, and spread around the median.
        let s = sample_maxima(&mean, &var, 200, 7);
        assert_eq!(s, sample_maxima(&mean, &var, 200, 7));
        assert_ne!(s, sample_maxima(&mean, &var, 200, 8));
        let below = s.iter().filter(|&&y| y < median).count();
        assert!(
            (70..130).contains(&below),
            "{below} of 200 below the median"
        );
    }

    #[test]
    fn noise_free_cells_give_their_largest_mean() {
        let s = sample_maxima(&[1.0, 3.0, 2.0], &[0.0, 0.0, 0.0], 4, 1);
        for y in s {
            assert!((y - 3.0).abs() < 1e-9, "{y}");
        }
    }
}
