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
