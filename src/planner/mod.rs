//! POMCP over the GP belief: one fresh tree per planning call.
//!
//! A [`Search`] is a state machine — [`Search::next_request`] descends the tree and emits
//! one simulation, [`Search::backup`] takes that simulation's rewards — so one search can
//! run alone ([`plan`]) or in lockstep with many others that share one batched backend.

pub mod allocation;
pub mod baselines;
pub mod commit;
pub mod commit_stats;
pub mod successive_rejects;
pub mod tree;
pub mod uct;
pub mod ugapeb;

use serde::Serialize;

use crate::env::{CellId, Grid};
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RootExploration {
    /// UCB1 with C = b, as everywhere else in the tree (the baseline).
    Uct,
    /// UGapEb with the call's allocation as its fixed budget.
    UGapEb { epsilon: f64 },
    /// Successive Rejects, parameter-free.
    SuccessiveRejects,
}

/// How the action to execute is chosen at the root.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Recommend {
    /// The root child with the highest mean return (the published code; default).
    #[default]
    Mean,
    /// The root algorithm's own recommendation (UGapEb's J at its round of least B,
    /// Successive Rejects' survivor); UCT recommends by mean.
    Algorithm,
}

/// The state of the root algorithm during one call.
#[derive(Debug)]
enum RootState {
    Uct,
    UGapEb { state: ugapeb::UGapEb, epsilon: f64 },
    SuccessiveRejects(successive_rejects::SuccessiveRejects),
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
    pub root: RootExploration,
    /// How the executed action is chosen.
    pub recommend: Recommend,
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
    root: RootState,
    /// Nodes of the simulation in flight, root first.
    in_flight: Vec<u32>,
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
        let root_state = match settings.root {
            RootExploration::Uct => RootState::Uct,
            RootExploration::UGapEb { epsilon } => RootState::UGapEb {
                state: ugapeb::UGapEb::new(),
                epsilon,
            },
            RootExploration::SuccessiveRejects => {
                RootState::SuccessiveRejects(successive_rejects::SuccessiveRejects::new(k, budget))
            }
        };
        Self {
            tree,
            root: root_state,
            settings,
            belief,
            seed,
            call,
            budget,
            done: 0,
            max_depth: max_depth.min(settings.horizon),
            observed,
            in_flight: Vec::new(),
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

    /// The episode's return range after this search (to hand to the next one).
    pub fn observed(&self) -> ObservedRange {
        self.observed
    }

    /// Descends the tree (UCB1), expands the new leaf and returns its simulation request;
    /// `None` once the budget is spent. Call [`Self::backup`] before the next request.
    pub fn next_request(&mut self, grid: &Grid) -> Option<SimRequest> {
        if self.is_done() {
            return None;
        }
        debug_assert!(
            self.in_flight.is_empty(),
            "backup the previous simulation first"
        );
        let b = self.exploration_constant();
        let mut node = 0u32;
        let mut path = vec![self.tree.cell[0]];
        self.in_flight.push(0);
        while (self.tree.depth[node as usize] as u32) < self.max_depth {
            if !self.tree.is_expanded(node) {
                let cell = self.tree.cell[node as usize];
                self.tree.expand(node, |a| grid.transition(cell, a));
                break;
            }
            node = if node == 0 {
                self.select_root(b)
            } else {
                uct::ucb1_select(&self.tree, node, b)
            };
            path.push(self.tree.cell[node as usize]);
            self.in_flight.push(node);
        }
        let rollout_depth = self.max_depth - self.tree.depth[node as usize] as u32;
        Some(SimRequest {
            belief: self.belief.0,
            path,
            rollout_depth,
            key: rng::rollout_key(self.seed, self.call, self.done),
        })
    }

    /// The root arm the root algorithm pulls next.
    fn select_root(&mut self, b: f64) -> u32 {
        let kids = self.tree.children(0);
        let first = kids.start;
        let pulls: Vec<u32> = kids
            .clone()
            .map(|c| self.tree.stats[c as usize].visits)
            .collect();
        let means: Vec<f64> = kids
            .clone()
            .map(|c| self.tree.stats[c as usize].mean)
            .collect();
        let arm = match &mut self.root {
            RootState::Uct => return uct::ucb1_select(&self.tree, 0, b),
            RootState::UGapEb { state, epsilon } => {
                let a = ugapeb::exploration_a(self.budget, pulls.len(), b, *epsilon);
                state.select(&pulls, &means, b, a)
            }
            RootState::SuccessiveRejects(sr) => sr.select(&pulls, &means),
        };
        first + arm as u32
    }

    /// Backs up the per-step rewards of the simulation in flight: each node on its path
    /// receives the discounted return from its own step onward; the root receives the
    /// whole discounted return.
    pub fn backup(&mut self, rewards: &[f64]) {
        let gamma = self.settings.gamma;
        let tree_steps = self.in_flight.len() - 1;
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
        for (k, &node) in self.in_flight.iter().enumerate() {
            self.tree.stats[node as usize].push(at_depth[k]);
        }
        self.observed.push(g);
        self.in_flight.clear();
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
        match (self.settings.recommend, &self.root) {
            (Recommend::Mean, _) | (_, RootState::Uct) => by_mean(),
            (Recommend::Algorithm, RootState::UGapEb { state, .. }) => {
                state.recommend().unwrap_or_else(by_mean)
            }
            (Recommend::Algorithm, RootState::SuccessiveRejects(sr)) => {
                let means: Vec<f64> = self
                    .tree
                    .children(0)
                    .map(|c| self.tree.stats[c as usize].mean)
                    .collect();
                sr.recommend(&means)
            }
        }
    }
}

/// Runs one search to completion on its own, one simulation per backend call.
pub fn plan(search: &mut Search, grid: &Grid, backend: &mut dyn RolloutBackend) {
    let mut out = vec![Vec::new()];
    while let Some(req) = search.next_request(grid) {
        backend.simulate(std::slice::from_ref(&req), &mut out);
        search.backup(&out[0]);
    }
}
