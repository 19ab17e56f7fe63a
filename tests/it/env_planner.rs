//! The tree's bookkeeping over a real backend (the environment's hand values are unit tests
//! in `src/env/dynamic.rs`).

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::planner::{
    plan, ExplorationConstant, ObservedRange, Recommend, RootAlgorithm, Search, SearchSettings,
};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend, SimRequest};

/// A backend wrapper that records every request it sees.
struct Recording {
    inner: CpuBackend,
    seen: Vec<SimRequest>,
}

impl RolloutBackend for Recording {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn open_belief(
        &mut self,
        grid: &gpomcp::env::Grid,
        hyp: Hyperparams,
        reward: RewardSpec,
    ) -> Result<gpomcp::rollout::BeliefId, gpomcp::rollout::BackendError> {
        self.inner.open_belief(grid, hyp, reward)
    }
    fn observe(
        &mut self,
        b: gpomcp::rollout::BeliefId,
        cell: u32,
        v: f64,
    ) -> Result<(), gpomcp::rollout::BackendError> {
        self.inner.observe(b, cell, v)
    }
    fn close_belief(&mut self, b: gpomcp::rollout::BeliefId) {
        self.inner.close_belief(b)
    }
    fn begin_call(&mut self, b: gpomcp::rollout::BeliefId, root: u32, depth: u32) {
        self.inner.begin_call(b, root, depth)
    }
    fn simulate(
        &mut self,
        r: &[SimRequest],
        out: &mut [Vec<f64>],
    ) -> Result<(), gpomcp::rollout::BackendError> {
        self.seen.extend_from_slice(r);
        self.inner.simulate(r, out)
    }
}

#[test]
fn tree_bookkeeping_is_consistent() {
    let env = DynamicFunction::new();
    let grid = env.grid().clone();
    let h = Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [14.0; 3],
        noise: 0.01,
    };
    let mut be = Recording {
        inner: CpuBackend::new(1),
        seen: Vec::new(),
    };
    let b = be
        .open_belief(
            &grid,
            h,
            RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0),
        )
        .unwrap();
    be.observe(b, env.start(), env.truth(env.start())).unwrap();
    let settings = SearchSettings {
        gamma: 0.8,
        horizon: 24,
        exploration: ExplorationConstant::Observed,
        root: RootAlgorithm::Uct {},
        recommend: Recommend::Mean,
        rollouts_per_leaf: 1,
        simulations_per_wave: 1,
        time_budget_ms: None,
    };
    for (budget, max_depth) in [(150u32, 199u32), (37, 5)] {
        be.seen.clear();
        let mut s = Search::new(
            &grid,
            settings,
            b,
            7,
            0,
            env.start(),
            budget,
            max_depth,
            ObservedRange::default(),
        );
        plan(&mut s, &grid, &mut be).unwrap();
        let t = &s.tree;
        assert_eq!(s.simulations(), budget);
        assert_eq!(be.seen.len(), budget as usize);
        assert_eq!(t.stats[0].visits, budget, "root visits = simulations");
        let depth = max_depth.min(24) as usize;
        for req in &be.seen {
            assert_eq!(
                req.num_steps(),
                depth,
                "every simulation spans the horizon exactly"
            );
        }
        // The root is expanded before the first simulation, so its visits are exactly its
        // children's. Every other expanded node's visits = its children's + the one
        // simulation that expanded it (and ended there, in a rollout).
        for i in 0..t.len() as u32 {
            let own = t.stats[i as usize].visits;
            let kids: u32 = t.children(i).map(|c| t.stats[c as usize].visits).sum();
            if i == 0 {
                assert_eq!(own, kids);
            } else if t.is_expanded(i) {
                assert_eq!(own, kids + 1, "node {i}");
            }
            assert!(t.depth[i as usize] as usize <= depth);
        }
        // Every simulation adds K nodes until depth-limited leaves appear.
        assert!(t.len() <= 1 + 5 * (budget as usize + 1));
        let best = s.best_action();
        let means: Vec<f64> = t.children(0).map(|c| t.stats[c as usize].mean).collect();
        let max = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(means[best], max);
    }
}
