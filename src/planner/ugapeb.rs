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
