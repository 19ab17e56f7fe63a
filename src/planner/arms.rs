//! The root bandit as a strategy: which root arm each simulation pulls.
//!
//! As mctx passes its root and interior action-selection functions to the search, a
//! [`Search`](super::Search) holds one [`ArmSelector`] for the root and uses UCB1 below it.
//! A selector sees the root's arms as pull counts and mean discounted returns
//! ([`RootArms`]); with simulations in flight (W > 1) those are the virtual-loss statistics
//! ([`super::uct::virtual_means`]). The three the paper compares are here: UCB1 (plain
//! UCT), UGapEb and Successive Rejects.

use std::fmt;

use super::{successive_rejects, ugapeb, RootAlgorithm};

/// The root's arms as a bandit sees them, in action order.
#[derive(Debug, Clone, Copy)]
pub struct RootArms<'a> {
    /// Pulls of each arm (with in-flight pulls when simulations are in flight).
    pub pulls: &'a [u32],
    /// Mean discounted return of each arm (0 for an arm never pulled).
    pub means: &'a [f64],
    /// Simulations through the root (its visits, plus those in flight).
    pub total: u32,
}

/// A root arm-selection algorithm.
pub trait ArmSelector: fmt::Debug + Send {
    /// The arm the next simulation pulls; may record the round (UGapEb remembers the
    /// round whose bound was smallest for its recommendation).
    fn select(&mut self, arms: &RootArms, b: f64) -> usize;

    /// The arm the next simulation pulls while others are in flight, on virtual
    /// statistics: the same choice as [`Self::select`], without recording the round.
    fn select_in_flight(&mut self, arms: &RootArms, b: f64) -> usize {
        self.select(arms, b)
    }

    /// Whether the next choice depends on results still in flight (`pulls` counting them):
    /// a wave then ends early.
    fn waits_for_results(&self, _pulls: &[u32]) -> bool {
        false
    }

    /// The algorithm's own recommendation, if it has one (else the search recommends the
    /// arm of highest mean).
    fn recommend(&self, _means: &[f64]) -> Option<usize> {
        None
    }
}

/// The selector `root` names, for a call of `budget` simulations over `num_arms` arms.
pub fn selector(root: RootAlgorithm, num_arms: usize, budget: u32) -> Box<dyn ArmSelector> {
    match root {
        RootAlgorithm::Uct {} => Box::new(Ucb1),
        RootAlgorithm::UGapEb { epsilon } => Box::new(UGapEbSelector {
            state: ugapeb::UGapEb::new(),
            epsilon,
            budget,
        }),
        RootAlgorithm::SuccessiveRejects {} => {
            Box::new(successive_rejects::SuccessiveRejects::new(num_arms, budget))
        }
    }
}

/// UCB1, the root of plain UCT: an arm never pulled first, in action order; then the arm
/// of largest mean + b·sqrt(ln total / pulls) (the first of equals): the score loop of
/// [`super::uct::ucb1_select`] and its virtual-loss variant ([`super::uct::ucb1_best`]), so
/// UCT's trajectories do not depend on which of them chooses at the root.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ucb1;

impl ArmSelector for Ucb1 {
    fn select(&mut self, arms: &RootArms, b: f64) -> usize {
        if let Some(u) = arms.pulls.iter().position(|&n| n == 0) {
            return u;
        }
        let ln_n = libm::log(arms.total as f64);
        super::uct::ucb1_best(
            arms.pulls.iter().copied().zip(arms.means.iter().copied()),
            ln_n,
            b,
        )
    }
}

/// UGapEb (Gabillon et al. 2012) with its exploration parameter a from the call's budget.
#[derive(Debug)]
struct UGapEbSelector {
    state: ugapeb::UGapEb,
    epsilon: f64,
    budget: u32,
}

impl ArmSelector for UGapEbSelector {
    fn select(&mut self, arms: &RootArms, b: f64) -> usize {
        let a = ugapeb::exploration_a(self.budget, arms.pulls.len(), b, self.epsilon);
        self.state.select(arms.pulls, arms.means, b, a)
    }

    fn select_in_flight(&mut self, arms: &RootArms, b: f64) -> usize {
        let a = ugapeb::exploration_a(self.budget, arms.pulls.len(), b, self.epsilon);
        self.state.peek(arms.pulls, arms.means, b, a)
    }

    fn recommend(&self, _means: &[f64]) -> Option<usize> {
        self.state.recommend()
    }
}

impl ArmSelector for successive_rejects::SuccessiveRejects {
    fn select(&mut self, arms: &RootArms, _b: f64) -> usize {
        successive_rejects::SuccessiveRejects::select(self, arms.pulls, arms.means)
    }

    fn waits_for_results(&self, pulls: &[u32]) -> bool {
        self.would_reject(pulls)
    }

    fn recommend(&self, means: &[f64]) -> Option<usize> {
        Some(successive_rejects::SuccessiveRejects::recommend(
            self, means,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::super::tree::Tree;
    use super::super::uct;
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn ucb1_at_the_root_is_the_tree_policy_bit_for_bit() {
        // Random trees and in-flight counts: the selector on the root's (virtual)
        // statistics picks the child the tree's UCB1 functions pick.
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for _ in 0..2000 {
            let k = rng.gen_range(1..7);
            let mut t = Tree::new(0, k);
            t.expand(0, |a| a as u32 + 1);
            for a in 0..k {
                for _ in 0..rng.gen_range(0..4) {
                    let g = rng.gen_range(-2.0..2.0);
                    t.stats[1 + a].push(g);
                    t.stats[0].push(g);
                }
            }
            let b = rng.gen_range(0.0..3.0);
            let kids = t.children(0);
            let pulls: Vec<u32> = kids.clone().map(|c| t.stats[c as usize].visits).collect();
            let means: Vec<f64> = kids.clone().map(|c| t.stats[c as usize].mean).collect();
            let arms = RootArms {
                pulls: &pulls,
                means: &means,
                total: t.stats[0].visits,
            };
            let want = uct::ucb1_select(&t, 0, b) - kids.start;
            assert_eq!(Ucb1.select(&arms, b), want as usize);
            // In flight: virtual statistics against the virtual-loss tree policy.
            let mut pending = vec![0u32; t.len()];
            for c in kids.clone() {
                pending[c as usize] = rng.gen_range(0..3);
                pending[0] += pending[c as usize];
            }
            if pending[0] == 0 {
                continue;
            }
            let (vp, vm) = uct::virtual_means(&t, &pending, 0);
            let arms = RootArms {
                pulls: &vp,
                means: &vm,
                total: t.stats[0].visits + pending[0],
            };
            let want = uct::ucb1_select_virtual(&t, &pending, 0, b) - kids.start;
            assert_eq!(Ucb1.select_in_flight(&arms, b), want as usize);
        }
    }

    #[test]
    fn only_the_fixed_budget_algorithms_recommend() {
        let means = [0.5, 2.0, 1.0];
        assert_eq!(
            selector(RootAlgorithm::Uct {}, 3, 30).recommend(&means),
            None
        );
        let sr = selector(RootAlgorithm::SuccessiveRejects {}, 3, 30);
        assert!(sr.recommend(&means).is_some());
        // UGapEb recommends only after a recorded round.
        let mut ug = selector(RootAlgorithm::UGapEb { epsilon: 0.0 }, 3, 30);
        assert_eq!(ug.recommend(&means), None);
        let arms = RootArms {
            pulls: &[1, 1, 1],
            means: &means,
            total: 3,
        };
        ug.select(&arms, 1.0);
        assert!(ug.recommend(&means).is_some());
    }
}
