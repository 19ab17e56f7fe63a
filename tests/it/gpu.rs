//! The WGSL backend against the f64 CPU backend (on Mesa lavapipe in CI), in f64 (the
//! default where the adapter has it) and in f32.
//!
//! Without an adapter these tests skip with a message, unless `GPOMCP_REQUIRE_GPU=1`
//! (set by `.ci/run`), where a missing adapter (or one without f64) fails them.

use std::path::Path;

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::config::Config;
use gpomcp::runner::lockstep::run_lockstep;
use gpomcp::runner::{run_episode_with, Job};

use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::env::{Environment, Grid};
use gpomcp::gp::Hyperparams;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend, Precision, PrecisionChoice};
use gpomcp::rollout::{Incumbent, RewardKind, RewardSpec, RolloutBackend, SimRequest};

fn gpu(precision: PrecisionChoice) -> Option<GpuBackend> {
    gpu_with(precision, 24, None)
}

fn gpu_with(
    precision: PrecisionChoice,
    max_depth: u32,
    binding_limit: Option<u64>,
) -> Option<GpuBackend> {
    match GpuBackend::new(AdapterChoice::Any, precision, 256, max_depth).map(
        |g| match binding_limit {
            Some(l) => g.with_binding_limit(l),
            None => g,
        },
    ) {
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

/// Documented parity tolerance of f32 device rewards vs f64 CPU rewards (relative), for
/// well-conditioned kernels (noise/outputscale ≥ 0.05 here).
const F32_REL_TOL: f64 = 1e-4;
/// f64 device rewards vs the CPU's: the same operations in the same order, written so
/// that the driver's compiler has nothing to contract, factor or reassociate (see
/// `gp::special::ln_series`), so `parity_of` holds them to the bit (0: bit for bit).
const F64_REL_TOL: f64 = 0.0;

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
fn f32_rewards_and_walks_match_the_cpu_backend() {
    let Some(gpu) = gpu(PrecisionChoice::F32) else {
        return;
    };
    assert_eq!(gpu.precision(), Precision::F32);
    parity(gpu, 300, 24, F32_REL_TOL);
}

#[test]
fn f64_rewards_and_walks_match_the_cpu_backend() {
    let Some(mut gpu) = gpu(PrecisionChoice::F64) else {
        return;
    };
    assert_eq!(gpu.precision(), Precision::F64);
    assert_eq!(gpu.label(), "gpu-f64");
    // The kernel's exp: the shader's and the CPU's `gp::kexp` are the same operations
    // (+ and × only), over the exponents a kernel sees (0 down to −700). A driver may still
    // fuse a multiply and an add (SPIR-V allows it), so the bound is one unit in the last
    // place, and the count of bit-identical values is printed.
    let xs: Vec<f64> = (0..4096)
        .map(|i| -700.0 * (i as f64 / 4095.0).powi(3))
        .collect();
    let ys = gpu.probe_exp(&xs).unwrap();
    let mut identical = 0;
    for (x, y) in xs.iter().zip(&ys) {
        let want = gpomcp::gp::kexp(*x);
        let ulps = y.to_bits().abs_diff(want.to_bits());
        assert!(ulps <= 1, "kexp({x}) = {want:e}, shader {y:e} ({ulps} ulp)");
        identical += usize::from(ulps == 0);
    }
    eprintln!(
        "shader kexp: {identical} of {} bit-identical to the CPU's",
        xs.len()
    );
    parity(gpu, 300, 24, F64_REL_TOL);
}

/// The objectives in f64: the shader's `ln`, ln Φ, EI and MES terms are the CPU's
/// operations on the CPU's constants (tails, subnormal results and the method boundaries
/// included), so they must give the CPU's bits, and so must the rewards of whole
/// simulations. (Before `ln_series` took an explicit fma and `mes_term` applied its ½ to
/// γ first, lavapipe's NIR rewrote both: 4 + 92 + 54 of these 12,021 values and 1,521 of
/// 16,152 rewards were an ulp or a few off.)
#[test]
fn f64_objectives_match_the_cpus_to_the_last_bits() {
    use gpomcp::gp::special;
    use gpomcp::rollout::gpu::SpecialFn;
    let Some(mut gpu) = gpu(PrecisionChoice::F64) else {
        return;
    };
    let mut xs: Vec<f64> = (0..4000)
        .map(|i| -40.0 + 80.0 * i as f64 / 3999.0)
        .collect();
    xs.extend([
        -38.0,
        -3.0,
        -3.0f64.next_down(),
        -3.0f64.next_up(),
        0.0,
        -0.0,
        3.0,
        40.0,
    ]);
    let positive: Vec<f64> = (0..4000)
        .map(|i| 10f64.powf(-300.0 + 600.0 * i as f64 / 3999.0))
        .chain([1.0, 1.0f64.next_up(), 1.0f64.next_down(), 5e-324, f64::MAX])
        .collect();
    type Pinned<'a> = (SpecialFn, fn(f64) -> f64, &'a [f64]);
    let cases: [Pinned; 4] = [
        (SpecialFn::Ln, special::ln, &positive),
        (SpecialFn::LnNormCdf, special::ln_norm_cdf, &xs),
        (SpecialFn::EiUnit, special::ei_unit, &xs),
        (SpecialFn::MesTerm, special::mes_term, &xs),
    ];
    for (f, cpu, args) in cases {
        let got = gpu.probe_special(f, args).unwrap();
        let mut identical = 0;
        for (x, g) in args.iter().zip(&got) {
            let want = cpu(*x);
            identical += usize::from(g.to_bits() == want.to_bits());
            assert_eq!(
                g.to_bits(),
                want.to_bits(),
                "{f:?}({x:e}): gpu {g:e}, cpu {want:e}"
            );
        }
        eprintln!(
            "{f:?}: {identical} of {} bit-identical to the CPU's",
            args.len()
        );
    }
    parity_of(gpu, &objective_cases(), 200, 24, F64_REL_TOL);
}

/// With simulations of 6 steps a belief's table is 231 cells × 256 samples × 4 B = 236,544
/// B. A pretended binding limit of 300,000 B then holds one belief per page (three pages)
/// and ⌊300,000 / (32 steps × 12 B of f32 outputs)⌋ = 781 requests per dispatch, so each
/// page's 3,000 requests split into four dispatches: the numbers must not change.
#[test]
fn gpu_splits_pages_and_batches_without_changing_numbers() {
    let Some(gpu) = gpu_with(PrecisionChoice::F32, 6, Some(300_000)) else {
        return;
    };
    let gpu = parity(gpu, 3_000, 6, F32_REL_TOL);
    assert_eq!(gpu.num_pages(), 3);
    // Three pages × ⌈3,000 / 781⌉ = 4 dispatches each, plus the walk checks (one each).
    let walks = (9_000usize).div_ceil(37) as u64;
    assert_eq!(gpu.rollout_dispatches(), 12 + walks);
}

fn parity(gpu: GpuBackend, per_belief: usize, depth: usize, tol: f64) -> GpuBackend {
    let cases = [
        Case {
            hyp: Hyperparams {
                mean: 0.02,
                outputscale: 0.03,
                lengthscales: [3.0, 3.0, 2.0],
                noise: 0.003,
            },
            reward: RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0),
            n: 200,
        },
        Case {
            hyp: Hyperparams {
                mean: 0.0215,
                outputscale: 0.02838,
                lengthscales: [14.134; 3],
                noise: 0.69325,
            },
            reward: RewardSpec::mean_plus_c(RewardKind::MeanPlusCVar, 10.0),
            n: 120,
        },
        Case {
            hyp: Hyperparams {
                mean: 0.1,
                outputscale: 1.0,
                lengthscales: [1.5, 2.5, 1.0],
                noise: 0.05,
            },
            reward: RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 2.0),
            n: 7,
        },
    ];
    parity_of(gpu, &cases, per_belief, depth, tol)
}

/// The three objectives, each on a belief of its own: (kind, hyperparameters, samples).
fn objective_cases() -> Vec<Case> {
    let well = Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [3.0, 3.0, 2.0],
        noise: 0.003,
    };
    let published = Hyperparams {
        mean: 0.0215,
        outputscale: 0.02838,
        lengthscales: [14.134; 3],
        noise: 0.69325,
    };
    let spec = |kind| RewardSpec {
        kind,
        ..RewardSpec::default()
    };
    vec![
        Case {
            hyp: well,
            reward: spec(RewardKind::InformationGain),
            n: 150,
        },
        Case {
            hyp: published,
            reward: spec(RewardKind::InformationGain),
            n: 40,
        },
        Case {
            hyp: well,
            reward: spec(RewardKind::ExpectedImprovement),
            n: 120,
        },
        Case {
            hyp: published,
            reward: RewardSpec {
                incumbent: Incumbent::BestMean,
                xi: 0.001,
                ..spec(RewardKind::ExpectedImprovement)
            },
            n: 60,
        },
        Case {
            hyp: well,
            reward: spec(RewardKind::MaxValueEntropy),
            n: 100,
        },
        Case {
            hyp: published,
            reward: RewardSpec {
                samples: 64,
                ..spec(RewardKind::MaxValueEntropy)
            },
            n: 30,
        },
    ]
}

/// The CPU's and the GPU's rewards of the same requests over `cases`' beliefs: within
/// `tol` (relative), or bit for bit where `tol` is 0.
fn parity_of(
    mut gpu: GpuBackend,
    cases: &[Case],
    per_belief: usize,
    depth: usize,
    tol: f64,
) -> GpuBackend {
    let env = DynamicFunction::new();
    let grid = env.grid();
    let mut cpu = CpuBackend::new(1);
    let mut rng = StdRng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    let (mut identical, mut steps) = (0, 0);
    let mut all = Vec::new();
    for case in cases {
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
    cpu.simulate(&all, &mut out_c).unwrap();
    gpu.simulate(&all, &mut out_g).unwrap();
    for (i, (c, g)) in out_c.iter().zip(&out_g).enumerate() {
        assert_eq!(c.len(), all[i].num_steps());
        assert_eq!(c.len(), g.len(), "request {i}");
        for (j, (a, b)) in c.iter().zip(g).enumerate() {
            let rel = (a - b).abs() / a.abs().max(1e-3);
            worst = worst.max(rel);
            identical += usize::from(a.to_bits() == b.to_bits());
            steps += 1;
            let ok = if tol == 0.0 {
                a.to_bits() == b.to_bits()
            } else {
                rel < tol
            };
            assert!(ok, "request {i} step {j}: cpu {a} gpu {b} (rel {rel:e})");
        }
    }
    eprintln!(
        "worst relative difference GPU vs CPU over {} requests: {worst:e}; {identical} of {steps} rewards bit-identical",
        all.len()
    );
    for req in all.iter().step_by(37) {
        assert_eq!(
            gpu.walk(req).unwrap(),
            cpu.walk(req),
            "the walks differ for {req:?}"
        );
    }
    gpu
}

/// The paper's dynamic-function baseline with either GP, shortened to `steps` for CI.
fn dynamic_config(gp: &str, planner: &str, steps: u32) -> Config {
    dynamic_config_with(gp, "kind = \"mean_plus_c_std\"\nc = 10.0", planner, steps)
}

/// [`dynamic_config`] with the `[reward]` section's lines `reward`.
fn dynamic_config_with(gp: &str, reward: &str, planner: &str, steps: u32) -> Config {
    let text = format!(
        r#"
[environment]
kind = "dynamic"
[gp]
{gp}
[reward]
{reward}
[planner]
gamma = 0.8
exploration = "observed"
{planner}
[episode]
steps = {steps}
total_simulations = {rollouts}
allocation = {{ kind = "fixed" }}
"#,
        rollouts = 150 * steps
    );
    Config::from_toml(&text, Path::new("<test>")).unwrap()
}

/// Our noise-free fit (noise/outputscale = 4e-7: f32 walks other cells from the first
/// steps) and the published code's GP (REFERENCE.md).
const FITTED_GP: &str =
    "mean = 3.567014e-2\noutputscale = 5.391002e-2\nlengthscale = 3.798703\nnoise = 2.246831e-8";
const PUBLISHED_GP: &str =
    "mean = 0.02150\noutputscale = 0.02838\nlengthscale = 14.134\nnoise = 0.69325";

/// Per step: the executed action and cell, the simulations, and the sampled value's bits.
fn trajectory(r: &gpomcp::episode::EpisodeResult) -> Vec<(Option<u32>, [u32; 3], u32, u64)> {
    r.records
        .iter()
        .map(|s| {
            (
                s.action,
                [s.ix, s.iy, s.iz],
                s.simulations,
                s.value.to_bits(),
            )
        })
        .collect()
}

/// 16 seeds (8 per GP, both in one lockstep batch on the GPU) walk the CPU's cells step for
/// step, with accumulated rewards equal to 1e-9 relative.
#[test]
fn f64_episodes_follow_the_cpu_trajectories_for_both_gps() {
    let Some(mut gpu) = gpu(PrecisionChoice::F64) else {
        return;
    };
    let fitted = dynamic_config(FITTED_GP, "", 40);
    let published = dynamic_config(PUBLISHED_GP, "", 40);
    follow_the_cpu(&mut gpu, &fitted, &published);
}

/// The same 16-episode comparison for each objective (20 steps each).
#[test]
fn f64_episodes_follow_the_cpu_trajectories_for_each_objective() {
    let Some(mut gpu) = gpu(PrecisionChoice::F64) else {
        return;
    };
    for reward in [
        "kind = \"information_gain\"",
        "kind = \"expected_improvement\"",
        "kind = \"max_value_entropy\"",
    ] {
        eprintln!("{reward}");
        let fitted = dynamic_config_with(FITTED_GP, reward, "", 20);
        let published = dynamic_config_with(PUBLISHED_GP, reward, "", 20);
        follow_the_cpu(&mut gpu, &fitted, &published);
    }
}

/// 16 seeds, 8 per config, in one lockstep batch on the GPU, against the CPU one by one.
fn follow_the_cpu(gpu: &mut GpuBackend, fitted: &Config, published: &Config) {
    let (fitted, published) = (fitted.build().unwrap(), published.build().unwrap());
    let jobs: Vec<Job> = (0..16u64)
        .map(|i| Job {
            scenario: if i < 8 { &fitted } else { &published },
            seed: i % 8,
        })
        .collect();
    let on_gpu = run_lockstep(&jobs, gpu, |_, _| {}).unwrap();
    for (i, job) in jobs.iter().enumerate() {
        let seed = job.seed;
        let on_cpu = run_episode_with(job.scenario, seed, &mut CpuBackend::new(1), |_| {}).unwrap();
        assert_eq!(
            trajectory(&on_gpu[i]),
            trajectory(&on_cpu),
            "episode {i} (seed {seed})"
        );
        let (g, c) = (
            on_gpu[i].summary.accumulated_reward,
            on_cpu.summary.accumulated_reward,
        );
        assert!(((g - c) / c).abs() <= 1e-9, "episode {i}: {g} vs {c}");
        assert_eq!(on_gpu[i].summary.backend, "gpu-f64");
    }
}

/// Leaf parallelism and waves of simulations (K = 8, W = 4) mean the same on both
/// backends: the same trajectories, step for step.
#[test]
fn f64_rollouts_per_leaf_and_simulations_per_wave_match_the_cpu() {
    let Some(mut gpu) = gpu(PrecisionChoice::F64) else {
        return;
    };
    let cfg = dynamic_config(
        PUBLISHED_GP,
        "rollouts_per_leaf = 8\nsimulations_per_wave = 4",
        10,
    );
    let scenario = cfg.build().unwrap();
    let jobs: Vec<Job> = (0..4u64)
        .map(|seed| Job {
            scenario: &scenario,
            seed,
        })
        .collect();
    let on_gpu = run_lockstep(&jobs, &mut gpu, |_, _| {}).unwrap();
    for (i, job) in jobs.iter().enumerate() {
        let seed = job.seed;
        let on_cpu = run_episode_with(job.scenario, seed, &mut CpuBackend::new(1), |_| {}).unwrap();
        assert_eq!(trajectory(&on_gpu[i]), trajectory(&on_cpu), "seed {seed}");
        assert_eq!(
            on_cpu.summary.leaf_rollouts,
            8 * on_cpu.summary.total_simulations
        );
        assert_eq!(
            on_gpu[i].summary.leaf_rollouts,
            on_cpu.summary.leaf_rollouts
        );
    }
}

/// `--gpu-precision f32` on our noise-free fit (noise/outputscale = 4e-7, below the
/// documented 1e-2) warns that the trajectories will differ; the published code's GP
/// (ratio 24) runs without the warning.
#[test]
fn f32_on_an_ill_conditioned_belief_warns() {
    if gpu(PrecisionChoice::F32).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (gp, warns) in [(FITTED_GP, true), (PUBLISHED_GP, false)] {
        let cfg = dir.path().join("c.toml");
        let text = format!(
            "[environment]\nkind = \"dynamic\"\n[gp]\n{gp}\n[episode]\nsteps = 3\ntotal_simulations = 30\n"
        );
        std::fs::write(&cfg, text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
            .args([
                "run",
                "--backend",
                "gpu",
                "--gpu-precision",
                "f32",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(dir.path().join(format!("out-{warns}")))
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("gpu-f32"), "{err}");
        assert_eq!(err.contains("warning: running in f32"), warns, "{err}");
    }
}
