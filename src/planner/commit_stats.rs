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
    let log_term = libm::log(4.0 * num_arms as f64 * t.powi(3) / delta);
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

#[cfg(test)]
mod tests {
    // Expected numbers come from the SciPy table in REFERENCE.md or from hand calculations
    // written out beside each check.
    use super::*;
    use crate::planner::testing::{assert_close, assert_close_rel};

    /// Mean and unbiased sample variance of a raw sample.
    fn summary(xs: &[f64]) -> (f64, f64, u32) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var, xs.len() as u32)
    }

    #[test]
    fn welch_ttest_matches_scipy() {
        // Two references per case: REFERENCE.md's SciPy table (10 decimals), and the same
        // statistics in 40-digit arithmetic (mpmath: the Welch–Satterthwaite df and
        // p = I_{df/(df+t²)}(df/2, 1/2), rounded to the nearest f64). The table is checked
        // to half a unit of its last decimal, the high-precision values to a relative
        // 1e-12: either way a wrong tenth decimal fails (the table once gave df =
        // 7.9399810963, off by 6e-9, and an absolute 1e-8 let the copy pass).
        type Case<'a> = (&'a [f64], &'a [f64], [f64; 3], [f64; 3]);
        let cases: [Case; 2] = [
            (
                &[12.1, 14.3, 13.8, 15.2, 12.9, 14.7],
                &[11.0, 12.2, 11.7, 13.1, 10.9, 12.5, 11.8, 12.0],
                [3.5844248166, 7.9399810903, 0.0072316409],
                [3.584424816595096, 7.939981090316231, 0.007231640946797309],
            ),
            (
                &[5.0, 5.1, 4.9],
                &[5.05, 4.95, 5.0, 5.1],
                // REFERENCE.md prints df = 3.2347188265; SciPy gives 3.2347188264058686
                // and mpmath agrees, which rounds to ...264 at 10 decimals: the table's
                // last digit is off by one, so the rounded correct value is used here.
                [-0.3779644730, 3.2347188264, 0.7289110484],
                [-0.37796447300922725, 3.234718826405868, 0.7289110484046043],
            ),
        ];
        // Half a unit of the table's 10th decimal, plus the rounding of the decimal itself.
        let table_tol = 0.5e-10 + 1e-15;
        for (a, b, table, exact) in cases {
            let (m1, v1, n1) = summary(a);
            let (m2, v2, n2) = summary(b);
            let w = welch_ttest(m1, v1, n1, m2, v2, n2);
            let got = [w.t, w.df, w.p];
            for (i, what) in ["t", "df", "p"].into_iter().enumerate() {
                assert_close(got[i], table[i], table_tol, &format!("{what} vs table"));
                assert_close_rel(got[i], exact[i], 1e-12, what);
            }
            // The test is symmetric: swapping the samples flips t only.
            let s = welch_ttest(m2, v2, n2, m1, v1, n1);
            assert_close_rel(s.t, -exact[0], 1e-12, "swapped t");
            assert_close_rel(s.df, exact[1], 1e-12, "swapped df");
            assert_close_rel(s.p, exact[2], 1e-12, "swapped p");
        }
    }

    #[test]
    fn welch_ttest_degenerate_inputs_give_nan_p() {
        // Both variances zero: t = ±inf / NaN and df = 0/0.
        assert!(welch_ttest(1.0, 0.0, 5, 0.0, 0.0, 5).p.is_nan());
        // A single sample on one side: N − 1 = 0 in the df denominator.
        assert!(welch_ttest(1.0, 0.0, 1, 0.0, 1.0, 5).p.is_nan());
        // NaN statistics (what ReturnStats::sample_var gives below two returns).
        assert!(welch_ttest(1.0, f64::NAN, 1, 0.0, 1.0, 5).p.is_nan());
        assert!(welch_ttest(f64::NAN, 1.0, 5, 0.0, 1.0, 5).p.is_nan());
        // One variance zero is fine: df = N₂ − 1 = 4 exactly, since s₁ = 0 drops out.
        let w = welch_ttest(1.0, 0.0, 5, 0.0, 1.0, 5);
        assert_close(w.df, 4.0, 1e-12, "df with one zero variance");
        assert!(w.p > 0.0 && w.p < 1.0);
    }

    #[test]
    fn welch_ttest_p_has_no_cancellation_for_large_t() {
        // t = 100 / √(2/10) = 223.6 with df = 18: 1 − cdf would round to exactly 0; the
        // survival function keeps a tiny positive p.
        let w = welch_ttest(100.0, 1.0, 10, 0.0, 1.0, 10);
        assert_close(w.df, 18.0, 1e-9, "df of equal samples = 2(N − 1)");
        assert!(w.p > 0.0 && w.p < 1e-30, "p = {}", w.p);
    }

    #[test]
    fn ugapec_beta_by_hand() {
        // b = 2, K = 5, t = 100, δ = 0.1, T_k = 20:
        // ln(4·5·100³/0.1) = ln(2e8) = 19.1138279245; ½·19.1138279245/20 = 0.4778456981;
        // √ = 0.6912638412; ×2 = 1.3825276823.
        assert_close(
            ugapec_beta(2.0, 5, 100, 0.1, 20),
            1.3825276823,
            1e-9,
            "beta",
        );
        assert_eq!(ugapec_beta(2.0, 5, 100, 0.1, 0), f64::INFINITY);
    }

    #[test]
    fn ugapec_check_by_hand() {
        // Three arms, pulls [40, 30, 30] (t = 100), means [1.0, 0.2, 0.0], b = 1, δ = 0.1:
        // ln(4·3·100³/0.1) = ln(1.2e8) = 18.6030023007;
        // β₀ = √(½·18.6030023/40) = √0.2325375288 = 0.4822214520,
        // β₁ = β₂ = √(½·18.6030023/30) = √0.3100500383 = 0.5568213702.
        // U = [1.4822214520, 0.7568213702, 0.5568213702], L = [0.5177785480, −0.3568213702,
        // −0.5568213702]; B₀ = U₁ − L₀ = 0.2390428222, B₁ = U₀ − L₁ = 1.8390428222,
        // B₂ = U₀ − L₂ = 2.0390428222; J = 0.
        let pulls = [40, 30, 30];
        let means = [1.0, 0.2, 0.0];
        let (b_j, confident) = ugapec_check(&pulls, &means, 1.0, 0.1, 0.25);
        assert_close(b_j, 0.2390428222, 1e-9, "B_J");
        assert!(confident, "B_J = 0.239 < ε = 0.25");
        let (_, confident) = ugapec_check(&pulls, &means, 1.0, 0.1, 0.2);
        assert!(!confident, "B_J = 0.239 ≥ ε = 0.2");

        // Two arms, 50 pulls each (t = 100), means [0.0, 0.5], b = 1:
        // ln(4·2·100³/0.1) = ln(8e7) = 18.1975371926; β = √(½·18.1975371926/50) = 0.4265857146;
        // B₀ = (0.5 + β) − (0 − β) = 0.5 + 2β, B₁ = (0 + β) − (0.5 − β) = 2β − 0.5 = 0.3531714293.
        let (b_j, confident) = ugapec_check(&[50, 50], &[0.0, 0.5], 1.0, 0.1, 0.5);
        assert_close(b_j, 0.3531714293, 1e-9, "B_J two arms");
        assert!(confident);

        // An unpulled arm: not confident whatever the means.
        assert_eq!(
            ugapec_check(&[50, 0], &[10.0, 0.0], 1.0, 0.1, 100.0),
            (f64::INFINITY, false)
        );
    }
}
