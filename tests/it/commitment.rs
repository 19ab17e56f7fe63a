//! Plan commitment on hand-built trees, and the root algorithms inside a real search.

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::planner::commit::{plan_commitment, PlanCommitment};
use gpomcp::planner::tree::Tree;
use gpomcp::planner::{
    plan, ExplorationConstant, ObservedRange, Recommend, RootAlgorithm, Search, SearchSettings,
};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend};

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

#[test]
fn root_algorithms_spend_exactly_the_budget_on_root_arms() {
    let env = DynamicFunction::new();
    let grid = env.grid().clone();
    let h = Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [14.0; 3],
        noise: 0.01,
    };
    let mut be = CpuBackend::new(1);
    let b = be
        .open_belief(
            &grid,
            h,
            RewardSpec {
                kind: RewardKind::MeanPlusCStd,
                c: 10.0,
            },
        )
        .unwrap();
    be.observe(b, env.start(), env.truth(env.start())).unwrap();
    for root in [
        RootAlgorithm::Uct {},
        RootAlgorithm::UGapEb { epsilon: 10.0 },
        RootAlgorithm::SuccessiveRejects {},
    ] {
        for recommend in [Recommend::Mean, Recommend::Algorithm] {
            let settings = SearchSettings {
                gamma: 0.8,
                horizon: 24,
                exploration: ExplorationConstant::Observed,
                root,
                recommend,
                rollouts_per_leaf: 1,
                simulations_per_wave: 1,
            };
            let mut s = Search::new(
                &grid,
                settings,
                b,
                1,
                0,
                env.start(),
                150,
                199,
                ObservedRange::default(),
            );
            plan(&mut s, &grid, &mut be).unwrap();
            let root_pulls: u32 = s
                .tree
                .children(0)
                .map(|c| s.tree.stats[c as usize].visits)
                .sum();
            assert_eq!(root_pulls, 150, "{root:?}");
            assert_eq!(s.tree.stats[0].visits, 150);
            assert!(s.best_action() < K);
        }
    }
}
