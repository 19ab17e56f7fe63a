//! The dynamic-function environment (values by hand from eq. 2) and the tree's bookkeeping.

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::planner::{
    horizon_for, plan, ExplorationConstant, ObservedRange, Recommend, RootExploration, Search,
    SearchSettings,
};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend, SimRequest};

#[test]
fn dynamic_function_matches_eq2_by_hand() {
    // (15, 15, 0): normalised (0.5, 0.5, 0); sin 0 = 0, cos 0 = 1:
    // exp(-((2.5-2)/0.7)^2) * exp(-((2.5-2-1.5)/0.7)^2) = exp(-(0.25 + 1)/0.49).
    let v = DynamicFunction::value(15.0, 15.0, 0.0);
    assert!((v - (-(0.25 + 1.0) / 0.49f64).exp()).abs() < 1e-15);
    // t = 30/48 → 24π t_n = π/2... t_n = 1/48: sin = 1, cos = 0. At x_n = 0.7 (5x−2 = 1.5),
    // y_n = 0.4 (5y−2 = 0): the bump's centre, value 1.
    let v = DynamicFunction::value(21.0, 12.0, 30.0 / 48.0);
    assert!((v - 1.0).abs() < 1e-12, "{v}");
    // (0, 0, 0): (−2/0.7)^2 + (−3.5/0.7)^2 = 8.1633 + 25.
    let v = DynamicFunction::value(0.0, 0.0, 0.0);
    assert!((v - (-(4.0 + 12.25) / 0.49f64).exp()).abs() < 1e-20);
}

#[test]
fn grid_and_start_as_reference_gives() {
    let env = DynamicFunction::new();
    let g = env.grid();
    assert_eq!(g.dims, [50, 50, 200]);
    assert_eq!(g.point(env.start()), [15.0, 15.0, 0.0]);
    let last = g.cell([49, 49, 199]);
    let p = g.point(last);
    assert!((p[0] - 29.4).abs() < 1e-12 && (p[2] - 29.85).abs() < 1e-12);
    assert_eq!(
        env.truth(env.start()),
        DynamicFunction::value(15.0, 15.0, 0.0)
    );
}

#[test]
fn transitions_at_the_edges_become_stay() {
    let env = DynamicFunction::new();
    let g = env.grid();
    // Actions: 0 stay, 1 +x, 2 −x, 3 +y, 4 −y; each advances t by one.
    let corner = g.cell([0, 0, 5]);
    assert_eq!(g.coords(g.transition(corner, 2)), [0, 0, 6]);
    assert_eq!(g.coords(g.transition(corner, 4)), [0, 0, 6]);
    assert_eq!(g.coords(g.transition(corner, 1)), [1, 0, 6]);
    assert_eq!(g.coords(g.transition(corner, 3)), [0, 1, 6]);
    let far = g.cell([49, 49, 7]);
    assert_eq!(g.coords(g.transition(far, 1)), [49, 49, 8]);
    assert_eq!(g.coords(g.transition(far, 3)), [49, 49, 8]);
    assert_eq!(g.coords(g.transition(far, 2)), [48, 49, 8]);
    // Past the last time slice nothing can move: the cell is kept.
    let end = g.cell([10, 10, 199]);
    assert_eq!(g.transition(end, 1), end);
}

#[test]
fn horizon_is_24_for_the_paper_discount() {
    // 0.8^23 = 0.00590 >= 0.005, 0.8^24 = 0.00472 < 0.005.
    assert_eq!(horizon_for(0.8, 0.005), 24);
    assert_eq!(horizon_for(0.5, 0.2), 3); // 0.5^2 = 0.25, 0.5^3 = 0.125
}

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
            RewardSpec {
                kind: RewardKind::MeanPlusCStd,
                c: 10.0,
            },
        )
        .unwrap();
    be.observe(b, env.start(), env.truth(env.start())).unwrap();
    let settings = SearchSettings {
        gamma: 0.8,
        horizon: 24,
        exploration: ExplorationConstant::Observed,
        root: RootExploration::Uct,
        recommend: Recommend::Mean,
        rollouts_per_leaf: 1,
        simulations_per_wave: 1,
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
