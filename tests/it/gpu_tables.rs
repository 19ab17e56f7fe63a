//! The GPU backend's lazy, persistent belief tables (on Mesa lavapipe in CI): a wave
//! solves exactly the cells its simulations touch, later calls extend them instead of
//! solving again, and tables too small for a wave (forcing evictions and split rounds)
//! change no bit of any reward or trajectory.

use std::collections::BTreeSet;
use std::path::Path;

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::config::Config;
use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::accounting::{job_flops, simulation_flops, Counting};
use gpomcp::rollout::gpu::{GpuBackend, DEFAULT_TABLE_CELLS, MIN_TABLE_CELLS};
use gpomcp::rollout::{walk_cells, RewardKind, RewardSpec, RolloutBackend, SimRequest};
use gpomcp::runner::lockstep::run_lockstep;
use gpomcp::runner::{run_episode_with, Job};

use super::common::gpu_or_skip;

const HYP: Hyperparams = Hyperparams {
    mean: 0.02,
    outputscale: 0.03,
    lengthscales: [3.0, 3.0, 2.0],
    noise: 0.003,
};

/// `count` random requests from `root`: up to 4 tree steps, then a rollout, `depth` steps
/// in all.
fn requests(env: &DynamicFunction, root: u32, count: usize, seed: u64) -> Vec<SimRequest> {
    let grid = env.grid();
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let mut path = vec![root];
            for _ in 0..rng.gen_range(0..=4) {
                let last = *path.last().unwrap();
                path.push(grid.transition(last, rng.gen_range(0..grid.num_actions())));
            }
            let tree = path.len() - 1;
            SimRequest {
                belief: 0,
                path,
                rollout_depth: (20 - tree) as u32,
                key: rng.gen(),
            }
        })
        .collect()
}

/// Every reward's bits on both backends.
fn same_bits(gpu: &mut GpuBackend, cpu: &mut CpuBackend, reqs: &[SimRequest]) {
    let mut g = vec![Vec::new(); reqs.len()];
    let mut c = vec![Vec::new(); reqs.len()];
    gpu.simulate(reqs, &mut g).unwrap();
    cpu.simulate(reqs, &mut c).unwrap();
    for (i, (g, c)) in g.iter().zip(&c).enumerate() {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(g), bits(c), "request {i}");
    }
}

/// The first wave on a belief of n samples solves each distinct cell the requests look up
/// once, from scratch (counted by hand from the walks); after one more sample the same
/// requests extend each of those cells by one entry and solve none again.
#[test]
fn a_wave_solves_the_cells_it_touches_and_later_calls_extend_them() {
    let Some(mut gpu) = gpu_or_skip(64, 24) else {
        return;
    };
    let env = DynamicFunction::new();
    let grid = env.grid().clone();
    let reward = RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0);
    let mut cpu = CpuBackend::new(1);
    let gb = gpu.open_belief(&grid, HYP, reward).unwrap();
    let cb = cpu.open_belief(&grid, HYP, reward).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let n = 30u32;
    for _ in 0..n {
        let cell = rng.gen_range(0..grid.num_cells() as u32);
        let v = env.truth(cell);
        gpu.observe(gb, cell, v).unwrap();
        cpu.observe(cb, cell, v).unwrap();
    }
    let root = grid.cell([10, 10, 3]);
    let reqs = requests(&env, root, 40, 1);
    // The cells a simulation looks up: its whole path (root included) and its walk.
    let mut distinct = BTreeSet::new();
    let mut walk = Vec::new();
    for r in &reqs {
        distinct.extend(r.path.iter().copied());
        walk_cells(&grid, r, &mut walk);
        distinct.extend(walk.iter().copied());
    }
    let d = distinct.len() as u64;
    let before = gpu.table_counts();
    gpu.begin_call(gb, root, 24);
    cpu.begin_call(cb, root, 24);
    same_bits(&mut gpu, &mut cpu, &reqs);
    let first = gpu.table_counts().since(&before);
    assert_eq!((first.calls, first.rounds), (1, 1));
    assert_eq!((first.cold, first.extended), (d, 0));
    assert_eq!(first.entries, d * n as u64);
    assert_eq!(first.table_flops, d * job_flops(0, n as u64));
    let sims: u64 = reqs
        .iter()
        .map(|r| simulation_flops(n as u64, r.num_steps() as u64))
        .sum();
    assert_eq!(first.simulation_flops, sims);

    let cell = grid.cell([11, 10, 3]);
    gpu.observe(gb, cell, env.truth(cell)).unwrap();
    cpu.observe(cb, cell, env.truth(cell)).unwrap();
    let before = gpu.table_counts();
    gpu.begin_call(gb, root, 24);
    cpu.begin_call(cb, root, 24);
    same_bits(&mut gpu, &mut cpu, &reqs);
    let second = gpu.table_counts().since(&before);
    assert_eq!((second.cold, second.extended), (0, d));
    assert_eq!(second.entries, d);
    assert_eq!(second.table_flops, d * job_flops(n as u64, n as u64 + 1));
}

/// 12 steps of the published GP's baseline with 4 simulations × 8 rollouts per wave.
fn small_waves() -> gpomcp::scenario::Scenario {
    let text = r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.02150
outputscale = 0.02838
lengthscale = 14.134
noise = 0.69325
[reward]
kind = "mean_plus_c_std"
c = 10.0
[planner]
gamma = 0.8
exploration = "observed"
rollouts_per_leaf = 8
simulations_per_wave = 4
[episode]
steps = 12
total_simulations = 1800
allocation = { kind = "fixed" }
"#;
    Config::from_toml(text, Path::new("<test>"))
        .unwrap()
        .build()
        .unwrap()
}

/// What `bench --memory` counts without a device (the same table planning run beside the
/// CPU backend) is what the GPU backend issues, call for call, with the default table and
/// with the smallest.
#[test]
fn the_host_model_counts_what_the_gpu_issues() {
    let Some(gpu) = gpu_or_skip(12, 24) else {
        return;
    };
    let scenario = small_waves();
    let mut gpu = gpu;
    for cells in [DEFAULT_TABLE_CELLS, MIN_TABLE_CELLS] {
        gpu = gpu.with_table_cells(cells);
        let before = gpu.table_counts();
        let on_gpu = run_episode_with(&scenario, 5, &mut gpu, |_| {}).unwrap();
        let issued = gpu.table_counts().since(&before);
        let mut model = Counting::new(CpuBackend::new(1), 24, cells);
        let on_cpu = run_episode_with(&scenario, 5, &mut model, |_| {}).unwrap();
        assert_eq!(on_gpu.records.len(), on_cpu.records.len());
        assert_eq!(model.counts(), issued, "table_cells = {cells}");
        // 11 planning calls, each recorded with its n (1 to 11 samples).
        let calls = model.calls();
        assert_eq!(calls.len(), 11);
        assert!(calls.iter().enumerate().all(|(i, c)| c.n == i as u32 + 1));
        assert!(issued.cold > 0 && issued.extended > 0, "{issued:?}");
    }
}

/// The smallest table (one simulation's cells) under waves of 32 requests per belief:
/// every wave overflows it, so cells are evicted and solved again and waves split into
/// rounds — and 4 lockstep episodes still walk the CPU's trajectories bit for bit.
#[test]
fn a_table_too_small_for_its_waves_changes_no_trajectory() {
    let Some(gpu) = gpu_or_skip(12, 24) else {
        return;
    };
    let mut gpu = gpu.with_table_cells(MIN_TABLE_CELLS);
    let scenario = small_waves();
    let jobs: Vec<Job> = (0..4u64)
        .map(|seed| Job {
            scenario: &scenario,
            seed,
        })
        .collect();
    let on_gpu = run_lockstep(&jobs, &mut gpu, |_, _| {}).unwrap();
    let counts = gpu.table_counts();
    let waves = gpu.timings().waves;
    assert!(
        counts.rounds > 2 * waves,
        "{} rounds in {waves} waves",
        counts.rounds
    );
    for (i, job) in jobs.iter().enumerate() {
        let on_cpu =
            run_episode_with(job.scenario, job.seed, &mut CpuBackend::new(1), |_| {}).unwrap();
        let walk = |r: &gpomcp::episode::EpisodeResult| {
            r.records
                .iter()
                .map(|s| (s.action, [s.ix, s.iy, s.iz], s.value.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(walk(&on_gpu[i]), walk(&on_cpu), "seed {}", job.seed);
        assert_eq!(
            on_gpu[i].summary.accumulated_reward.to_bits(),
            on_cpu.summary.accumulated_reward.to_bits()
        );
    }
}

/// `[gpu] table_cells` is checked (an error naming the key, or the unknown one), and a
/// config that leaves it out writes no `[gpu]` section (written configs stay as they were).
#[test]
fn the_table_size_key_is_checked_and_left_out_when_default() {
    let base = "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 1.0\nnoise = 0.1\n";
    let cfg = Config::from_toml(base, Path::new("x.toml")).unwrap();
    assert!(!cfg.to_toml().contains("[gpu]"), "{}", cfg.to_toml());
    let ok = Config::from_toml(
        &format!("{base}[gpu]\ntable_cells = 512\n"),
        Path::new("x.toml"),
    )
    .unwrap();
    assert_eq!(ok.gpu.table_cells, 512);
    assert!(ok.to_toml().contains("table_cells = 512"));
    for (text, want) in [
        ("table_cells = 10", "gpu.table_cells"),
        ("table_cells = 2000000", "gpu.table_cells"),
        ("cells = 64", "cells"),
    ] {
        let e = Config::from_toml(&format!("{base}[gpu]\n{text}\n"), Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(want) && e.contains("x.toml"), "{text}: {e}");
    }
}
