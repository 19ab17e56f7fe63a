//! POMCP over the GP belief: one fresh tree per planning call.
//!
//! A [`Search`] is a state machine — [`Search::next_request`] descends the tree and emits
//! one simulation, [`Search::backup`] takes that simulation's rewards — so one search can
//! run alone ([`plan`]) or in lockstep with many others that share one batched backend.

pub mod adaptive;
pub mod allocation;
pub mod arms;
pub mod baselines;
pub mod commit;
pub mod commit_stats;
pub mod successive_rejects;
pub mod tree;
pub mod uct;
pub mod ugapeb;

use serde::{Deserialize, Serialize};

use crate::env::{CellId, Grid};
use crate::limits::LimitError;
use crate::rollout::{rng, BeliefId, RolloutBackend, SimRequest};
use tree::Tree;

/// The exploration constant b of UCB1 (C = b).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum ExplorationConstant {
    /// A fixed value, as the published code uses (measured in earlier runs).
    Fixed(f64),
    /// The running range (max − min) of the discounted returns seen so far in the episode
    /// (see [`ObservedRange`]).
    Observed,
}

/// The running range of discounted root returns over an episode.
///
/// It starts empty; while fewer than two distinct returns have been seen its range is 0,
/// which costs nothing because UCB1 tries every unvisited child before using the bonus,
/// and the first planning call's first K simulations already give K returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedRange {
    pub min: f64,
    pub max: f64,
}

impl Default for ObservedRange {
    fn default() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl ObservedRange {
    pub fn push(&mut self, g: f64) {
        self.min = self.min.min(g);
        self.max = self.max.max(g);
    }

    /// max − min, or 0 before any return.
    pub fn range(&self) -> f64 {
        if self.max >= self.min {
            self.max - self.min
        } else {
            0.0
        }
    }
}

/// Which bandit algorithm chooses the root's arms (UCB1 is used below the root).
///
/// In a config: `root_algorithm = { algorithm = "uct" | "ugapeb" | "successive_rejects" }`
/// (UGapEb with its `epsilon`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algorithm", rename_all = "snake_case", deny_unknown_fields)]
pub enum RootAlgorithm {
    /// UCB1 with C = b, as everywhere else in the tree (the baseline).
    // Variants without parameters are empty structs, not unit variants: serde ignores
    // extra keys after an internally tagged unit variant's tag even with
    // deny_unknown_fields, and `{ algorithm = "uct", epsilon = 1 }` must be an error.
    Uct {},
    /// UGapEb with the call's allocation as its fixed budget.
    #[serde(rename = "ugapeb")]
    UGapEb { epsilon: f64 },
    /// Successive Rejects, parameter-free.
    SuccessiveRejects {},
}

impl Default for RootAlgorithm {
    fn default() -> Self {
        Self::Uct {}
    }
}

impl RootAlgorithm {
    /// Checks the parameters; `key` is where they came from (`planner.root_algorithm`).
    pub fn validate(&self, key: &str) -> Result<(), LimitError> {
        match *self {
            Self::UGapEb { epsilon } if !(epsilon.is_finite() && epsilon > 0.0) => {
                Err(LimitError::new(
                    &format!("{key}.epsilon"),
                    format!("must be finite and > 0, got {epsilon}"),
                ))
            }
            _ => Ok(()),
        }
    }
}

/// How the action to execute is chosen at the root: `recommend = "mean" | "algorithm"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recommend {
    /// The root child with the highest mean return (the published code; default).
    #[default]
    Mean,
    /// The root algorithm's own recommendation (UGapEb's J at its round of least B,
    /// Successive Rejects' survivor); UCT recommends by mean.
    Algorithm,
}

/// Settings of the tree search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// Discount γ ∈ (0, 1).
    pub gamma: f64,
    /// Steps per simulation from the root, tree and rollout together.
    pub horizon: u32,
    /// b, the UCB1 constant.
    pub exploration: ExplorationConstant,
    /// The root's arm-selection algorithm.
    pub root: RootAlgorithm,
    /// How the executed action is chosen.
    pub recommend: Recommend,
    /// K: random rollouts from each new leaf, their per-step mean backed up (leaf
    /// parallelism; 1 = the paper).
    pub rollouts_per_leaf: u32,
    /// W: tree simulations handed out per wave before their backups, with a virtual loss
    /// ([`uct::ucb1_select_virtual`]; 1 = sequential POMCP, the paper).
    pub simulations_per_wave: u32,
    /// A planning call's deadline in milliseconds, checked between waves by the episode
    /// (`None`: the whole allocation, machine-independent).
    pub time_budget_ms: Option<f64>,
}

/// The horizon implied by a discount: the smallest depth d with γ^d < threshold, i.e. the
/// number of rewarded steps (γ = 0.8, threshold 0.005 → 24).
pub fn horizon_for(gamma: f64, threshold: f64) -> u32 {
    let mut d = 0u32;
    let mut g = 1.0;
    while g >= threshold && d < 10_000 {
        g *= gamma;
        d += 1;
    }
    d
}

/// One planning call in progress.
#[derive(Debug)]
pub struct Search {
    /// The tree built so far.
    pub tree: Tree,
    settings: SearchSettings,
    belief: BeliefId,
    seed: u64,
    call: u32,
    budget: u32,
    done: u32,
    max_depth: u32,
    observed: ObservedRange,
    /// The root's arm-selection algorithm (UCB1 below the root).
    root: Box<dyn arms::ArmSelector>,
    /// Nodes of each simulation in flight (root first), in the order handed out.
    in_flight: Vec<Vec<u32>>,
    /// Per node: simulations in flight through it (the virtual loss's count).
    pending: Vec<u32>,
    /// Simulations handed out so far (≥ `done`).
    emitted: u32,
}

impl Search {
    /// A search from `root` with `budget` simulations; each simulation spans at most
    /// `max_depth` steps (the horizon, shortened to the steps the episode has left).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        grid: &Grid,
        settings: SearchSettings,
        belief: BeliefId,
        seed: u64,
        call: u32,
        root: CellId,
        budget: u32,
        max_depth: u32,
        observed: ObservedRange,
    ) -> Self {
        let k = grid.num_actions();
        let mut tree = Tree::new(root, k);
        // The root is expanded up front, so every one of the `budget` simulations is a
        // pull of a root arm: the fixed-budget algorithms get exactly their budget.
        tree.expand(0, |a| grid.transition(root, a));
        Self {
            tree,
            root: arms::selector(settings.root, k, budget),
            settings,
            belief,
            seed,
            call,
            budget,
            done: 0,
            max_depth: max_depth.min(settings.horizon),
            observed,
            in_flight: Vec::new(),
            pending: Vec::new(),
            emitted: 0,
        }
    }

    /// The current value of b.
    pub fn exploration_constant(&self) -> f64 {
        match self.settings.exploration {
            ExplorationConstant::Fixed(b) => b,
            ExplorationConstant::Observed => self.observed.range(),
        }
    }

    /// Whether every simulation of the budget has been backed up.
    pub fn is_done(&self) -> bool {
        self.done >= self.budget
    }

    /// Simulations backed up so far.
    pub fn simulations(&self) -> u32 {
        self.done
    }

    /// The call's simulation budget (its allocation).
    pub fn budget(&self) -> u32 {
        self.budget
    }

    /// The episode's return range after this search (to hand to the next one).
    pub fn observed(&self) -> ObservedRange {
        self.observed
    }

    /// Hands out the next wave: up to W simulations (each K requests, appended to `out`)
    /// descended with the in-flight ones counted by the virtual loss; returns how many
    /// simulations it handed out (0 once the budget is spent). Call [`Self::backup_wave`]
    /// with their rewards before the next wave.
    ///
    /// A wave ends early where Successive Rejects would have to reject an arm on
    /// results still in flight, so its phases never see virtual returns.
    pub fn next_wave(&mut self, grid: &Grid, out: &mut Vec<SimRequest>) -> u32 {
        debug_assert!(self.in_flight.is_empty(), "back up the previous wave first");
        let w = self.settings.simulations_per_wave.max(1);
        let mut n = 0;
        while n < w && self.emitted < self.budget {
            if n > 0 && self.root_waits_for_results() {
                break;
            }
            self.descend(grid, out);
            n += 1;
        }
        n
    }

    /// Whether the root algorithm's next choice depends on results still in flight.
    fn root_waits_for_results(&self) -> bool {
        let pulls: Vec<u32> = self
            .tree
            .children(0)
            .map(|c| self.tree.stats[c as usize].visits + self.pending_of(c))
            .collect();
        self.root.waits_for_results(&pulls)
    }

    fn pending_of(&self, node: u32) -> u32 {
        self.pending.get(node as usize).copied().unwrap_or(0)
    }

    /// One simulation: descend (UCB1 with the virtual loss), expand the new leaf, emit K
    /// requests.
    fn descend(&mut self, grid: &Grid, out: &mut Vec<SimRequest>) {
        let b = self.exploration_constant();
        let mut node = 0u32;
        let mut path = vec![self.tree.cell[0]];
        let mut nodes = vec![0u32];
        while (self.tree.depth[node as usize] as u32) < self.max_depth {
            if !self.tree.is_expanded(node) {
                let cell = self.tree.cell[node as usize];
                self.tree.expand(node, |a| grid.transition(cell, a));
                break;
            }
            node = if node == 0 {
                self.select_root(b)
            } else {
                uct::ucb1_select_virtual(&self.tree, &self.pending, node, b)
            };
            path.push(self.tree.cell[node as usize]);
            nodes.push(node);
        }
        if self.settings.simulations_per_wave > 1 {
            self.pending.resize(self.tree.len(), 0);
            for &n in &nodes {
                self.pending[n as usize] += 1;
            }
        }
        let rollout_depth = self.max_depth - self.tree.depth[node as usize] as u32;
        let k = self.settings.rollouts_per_leaf.max(1);
        for r in 0..k {
            out.push(SimRequest {
                belief: self.belief.0,
                path: path.clone(),
                rollout_depth,
                // K = 1 keys simulation s by s, as the paper's sequential search does.
                key: rng::rollout_key(self.seed, self.call, self.emitted * k + r),
            });
        }
        self.in_flight.push(nodes);
        self.emitted += 1;
    }

    /// The root arm the root algorithm pulls next.
    fn select_root(&mut self, b: f64) -> u32 {
        let kids = self.tree.children(0);
        let first = kids.start;
        let in_flight = self.pending_of(0);
        let arm = if in_flight > 0 {
            // In-flight pulls count as pulls with the virtual loss's return
            // ([`uct::virtual_means`]); UGapEb does not record this round for its
            // recommendation (its rounds are the waves' first choices).
            let (pulls, means) = uct::virtual_means(&self.tree, &self.pending, 0);
            let arms = arms::RootArms {
                pulls: &pulls,
                means: &means,
                total: self.tree.stats[0].visits + in_flight,
            };
            self.root.select_in_flight(&arms, b)
        } else {
            let pulls: Vec<u32> = kids
                .clone()
                .map(|c| self.tree.stats[c as usize].visits)
                .collect();
            let means: Vec<f64> = kids
                .clone()
                .map(|c| self.tree.stats[c as usize].mean)
                .collect();
            let arms = arms::RootArms {
                pulls: &pulls,
                means: &means,
                total: self.tree.stats[0].visits,
            };
            self.root.select(&arms, b)
        };
        first + arm as u32
    }

    /// Backs up a wave: `rewards` holds the per-step rewards of the requests
    /// [`Self::next_wave`] appended, in order (K per simulation). Each simulation's K
    /// reward vectors are averaged step by step (in order, then divided by K); each node
    /// on its path receives the discounted return from its own step onward; the root
    /// receives the whole discounted return.
    pub fn backup_wave(&mut self, rewards: &[Vec<f64>]) {
        let k = self.settings.rollouts_per_leaf.max(1) as usize;
        assert_eq!(
            rewards.len(),
            self.in_flight.len() * k,
            "K results per simulation"
        );
        let sims = std::mem::take(&mut self.in_flight);
        let mut mean = Vec::new();
        for (s, nodes) in sims.iter().enumerate() {
            let group = &rewards[s * k..(s + 1) * k];
            let r: &[f64] = if k == 1 {
                &group[0]
            } else {
                mean.clear();
                mean.extend_from_slice(&group[0]);
                for g in &group[1..] {
                    for (m, x) in mean.iter_mut().zip(g) {
                        *m += x;
                    }
                }
                for m in mean.iter_mut() {
                    *m /= k as f64;
                }
                &mean
            };
            self.backup_one(nodes, r);
            if !self.pending.is_empty() {
                for &n in nodes {
                    self.pending[n as usize] -= 1;
                }
            }
        }
    }

    fn backup_one(&mut self, nodes: &[u32], rewards: &[f64]) {
        let gamma = self.settings.gamma;
        let tree_steps = nodes.len() - 1;
        // Discounted return from step j onward, computed back to front; only the returns
        // at tree depths are kept.
        let mut g = 0.0;
        let mut at_depth = vec![0.0; tree_steps + 1];
        for j in (0..rewards.len()).rev() {
            g = rewards[j] + gamma * g;
            if j < tree_steps {
                at_depth[j + 1] = g;
            }
        }
        at_depth[0] = g;
        for (k, &node) in nodes.iter().enumerate() {
            self.tree.stats[node as usize].push(at_depth[k]);
        }
        self.observed.push(g);
        self.done += 1;
    }

    /// The action to execute: the root child with the highest mean return, or the root
    /// algorithm's recommendation when the settings ask for it.
    pub fn best_action(&self) -> usize {
        let by_mean = || {
            self.tree
                .best_child_by_mean(0)
                .map_or(0, |c| self.tree.action[c as usize] as usize)
        };
        match self.settings.recommend {
            Recommend::Mean => by_mean(),
            Recommend::Algorithm => {
                let means: Vec<f64> = self
                    .tree
                    .children(0)
                    .map(|c| self.tree.stats[c as usize].mean)
                    .collect();
                self.root.recommend(&means).unwrap_or_else(by_mean)
            }
        }
    }
}

/// One root arm after a planning call: how often it was pulled and its mean discounted
/// return.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct RootArm {
    pub action: u32,
    pub visits: u32,
    pub mean: f64,
}

/// What a finished search decided: the committed actions (the first is the one to
/// execute now) with their test statistics, and the root's statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutput {
    pub commitment: commit::Commitment,
    /// Simulations the search backed up.
    pub simulations: u32,
    /// Root arms in action order.
    pub root: Vec<RootArm>,
    /// The episode's return range after this search (to hand to the next one).
    pub observed: ObservedRange,
}

impl Search {
    /// Ends the search: the recommended action, the actions `rule` commits to beyond it
    /// (at most `max_steps` in all), and the root's statistics.
    pub fn finish(self, rule: commit::PlanCommitment, max_steps: u32) -> PlanOutput {
        let commitment = commit::plan_commitment(
            &self.tree,
            rule,
            self.best_action(),
            max_steps,
            self.exploration_constant(),
        );
        let tree = &self.tree;
        let root = tree
            .children(0)
            .map(|i| RootArm {
                action: tree.action[i as usize] as u32,
                visits: tree.stats[i as usize].visits,
                mean: tree.stats[i as usize].mean,
            })
            .collect();
        PlanOutput {
            commitment,
            simulations: self.done,
            root,
            observed: self.observed,
        }
    }
}

/// Runs one search to completion on its own, one wave per backend call.
pub fn plan(
    search: &mut Search,
    grid: &Grid,
    backend: &mut dyn RolloutBackend,
) -> Result<(), crate::rollout::BackendError> {
    let mut reqs = Vec::new();
    let mut out = Vec::new();
    loop {
        reqs.clear();
        if search.next_wave(grid, &mut reqs) == 0 {
            return Ok(());
        }
        out.resize_with(reqs.len(), Vec::new);
        backend.simulate(&reqs, &mut out[..reqs.len()])?;
        search.backup_wave(&out[..reqs.len()]);
    }
}

/// Helpers of the planner's unit tests (the bandit and statistics modules share them).
#[cfg(test)]
pub(crate) mod testing {
    /// Per-arm pull counts and running means, as the tree keeps them for the root's children.
    pub struct Arms {
        pub pulls: Vec<u32>,
        pub sums: Vec<f64>,
    }

    impl Arms {
        pub fn new(k: usize) -> Self {
            Self {
                pulls: vec![0; k],
                sums: vec![0.0; k],
            }
        }

        pub fn means(&self) -> Vec<f64> {
            self.pulls
                .iter()
                .zip(&self.sums)
                .map(|(&n, &s)| if n == 0 { 0.0 } else { s / f64::from(n) })
                .collect()
        }

        pub fn push(&mut self, k: usize, reward: f64) {
            self.pulls[k] += 1;
            self.sums[k] += reward;
        }
    }

    /// |got − want| ≤ tol, saying what was compared.
    pub fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
        assert!(
            (got - want).abs() <= tol,
            "{what}: got {got}, want {want} (tolerance {tol})"
        );
    }

    /// |got − want| ≤ rel · |want|: for reference values of any magnitude.
    pub fn assert_close_rel(got: f64, want: f64, rel: f64, what: &str) {
        assert!(
            (got - want).abs() <= rel * want.abs(),
            "{what}: got {got:e}, want {want:e} (relative tolerance {rel:e})"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizon_is_24_for_the_paper_discount() {
        // 0.8^23 = 0.00590 >= 0.005, 0.8^24 = 0.00472 < 0.005.
        assert_eq!(horizon_for(0.8, 0.005), 24);
        assert_eq!(horizon_for(0.5, 0.2), 3); // 0.5^2 = 0.25, 0.5^3 = 0.125
    }
}
