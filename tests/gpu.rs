//! The WGSL backend against the f64 CPU backend (on Mesa lavapipe in CI).
//!
//! Without an adapter these tests skip with a message, unless `GPOMCP_REQUIRE_GPU=1`
//! (set by `.ci/run`), where a missing adapter fails them.

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::{Environment, Grid};
use gpomcp::gp::Hyperparams;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend};
use gpomcp::rollout::{RewardKind, RewardSpec, RolloutBackend, SimRequest};

fn gpu() -> Option<GpuBackend> {
    gpu_with(24, None)
}

fn gpu_with(max_depth: u32, binding_limit: Option<u64>) -> Option<GpuBackend> {
    match GpuBackend::new(AdapterChoice::Any, 256, max_depth).map(|g| match binding_limit {
        Some(l) => g.with_binding_limit(l),
        None => g,
    }) {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("GPOMCP_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("GPOMCP_REQUIRE_GPU=1 but no GPU backend: {e}");
            }
            eprintln!(
                "SKIPPED: no GPU adapter ({e}); set GPOMCP_REQUIRE_GPU=1 to make this a failure"
            );
            None
        }
    }
}

/// Documented parity tolerance of f32 device rewards vs f64 CPU rewards (relative).
const REL_TOL: f64 = 1e-4;

struct Case {
    hyp: Hyperparams,
    reward: RewardSpec,
    n: usize,
}

/// Random requests from `root`: a random tree path of 0..=6 steps, the rest rollout, at
/// most `depth` steps in all.
fn requests(
    grid: &Grid,
    belief: u32,
    root: u32,
    rng: &mut StdRng,
    count: usize,
    depth: usize,
) -> Vec<SimRequest> {
    (0..count)
        .map(|_| {
            let tree = rng.gen_range(0..=6usize.min(depth));
            let mut path = vec![root];
            for _ in 0..tree {
                let last = *path.last().unwrap();
                path.push(grid.transition(last, rng.gen_range(0..grid.num_actions())));
            }
            let total = rng.gen_range(tree.max(1)..=depth);
            SimRequest {
                belief,
                path,
                rollout_depth: (total - tree) as u32,
                key: rng.gen(),
            }
        })
        .collect()
}

#[test]
fn gpu_rewards_and_walks_match_the_cpu_backend() {
    let Some(gpu) = gpu() else { return };
    parity(gpu, 300, 24);
}

/// With simulations of 6 steps a belief's table is 231 cells × 256 samples × 4 B = 236,544
/// B. A pretended binding limit of 300,000 B then holds one belief per page (three pages)
/// and ⌊300,000 / 256 B of outputs⌋ = 1,171 requests per dispatch, so each page's 3,000
/// requests split into three dispatches: the numbers must not change.
#[test]
fn gpu_splits_pages_and_batches_without_changing_numbers() {
    let Some(gpu) = gpu_with(6, Some(300_000)) else {
        return;
    };
    let gpu = parity(gpu, 3_000, 6);
    assert_eq!(gpu.num_pages(), 3);
    // Three pages × ⌈3,000 / 1,171⌉ = 3 dispatches each, plus the walk checks (one each).
    let walks = (9_000usize).div_ceil(37) as u64;
    assert_eq!(gpu.rollout_dispatches(), 9 + walks);
}

fn parity(mut gpu: GpuBackend, per_belief: usize, depth: usize) -> GpuBackend {
    let env = DynamicFunction::new();
    let grid = env.grid();
    let cases = [
        Case {
            hyp: Hyperparams {
                mean: 0.02,
                outputscale: 0.03,
                lengthscales: [3.0, 3.0, 2.0],
                noise: 0.003,
            },
            reward: RewardSpec {
                kind: RewardKind::MeanPlusCStd,
                c: 10.0,
            },
            n: 200,
        },
        Case {
            hyp: Hyperparams {
                mean: 0.0215,
                outputscale: 0.02838,
                lengthscales: [14.134; 3],
                noise: 0.69325,
            },
            reward: RewardSpec {
                kind: RewardKind::MeanPlusCVar,
                c: 10.0,
            },
            n: 120,
        },
        Case {
            hyp: Hyperparams {
                mean: 0.1,
                outputscale: 1.0,
                lengthscales: [1.5, 2.5, 1.0],
                noise: 0.05,
            },
            reward: RewardSpec {
                kind: RewardKind::MeanPlusCStd,
                c: 2.0,
            },
            n: 7,
        },
    ];
    let mut cpu = CpuBackend::new(1);
    let mut rng = StdRng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    let mut all = Vec::new();
    for case in &cases {
        let bc = cpu.open_belief(grid, case.hyp, case.reward).unwrap();
        let bg = gpu.open_belief(grid, case.hyp, case.reward).unwrap();
        let mut cell = grid.cell([25, 25, 0]);
        for _ in 0..case.n {
            let v = env.truth(cell);
            cpu.observe(bc, cell, v).unwrap();
            gpu.observe(bg, cell, v).unwrap();
            cell = grid.transition(cell, rng.gen_range(0..5));
        }
        // A root with room for 24 more steps.
        let root = grid.cell([25, 25, case.n as u32 % 150]);
        cpu.begin_call(bc, root, depth as u32);
        gpu.begin_call(bg, root, depth as u32);
        let reqs = requests(grid, bg.0, root, &mut rng, per_belief, depth);
        assert_eq!(bc.0, bg.0);
        all.extend(reqs);
    }
    // One mixed batch over all beliefs, as lockstep sends it.
    let mut out_c = vec![Vec::new(); all.len()];
    let mut out_g = vec![Vec::new(); all.len()];
    cpu.simulate(&all, &mut out_c);
    gpu.simulate(&all, &mut out_g);
    for (i, (c, g)) in out_c.iter().zip(&out_g).enumerate() {
        assert_eq!(c.len(), all[i].num_steps());
        assert_eq!(c.len(), g.len(), "request {i}");
        for (j, (a, b)) in c.iter().zip(g).enumerate() {
            let rel = (a - b).abs() / a.abs().max(1e-3);
            worst = worst.max(rel);
            assert!(
                rel < REL_TOL,
                "request {i} step {j}: cpu {a} gpu {b} (rel {rel:e})"
            );
        }
    }
    eprintln!(
        "worst relative difference GPU vs CPU over {} requests: {worst:e}",
        all.len()
    );
    for req in all.iter().step_by(37) {
        assert_eq!(gpu.walk(req), cpu.walk(req), "the walks differ for {req:?}");
    }
    gpu
}
