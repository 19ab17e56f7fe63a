//! Plan commitment: how many planned actions to execute from one tree before replanning.
//!
//! Walk down from the root along the best-by-mean actions. The first action is always
//! taken; each further one only if the policy is confident at that node. The walk stops at
//! a node whose children were never visited (only expanded for a rollout), at the
//! horizon, or at the end of the episode's budget.

use serde::{Deserialize, Serialize};

use super::commit_stats::{ugapec_check, welch_ttest};
use super::tree::Tree;
use crate::limits::LimitError;

/// The commitment policy. In a config:
/// `commitment = { kind = "first" | "fixed" | "ttest" | "ugapec", ... }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlanCommitment {
    /// Execute the first action only (the baseline).
    // An empty struct, not a unit variant, so that extra keys are an error (see
    // `RootAlgorithm`).
    First {},
    /// Execute up to `k` actions regardless of the statistics.
    Fixed { k: u32 },
    /// Continue while a two-sided Welch t-test of the best vs the second-best action (by
    /// mean) at the node gives p < `p`; the node needs at least K + 1 visits. NaN stops.
    #[serde(rename = "ttest")]
    TTest { p: f64 },
    /// Continue while UGapEc is confident at the node: B_J < `epsilon` at level `delta`
    /// (`delta` 0.1 when left out).
    #[serde(rename = "ugapec")]
    UGapEc {
        epsilon: f64,
        #[serde(default = "default_delta")]
        delta: f64,
    },
}

fn default_delta() -> f64 {
    0.1
}

impl Default for PlanCommitment {
    fn default() -> Self {
        Self::First {}
    }
}

impl PlanCommitment {
    /// Checks the parameters; `key` is where they came from (`planner.commitment`).
    pub fn validate(&self, key: &str) -> Result<(), LimitError> {
        let bad =
            |name: &str, message: String| Err(LimitError::new(&format!("{key}.{name}"), message));
        match *self {
            Self::Fixed { k: 0 } => bad("k", "must be >= 1, got 0".into()),
            Self::TTest { p } if !(p > 0.0 && p < 1.0) => {
                bad("p", format!("must lie in (0, 1), got {p}"))
            }
            Self::UGapEc { epsilon, .. } if !(epsilon.is_finite() && epsilon > 0.0) => {
                bad("epsilon", format!("must be finite and > 0, got {epsilon}"))
            }
            Self::UGapEc { delta, .. } if !(delta > 0.0 && delta < 1.0) => {
                bad("delta", format!("must lie in (0, 1), got {delta}"))
            }
            _ => Ok(()),
        }
    }
}

/// What a planning call committed to.
#[derive(Debug, Clone, PartialEq)]
pub struct Commitment {
    /// Actions to execute, in order (at least one).
    pub actions: Vec<usize>,
    /// The statistic tested at each level below the root, in order: the p-value of the
    /// t-test or UGapEc's B_J (empty for `First` and `Fixed`).
    pub tests: Vec<f64>,
}

/// The second-best visited child of `node` by mean, given the best.
fn second_best(tree: &Tree, node: u32, best: u32) -> Option<u32> {
    let mut second: Option<u32> = None;
    for c in tree.children(node) {
        let s = &tree.stats[c as usize];
        if c == best || s.visits == 0 {
            continue;
        }
        if second.is_none_or(|b| s.mean > tree.stats[b as usize].mean) {
            second = Some(c);
        }
    }
    second
}

/// Applies `policy` to a finished tree. `first_action` is the action the root's
/// recommendation chose; at most `max_steps` actions are committed (the horizon or the
/// budget left, whichever is smaller); `b` is the search's exploration constant (UGapEc).
pub fn plan_commitment(
    tree: &Tree,
    policy: PlanCommitment,
    first_action: usize,
    max_steps: u32,
    b: f64,
) -> Commitment {
    let mut out = Commitment {
        actions: vec![first_action],
        tests: Vec::new(),
    };
    let Some(mut node) = tree.children(0).nth(first_action) else {
        return out;
    };
    let k = tree.num_actions as u32;
    while (out.actions.len() as u32) < max_steps {
        let Some(best) = tree.best_child_by_mean(node) else {
            break; // only rollout-expanded children below
        };
        let go = match policy {
            PlanCommitment::First {} => false,
            PlanCommitment::Fixed { k } => (out.actions.len() as u32) < k,
            PlanCommitment::TTest { p } => {
                if tree.stats[node as usize].visits < k + 1 {
                    false
                } else {
                    let pv = match second_best(tree, node, best) {
                        Some(s) => {
                            let (a, c) = (&tree.stats[best as usize], &tree.stats[s as usize]);
                            welch_ttest(
                                a.mean,
                                a.sample_var(),
                                a.visits,
                                c.mean,
                                c.sample_var(),
                                c.visits,
                            )
                            .p
                        }
                        None => f64::NAN,
                    };
                    out.tests.push(pv);
                    pv < p // false for NaN
                }
            }
            PlanCommitment::UGapEc { epsilon, delta } => {
                let kids = tree.children(node);
                let pulls: Vec<u32> = kids
                    .clone()
                    .map(|c| tree.stats[c as usize].visits)
                    .collect();
                let means: Vec<f64> = kids.map(|c| tree.stats[c as usize].mean).collect();
                let (bound, confident) = ugapec_check(&pulls, &means, b, delta, epsilon);
                out.tests.push(bound);
                confident
            }
        };
        if !go {
            break;
        }
        out.actions.push(tree.action[best as usize] as usize);
        node = best;
    }
    out
}

/// Commitment on hand-built trees (moved from tests/it/commitment.rs).
#[cfg(test)]
mod tests {
    use super::*;

    const K: usize = 5;

    /// Gives node `i` the returns `rs` (and adds them to nothing else: the tests set every
    /// node they read explicitly).
    fn set_returns(t: &mut Tree, i: u32, rs: &[f64]) {
        for &r in rs {
            t.stats[i as usize].push(r);
        }
    }

    /// A chain of `levels` expanded nodes below the root along `best` actions; at each level
    /// the `best` child gets returns around `hi` and the others around `lo`.
    fn chain(levels: usize, best: usize, hi: f64, lo: f64, n: usize) -> Tree {
        let mut t = Tree::new(0, K);
        let mut node = 0u32;
        for _ in 0..levels {
            t.expand(node, |a| a as u32);
            let kids: Vec<u32> = t.children(node).collect();
            let mut visits = 0;
            for (a, &c) in kids.iter().enumerate() {
                let centre = if a == best { hi } else { lo };
                // A deterministic spread of ±0.1 around the centre.
                let rs: Vec<f64> = (0..n)
                    .map(|j| centre + 0.1 * ((j % 3) as f64 - 1.0))
                    .collect();
                set_returns(&mut t, c, &rs);
                visits += n as u32;
            }
            t.stats[node as usize].visits = visits;
            node = kids[best];
        }
        t
    }

    #[test]
    fn ttest_commits_along_a_dominating_branch() {
        let t = chain(4, 2, 10.0, 1.0, 6);
        let c = plan_commitment(&t, PlanCommitment::TTest { p: 0.05 }, 2, 24, 1.0);
        // Levels 1..3 below the root each have K·6 = 30 ≥ K + 1 visits and a huge gap, so the
        // walk continues to the last expanded level: 4 actions, 3 tests, each p ≪ 0.05.
        assert_eq!(c.actions, vec![2, 2, 2, 2]);
        assert_eq!(c.tests.len(), 3);
        assert!(c.tests.iter().all(|&p| p < 1e-6), "{:?}", c.tests);
        // The budget caps it.
        let c = plan_commitment(&t, PlanCommitment::TTest { p: 0.05 }, 2, 2, 1.0);
        assert_eq!(c.actions.len(), 2);
    }

    #[test]
    fn ttest_with_identical_returns_commits_only_the_first_action() {
        // Best and second best have the same return lists: t = 0, p = 1.
        let t = chain(3, 0, 5.0, 5.0, 6);
        let c = plan_commitment(&t, PlanCommitment::TTest { p: 0.05 }, 0, 24, 1.0);
        assert_eq!(c.actions, vec![0]);
        assert_eq!(c.tests.len(), 1);
        assert!((c.tests[0] - 1.0).abs() < 1e-12, "{:?}", c.tests);
    }

    #[test]
    fn ttest_needs_k_plus_one_visits_and_stops_on_nan() {
        // One return per child: 5 visits < K + 1 = 6, no test is made.
        let t = chain(3, 1, 10.0, 1.0, 1);
        let c = plan_commitment(&t, PlanCommitment::TTest { p: 0.05 }, 1, 24, 1.0);
        assert_eq!(c.actions, vec![1]);
        assert!(c.tests.is_empty());
        // Constant returns (zero variance on both sides): p is NaN, which stops.
        let mut t = Tree::new(0, K);
        t.expand(0, |a| a as u32);
        t.expand(1, |a| a as u32);
        for c in t.children(1) {
            set_returns(&mut t, c, &[3.0, 3.0]);
        }
        t.stats[1].visits = 10;
        let c = plan_commitment(&t, PlanCommitment::TTest { p: 0.05 }, 0, 24, 1.0);
        assert_eq!(c.actions, vec![0]);
        assert!(c.tests[0].is_nan());
    }

    #[test]
    fn fixed_commitment_stops_at_the_budget_and_at_unvisited_children() {
        let t = chain(3, 4, 2.0, 1.0, 2);
        // k = 5 but the tree has 3 visited levels: the walk ends there.
        let c = plan_commitment(&t, PlanCommitment::Fixed { k: 5 }, 4, 24, 1.0);
        assert_eq!(c.actions, vec![4, 4, 4]);
        // k = 5 but only 2 steps of budget are left.
        let c = plan_commitment(&t, PlanCommitment::Fixed { k: 5 }, 4, 2, 1.0);
        assert_eq!(c.actions, vec![4, 4]);
        let c = plan_commitment(&t, PlanCommitment::Fixed { k: 2 }, 4, 24, 1.0);
        assert_eq!(c.actions, vec![4, 4]);
        let c = plan_commitment(&t, PlanCommitment::First {}, 4, 24, 1.0);
        assert_eq!(c.actions, vec![4]);
    }

    #[test]
    fn ugapec_commits_only_when_confident() {
        // 6 pulls per arm, t = 30, K = 5, δ = 0.1, b = 1:
        // β = sqrt(0.5·ln(4·5·30³/0.1)/6) = sqrt(0.5·15.5049/6) = 1.13669 for every arm.
        // B_J = (U of the runner-up) − L_J = (lo + β) − (hi − β) = lo − hi + 2β.
        let beta = (0.5 * (4.0f64 * 5.0 * 27_000.0 / 0.1).ln() / 6.0).sqrt();
        let t = chain(2, 3, 10.0, 1.0, 6);
        let c = plan_commitment(
            &t,
            PlanCommitment::UGapEc {
                epsilon: 5.0,
                delta: 0.1,
            },
            3,
            24,
            1.0,
        );
        assert_eq!(c.actions, vec![3, 3]);
        assert!(
            (c.tests[0] - (1.0 - 10.0 + 2.0 * beta)).abs() < 1e-9,
            "{:?}",
            c.tests
        );
        // Gap 0.5: B_J = 2β − 0.5 ≈ 1.77 > ε = 1, not confident.
        let t = chain(2, 3, 1.5, 1.0, 6);
        let c = plan_commitment(
            &t,
            PlanCommitment::UGapEc {
                epsilon: 1.0,
                delta: 0.1,
            },
            3,
            24,
            1.0,
        );
        assert_eq!(c.actions, vec![3]);
        assert!((c.tests[0] - (2.0 * beta - 0.5)).abs() < 1e-9);
    }
}
