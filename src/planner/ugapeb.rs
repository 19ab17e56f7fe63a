//! UGapEb (Gabillon, Ghavamzadeh & Lazaric 2012), fixed-budget best-arm identification,
//! used for the root's arms only.
//!
//! Why only the root: the fixed-budget setting needs the number of pulls n known in
//! advance, and only the root's arms share exactly this call's allocation; nodes below
//! receive however many simulations the root's choices route to them (UCB1 there).

/// UGapEb's exploration parameter a = (n − K) / (4 H_ε), with the problem complexity H_ε
/// estimated conservatively as K b² / ε² (every gap taken to be below ε), i.e.
/// a = (n − K) ε² / (4 K b²).
///
/// Returns 0 when n ≤ K (no pulls left after one per arm: select greedily), and +∞ when
/// b = 0 (see [`UGapEb::select`]). Note that with this estimate the confidence width
/// b·√(a/T_k) = ε·√((n − K) / (4 K T_k)) no longer depends on b.
pub fn exploration_a(n: u32, num_arms: usize, b: f64, epsilon: f64) -> f64 {
    let k = num_arms as f64;
    let spare = (f64::from(n) - k).max(0.0);
    let h_eps = k * b * b / (epsilon * epsilon);
    if spare == 0.0 {
        0.0
    } else {
        spare / (4.0 * h_eps)
    }
}

/// One round of the gap-based bounds shared by UGapEb and UGapEc.
pub(crate) struct GapRound {
    /// J = argmin_k B_k, with B_k = max_{j≠k} U_j − L_k, U = μ + β, L = μ − β.
    pub j: usize,
    /// B_J: −∞ for a single arm (nothing to beat), +∞ for no arms.
    pub b_j: f64,
    /// u = argmax_{j≠J} U_j (`None` for a single arm).
    pub u: Option<usize>,
}

/// Computes J, B_J and u from per-arm means and confidence widths β (lowest index on ties).
pub(crate) fn gap_round(means: &[f64], betas: &[f64]) -> GapRound {
    let upper: Vec<f64> = means.iter().zip(betas).map(|(m, b)| m + b).collect();
    let mut j = 0;
    let mut b_j = f64::INFINITY;
    for k in 0..means.len() {
        let b_k =
            max_other(&upper, k).map_or(f64::NEG_INFINITY, |(_, u)| u) - (means[k] - betas[k]);
        if b_k < b_j {
            (j, b_j) = (k, b_k);
        }
    }
    GapRound {
        j,
        b_j,
        u: max_other(&upper, j).map(|(u, _)| u),
    }
}

/// (argmax, max) of `values` over indices other than `skip` (lowest index on ties).
fn max_other(values: &[f64], skip: usize) -> Option<(usize, f64)> {
    values
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != skip)
        .fold(None, |best, (j, &v)| match best {
            Some((_, bv)) if bv >= v => best,
            _ => Some((j, v)),
        })
}

/// UGapEb's state over one planning call.
///
/// The algorithm's own recommendation is J at the round where B_J — the bound on the
/// simple regret of recommending J — was smallest, so that round is remembered.
#[derive(Debug, Clone, Default)]
pub struct UGapEb {
    /// (B_J, J) of the round with the smallest B_J so far (earliest on ties).
    best_round: Option<(f64, usize)>,
}

impl UGapEb {
    /// A fresh state for a new planning call.
    pub fn new() -> Self {
        Self::default()
    }

    /// The arm to pull next given per-arm pulls T_k and empirical means μ_k.
    ///
    /// Unpulled arms first (lowest index), since the bounds need one sample per arm.
    /// Otherwise β_k = b·√(a/T_k), J = argmin B and u = argmax_{j≠J} U_j as in
    /// `gap_round`, and the arm of J, u with the larger β (ties → J) is pulled: it is the one whose
    /// uncertainty most threatens the gap bound. β is taken as 0 when b = 0 (so the
    /// +∞ that [`exploration_a`] gives for b = 0 selects greedily instead of producing
    /// NaN).
    pub fn select(&mut self, pulls: &[u32], means: &[f64], b: f64, a: f64) -> usize {
        if let Some(k) = pulls.iter().position(|&t| t == 0) {
            return k;
        }
        let betas: Vec<f64> = pulls
            .iter()
            .map(|&t| {
                if b == 0.0 {
                    0.0
                } else {
                    b * (a / f64::from(t)).sqrt()
                }
            })
            .collect();
        let GapRound { j, b_j, u } = gap_round(means, &betas);
        if self.best_round.is_none_or(|(best, _)| b_j < best) {
            self.best_round = Some((b_j, j));
        }
        match u {
            Some(u) if betas[u] > betas[j] => u,
            _ => j,
        }
    }

    /// The arm [`Self::select`] would pull, without recording the round (for choices made
    /// on virtual statistics while simulations are in flight).
    pub fn peek(&self, pulls: &[u32], means: &[f64], b: f64, a: f64) -> usize {
        self.clone().select(pulls, means, b, a)
    }

    /// UGapEb's recommendation: J at the round of least B_J seen so far (`None` before
    /// any round with every arm pulled).
    pub fn recommend(&self) -> Option<usize> {
        self.best_round.map(|(_, j)| j)
    }
}

#[cfg(test)]
mod tests {
    // Expected numbers come from the SciPy table in REFERENCE.md or from hand calculations
    // written out beside each check.
    use super::*;
    use crate::planner::testing::{assert_close, Arms};
    use rand::rngs::StdRng;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn ugapeb_exploration_a_by_hand() {
        // n = 150, K = 5, b = 4, ε = 0.5: H_ε = 5·16/0.25 = 320, a = 145/(4·320) = 0.11328125.
        assert_close(exploration_a(150, 5, 4.0, 0.5), 0.11328125, 1e-15, "a");
        assert_eq!(exploration_a(5, 5, 4.0, 0.5), 0.0);
        assert_eq!(exploration_a(3, 5, 4.0, 0.5), 0.0);
    }

    #[test]
    fn ugapeb_select_one_round_by_hand() {
        let mut g = UGapEb::new();
        // Unpulled arms first; no full round yet, so no recommendation.
        assert_eq!(g.select(&[3, 0, 0], &[1.0, 0.0, 0.0], 1.0, 0.4), 1);
        assert_eq!(g.recommend(), None);

        // pulls [10, 10, 40], means [0.0, 0.5, 0.6], b = 1, a = 0.4:
        // β = [√0.04, √0.04, √0.01] = [0.2, 0.2, 0.1]; U = [0.2, 0.7, 0.7]; L = [−0.2, 0.3, 0.5];
        // B₀ = 0.7 + 0.2 = 0.9, B₁ = 0.7 − 0.3 = 0.4, B₂ = 0.7 − 0.5 = 0.2 → J = 2;
        // u = argmax_{j≠2} U = 1; β₁ = 0.2 > β₂ = 0.1 → pull u = 1.
        assert_eq!(g.select(&[10, 10, 40], &[0.0, 0.5, 0.6], 1.0, 0.4), 1);
        assert_eq!(g.recommend(), Some(2));

        // pulls [10, 40], means [0.6, 0.0]: β = [0.2, 0.1]; U = [0.8, 0.1]; L = [0.4, −0.1];
        // B₀ = 0.1 − 0.4 = −0.3, B₁ = 0.8 + 0.1 = 0.9 → J = 0, u = 1; β₀ > β₁ → pull J = 0.
        // B_J = −0.3 < 0.2: the recommendation moves to this round's J = 0.
        assert_eq!(g.select(&[10, 40], &[0.6, 0.0], 1.0, 0.4), 0);
        assert_eq!(g.recommend(), Some(0));

        // A later round with a larger B_J (J = 2, B = 0.2 as above) leaves it at 0.
        g.select(&[10, 10, 40], &[0.0, 0.5, 0.6], 1.0, 0.4);
        assert_eq!(g.recommend(), Some(0));
    }

    #[test]
    fn ugapeb_identifies_the_best_gaussian_arm() {
        // Means [0, 0.2, 1.0, 0.1, 0.3], sd 0.5, n = 150. b = 4: rewards fall in about
        // [−1.5, 2.5] (mean ± 3 sd). ε = 0.5, below the best gap 0.7, so a = 0.11328125
        // (β_k ≈ 1.35/√T_k: wide at first, ≈ 0.25 at 30 pulls).
        let truth = [0.0, 0.2, 1.0, 0.1, 0.3];
        let (n, b, eps) = (150, 4.0, 0.5);
        let a = exploration_a(n, truth.len(), b, eps);
        let mut by_mean = 0;
        let mut by_recommend = 0;
        for seed in 0..100 {
            let mut rng = StdRng::seed_from_u64(seed);
            let mut g = UGapEb::new();
            let mut arms = Arms::new(truth.len());
            for _ in 0..n {
                let k = g.select(&arms.pulls, &arms.means(), b, a);
                let reward = Normal::new(truth[k], 0.5).unwrap().sample(&mut rng);
                arms.push(k, reward);
            }
            assert_eq!(arms.pulls.iter().sum::<u32>(), n);
            let means = arms.means();
            let argmax = (0..truth.len())
                .max_by(|&i, &j| means[i].total_cmp(&means[j]))
                .unwrap();
            by_mean += usize::from(argmax == 2);
            by_recommend += usize::from(g.recommend() == Some(2));
        }
        assert!(by_mean >= 95, "argmax of means right in {by_mean}/100");
        assert!(by_recommend >= 95, "recommend right in {by_recommend}/100");
    }

    #[test]
    fn ugapeb_equal_arms_are_pulled_evenly() {
        // All arms return 0.5 exactly (sd 0; sums of 0.5 are exact, so equal pull counts give
        // bitwise-equal means). Claim: max − min pulls ≤ 1 at every step. Induction: after the
        // K initial pulls all counts are equal. If all are equal, everything ties, J = 0 and
        // u = 1 with equal β → pull J. Otherwise the counts are T (β_lo) and T + 1 (β_hi < β_lo):
        // a most-pulled arm has B = β_hi + β_lo, a least-pulled arm has B = β_lo + max of the
        // others ≥ β_lo + β_hi, with equality only when it is the only least-pulled arm. So J
        // is a most-pulled arm — then u is a least-pulled arm with β_u > β_J and u is pulled —
        // or J is the only least-pulled arm, whose β beats u's, and J is pulled. Either way a
        // least-pulled arm is pulled. Lowest indices win ties, so this is round robin
        // 0, 1, 2, 3, 4, 0, …: n = 152 ends at [31, 31, 30, 30, 30].
        let n = 152;
        let a = exploration_a(n, 5, 1.0, 0.5);
        let mut g = UGapEb::new();
        let mut arms = Arms::new(5);
        for i in 0..n {
            let k = g.select(&arms.pulls, &arms.means(), 1.0, a);
            assert_eq!(k, i as usize % 5, "round robin at pull {i}");
            arms.push(k, 0.5);
            let spread = arms.pulls.iter().max().unwrap() - arms.pulls.iter().min().unwrap();
            assert!(spread <= 1, "pulls {:?}", arms.pulls);
        }
        assert_eq!(arms.pulls, vec![31, 31, 30, 30, 30]);
    }
}
