//! Successive Rejects (Audibert & Bubeck 2010), fixed-budget best-arm identification for
//! the root's arms.
//!
//! Chosen for being parameter-free: unlike UCB1 and UGapEb it needs no range b, only the
//! budget n. The K arms are pulled in K − 1 phases of growing length; after each phase
//! the arm with the lowest mean is dropped, so the pulls concentrate on the contenders.

/// Phase lengths [n_1, …, n_{K−1}], n_k = ⌈(n − K) / (logbar(K)·(K + 1 − k))⌉ with
/// logbar(K) = ½ + Σ_{i=2..K} 1/i (and n_0 = 0): the pulls each surviving arm has after
/// phase k.
///
/// The whole schedule costs n_1 + … + n_{K−1} + n_{K−1} pulls (phase k brings K + 1 − k
/// survivors from n_{k−1} to n_k), which is at most n: each ceiling adds less than 1 to
/// (n − K)/(logbar(K)·(K + 1 − k)), whose K terms sum to exactly n − K. Zero for n ≤ K;
/// empty for K < 2.
pub fn phase_lengths(num_arms: usize, n: u32) -> Vec<u32> {
    let k_arms = num_arms as f64;
    let logbar = 0.5 + (2..=num_arms).map(|i| 1.0 / i as f64).sum::<f64>();
    let spare = (f64::from(n) - k_arms).max(0.0);
    (1..num_arms)
        .map(|k| (spare / (logbar * (num_arms + 1 - k) as f64)).ceil() as u32)
        .collect()
}

/// Successive Rejects over one planning call.
#[derive(Debug, Clone)]
pub struct SuccessiveRejects {
    /// [n_1, …, n_{K−1}]; empty in the small-budget mode (n ≤ K + 2).
    phases: Vec<u32>,
    /// Index into `phases` of the phase in progress (`phases.len()` once all are done).
    phase: usize,
    /// Arms not yet rejected, in increasing index.
    survivors: Vec<usize>,
    /// Rejected arms, in the order of rejection.
    rejected: Vec<usize>,
}

impl SuccessiveRejects {
    /// Successive Rejects for `num_arms` (K ≥ 1) arms and a budget of `n` pulls.
    ///
    /// With n ≤ K + 2 the phases would all have length 1 (or 0): every arm is pulled once
    /// and then the best by mean is pulled; no arm is rejected.
    pub fn new(num_arms: usize, n: u32) -> Self {
        assert!(num_arms > 0, "Successive Rejects needs at least one arm");
        let small_budget = u64::from(n) <= num_arms as u64 + 2;
        Self {
            phases: if small_budget {
                Vec::new()
            } else {
                phase_lengths(num_arms, n)
            },
            phase: 0,
            survivors: (0..num_arms).collect(),
            rejected: Vec::new(),
        }
    }

    /// Next arm to pull given per-arm pull counts and means (the counts are the caller's
    /// truth: one pull = one simulation through that arm).
    ///
    /// In phase k each surviving arm is brought to n_k pulls, lowest index first; when all
    /// survivors have n_k, the survivor with the lowest mean is rejected (ties: the highest
    /// index) and the next phase starts, so a rejection happens at the first `select`
    /// after its phase's last pull. Arms never pulled come first in any case. Once the
    /// phases are done — or if there are none (small budget) — the best survivor by mean
    /// is pulled, so a caller whose budget outlasts the schedule keeps pulling it.
    pub fn select(&mut self, pulls: &[u32], means: &[f64]) -> usize {
        if let Some(k) = pulls.iter().position(|&t| t == 0) {
            return k;
        }
        while let Some(&target) = self.phases.get(self.phase) {
            if let Some(&k) = self.survivors.iter().find(|&&k| pulls[k] < target) {
                return k;
            }
            // Scanning in increasing index with `<=` keeps the highest index among ties.
            let worst = (0..self.survivors.len())
                .reduce(|w, i| {
                    if means[self.survivors[i]] <= means[self.survivors[w]] {
                        i
                    } else {
                        w
                    }
                })
                .expect("a phase in progress has at least two survivors");
            self.rejected.push(self.survivors.remove(worst));
            self.phase += 1;
        }
        self.recommend(means)
    }

    /// The best survivor by mean (lowest index on ties): the single survivor once all
    /// phases are done.
    /// Whether [`Self::select`] with these pulls would end a phase (reject an arm), which
    /// needs every pull's result.
    pub fn would_reject(&self, pulls: &[u32]) -> bool {
        if pulls.contains(&0) {
            return false;
        }
        match self.phases.get(self.phase) {
            Some(&target) => self.survivors.iter().all(|&k| pulls[k] >= target),
            None => false,
        }
    }

    pub fn recommend(&self, means: &[f64]) -> usize {
        self.survivors
            .iter()
            .copied()
            .reduce(|best, k| if means[k] > means[best] { k } else { best })
            .expect("at least one arm survives")
    }

    /// Arms rejected so far, in order.
    pub fn rejected(&self) -> &[usize] {
        &self.rejected
    }
}

#[cfg(test)]
mod tests {
    // Expected numbers come from the SciPy table in REFERENCE.md or from hand calculations
    // written out beside each check.
    use super::*;
    use crate::planner::testing::Arms;

    #[test]
    fn sr_phase_lengths_by_hand() {
        // logbar(5) = 1/2 + 1/2 + 1/3 + 1/4 + 1/5 = 107/60 = 1.78333…; n − K = 145.
        // n_1 = ⌈145 / (1.78333·5)⌉ = ⌈145 / 8.91667⌉ = ⌈16.262⌉ = 17
        // n_2 = ⌈145 / (1.78333·4)⌉ = ⌈145 / 7.13333⌉ = ⌈20.327⌉ = 21
        // n_3 = ⌈145 / (1.78333·3)⌉ = ⌈145 / 5.35⌉    = ⌈27.103⌉ = 28
        // n_4 = ⌈145 / (1.78333·2)⌉ = ⌈145 / 3.56667⌉ = ⌈40.654⌉ = 41
        assert_eq!(phase_lengths(5, 150), vec![17, 21, 28, 41]);
        // Schedule cost n_1 + n_2 + n_3 + n_4 + n_4 = 17 + 21 + 28 + 41 + 41 = 148 ≤ 150.
        // logbar(3) = 1/2 + 1/2 + 1/3 = 4/3; n = 30: ⌈27/4⌉ = 7, ⌈27/(8/3)⌉ = ⌈10.125⌉ = 11.
        assert_eq!(phase_lengths(3, 30), vec![7, 11]);
        // No spare pulls: zero-length phases.
        assert_eq!(phase_lengths(5, 5), vec![0, 0, 0, 0]);
    }

    #[test]
    fn sr_full_run_rejects_worst_first_and_keeps_best() {
        // Deterministic arms with means [0.5, 0.1, 0.9, 0.3, 0.7], each reward jittered by
        // ±0.05 (alternating), so running means stay within 0.05 of the truth and the order
        // (gaps 0.2) never changes: rejection order must be 1, 3, 0, 4; survivor 2.
        let truth = [0.5, 0.1, 0.9, 0.3, 0.7];
        let n = 150;
        let mut sr = SuccessiveRejects::new(5, n);
        let mut arms = Arms::new(5);
        let mut last_rejection_after = None;
        for pulled in 0..n {
            let k = sr.select(&arms.pulls, &arms.means());
            if sr.rejected().len() == 4 && last_rejection_after.is_none() {
                last_rejection_after = Some(pulled);
            }
            let jitter = if arms.pulls[k].is_multiple_of(2) {
                0.05
            } else {
                -0.05
            };
            arms.push(k, truth[k] + jitter);
        }
        assert_eq!(sr.rejected(), &[1, 3, 0, 4]);
        assert_eq!(sr.recommend(&arms.means()), 2);
        // Each rejected arm stopped at its phase's length; the survivor got n_4 = 41 plus the
        // 150 − 148 = 2 pulls left after the schedule.
        assert_eq!(arms.pulls, vec![28, 17, 43, 21, 41]);
        // The schedule's pulls (all phases, up to the last rejection) are 148 ≤ n.
        assert_eq!(last_rejection_after, Some(148));
        // A budget that outlasts the schedule keeps pulling the survivor.
        assert_eq!(sr.select(&arms.pulls, &arms.means()), 2);
    }

    #[test]
    fn sr_ties_reject_the_highest_index() {
        // K = 3, n = 30: phases [7, 11] (see sr_phase_lengths_by_hand), equal constant rewards:
        // every rejection is a tie, so arm 2 goes first, then arm 1.
        let mut sr = SuccessiveRejects::new(3, 30);
        let mut arms = Arms::new(3);
        for _ in 0..30 {
            let k = sr.select(&arms.pulls, &arms.means());
            arms.push(k, 1.0);
        }
        assert_eq!(sr.rejected(), &[2, 1]);
        // 7 + 11 + 11 = 29 schedule pulls, one extra to the survivor.
        assert_eq!(arms.pulls, vec![12, 11, 7]);
    }

    #[test]
    fn sr_small_budget_pulls_each_once_then_the_best() {
        // n = K + 2 = 7: each arm once (in order), then the best by mean twice.
        let truth = [0.3, 0.8, 0.1, 0.5, 0.2];
        let mut sr = SuccessiveRejects::new(5, 7);
        let mut arms = Arms::new(5);
        let mut order = Vec::new();
        for _ in 0..7 {
            let k = sr.select(&arms.pulls, &arms.means());
            order.push(k);
            arms.push(k, truth[k]);
        }
        assert_eq!(order, vec![0, 1, 2, 3, 4, 1, 1]);
        assert!(sr.rejected().is_empty());
        assert_eq!(sr.recommend(&arms.means()), 1);
    }
}
