//! One planning call of 150 simulations (horizon 24) on the dynamic function, with n = 20,
//! 100 and 200 real samples in the GP.
//!
//! `cold`: the per-cell cache starts empty (every cell's v = L⁻¹k is solved, O(n²) each);
//! `warm`: the same call repeated, so only the per-simulation path work remains. An episode
//! sits between the two: the cells around the robot stay cached from call to call.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::planner::{
    plan, ExplorationConstant, ObservedRange, Recommend, RootAlgorithm, Search, SearchSettings,
};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::{rng, BeliefId, RewardKind, RewardSpec, RolloutBackend};

fn hyp() -> Hyperparams {
    Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [14.0; 3],
        noise: 0.01,
    }
}

/// A backend whose belief holds `n` samples at keyed random cells of the first 150 time
/// slices; the root is the centre at t index 150, so every simulation has its full 24 steps
/// of room on the 200-slice grid whatever n is.
fn setup(env: &DynamicFunction, n: usize) -> (CpuBackend, BeliefId, u32) {
    let grid = env.grid();
    let mut be = CpuBackend::new(1);
    let b = be
        .open_belief(
            grid,
            hyp(),
            RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0),
        )
        .unwrap();
    for i in 0..n as u32 {
        let r = |salt: u32, m: u32| rng::pcg_hash(i.wrapping_mul(3).wrapping_add(salt)) % m;
        let cell = grid.cell([r(0, 50), r(1, 50), r(2, 150)]);
        be.observe(b, cell, env.truth(cell)).unwrap();
    }
    (be, b, grid.cell([25, 25, 150]))
}

fn one_call(env: &DynamicFunction, be: &mut CpuBackend, b: BeliefId, root: u32) -> usize {
    let grid = env.grid();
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
    be.begin_call(b, root, 24);
    let mut s = Search::new(
        grid,
        settings,
        b,
        0,
        0,
        root,
        150,
        24,
        ObservedRange::default(),
    );
    plan(&mut s, grid, be).expect("the CPU backend simulates");
    s.best_action()
}

fn planning(c: &mut Criterion) {
    let env = DynamicFunction::new();
    let mut group = c.benchmark_group("planning_call_150_sims");
    for n in [20usize, 100, 200] {
        group.bench_with_input(BenchmarkId::new("cold", n), &n, |bench, &n| {
            bench.iter_batched(
                || setup(&env, n),
                |(mut be, b, root)| one_call(&env, &mut be, b, root),
                BatchSize::LargeInput,
            )
        });
        let (mut be, b, root) = setup(&env, n);
        group.bench_with_input(BenchmarkId::new("warm", n), &n, |bench, _| {
            bench.iter(|| one_call(&env, &mut be, b, root))
        });
    }
    group.finish();
}

/// The per-core rate of the kernel that dominates a simulation: dot products of length
/// n = 200 (the v_a · v_b of kn), as a reference for the FLOP-count limit.
fn dot_rate(c: &mut Criterion) {
    let a: Vec<f64> = (0..200).map(|i| (i as f64 * 0.37).sin()).collect();
    let b: Vec<f64> = (0..200).map(|i| (i as f64 * 0.11).cos()).collect();
    c.bench_function("dot_200 (400 flops)", |bench| {
        bench.iter(|| gpomcp::gp::dot(std::hint::black_box(&a), std::hint::black_box(&b)))
    });
}

criterion_group!(benches, planning, dot_rate);
criterion_main!(benches);
