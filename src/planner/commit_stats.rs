//! Statistics for plan commitment: deciding whether a node below the root is certain
//! enough that its best action can be executed without replanning.
//!
//! Two tests from the paper (section "Plan Commitment"): a two-sided Welch t-test on the
//! best and second-best actions' returns, and UGapEc's fixed-confidence stopping rule.

use statrs::distribution::{ContinuousCDF, StudentsT};

use super::ugapeb::gap_round;

/// Result of a two-sided Welch t-test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WelchTest {
    /// t = (μ̄₁ − μ̄₂) / √(σ̄₁²/N₁ + σ̄₂²/N₂).
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value, P(|T_df| ≥ |t|).
    pub p: f64,
}

/// Two-sided Welch test from summary statistics (mean, unbiased sample variance, count)
/// of two samples.
///
/// Welch's test, because the returns of two actions need not share a variance. The
/// degrees of freedom use the standard Welch–Satterthwaite formula
/// v = (s₁ + s₂)² / (s₁²/(N₁−1) + s₂²/(N₂−1)), s_i = σ̄_i²/N_i; the paper's equation
/// repeats σ̄₁⁴ in the second term of the denominator, a typo. p = 2·P(T_v > |t|) is
/// taken from the survival function, which avoids the cancellation of 1 − cdf for large
/// |t|. Degenerate input — NaN statistics (a NaN mean included), counts below 2 (N − 1 = 0), both variances
/// zero — gives a NaN p, which the caller treats as "stop".
pub fn welch_ttest(mean1: f64, var1: f64, n1: u32, mean2: f64, var2: f64, n2: u32) -> WelchTest {
    let (n1, n2) = (f64::from(n1), f64::from(n2));
    let (s1, s2) = (var1 / n1, var2 / n2);
    let t = (mean1 - mean2) / (s1 + s2).sqrt();
    let df = (s1 + s2).powi(2) / (s1 * s1 / (n1 - 1.0) + s2 * s2 / (n2 - 1.0));
    // StudentsT::new rejects NaN and non-positive freedom; statrs panics on a NaN t (a
    // NaN mean), so that is caught first.
    let p = match StudentsT::new(0.0, 1.0, df) {
        Ok(dist) if !t.is_nan() => 2.0 * dist.sf(t.abs()),
        _ => f64::NAN,
    };
    WelchTest { t, df, p }
}

/// UGapEc's confidence width β_k = b·√(½·ln(4 K t³ / δ) / T_k), with t the total pulls
/// at the node and T_k the arm's pulls (+∞ for an unpulled arm).
pub fn ugapec_beta(b: f64, num_arms: usize, total_pulls: u32, delta: f64, arm_pulls: u32) -> f64 {
    let t = f64::from(total_pulls);
    let log_term = (4.0 * num_arms as f64 * t.powi(3) / delta).ln();
    b * (0.5 * log_term / f64::from(arm_pulls)).sqrt()
}

/// UGapEc's stopping check at one node, from per-arm pulls and mean returns.
///
/// With β_k from [`ugapec_beta`], U_k = μ_k + β_k, L_k = μ_k − β_k,
/// B_k = max_{j≠k} U_j − L_k and J = argmin B (lowest index on ties), UGapEc would stop
/// — J is ε-best with probability ≥ 1 − δ — once B_J < ε, so a node passing this check
/// is one the algorithm would not explore further. Returns (B_J, B_J < ε). An arm with
/// no pulls makes the check fail (B = +∞); a single arm has nothing to beat (B = −∞).
pub fn ugapec_check(pulls: &[u32], means: &[f64], b: f64, delta: f64, epsilon: f64) -> (f64, bool) {
    if pulls.contains(&0) {
        return (f64::INFINITY, false);
    }
    let total: u32 = pulls.iter().sum();
    let betas: Vec<f64> = pulls
        .iter()
        .map(|&t_k| ugapec_beta(b, pulls.len(), total, delta, t_k))
        .collect();
    let b_j = gap_round(means, &betas).b_j;
    (b_j, b_j < epsilon)
}
