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
