//! The root algorithms inside a real search (commitment on hand-built trees: the unit
//! tests of `src/planner/commit.rs`).

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::planner::{
    plan, ExplorationConstant, ObservedRange, Recommend, RootAlgorithm, Search, SearchSettings,
};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend};

/// Actions of the dynamic function.
const K: usize = 5;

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
            RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0),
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
                time_budget_ms: None,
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
