//! Rollout throughput measurements shared by `gpomcp bench` and `benches/rollouts.rs`.
//!
//! A *step* is one fantasy-conditioned reward (one simulated cell). Batches spread their
//! requests over up to 64 beliefs, as a lockstep wave over many episodes does, so the CPU
//! backend's threads have beliefs to share.

use std::time::Instant;

use crate::env::dynamic::DynamicFunction;
use crate::env::{CellId, Environment, Grid};
use crate::gp::Hyperparams;
use crate::limits::{
    self, LimitError, MAX_BENCH_BATCH, MAX_BENCH_EPISODES, MAX_BENCH_SAMPLES, MAX_BENCH_SECONDS,
};
use crate::rollout::gpu::{GpuError, PrecisionChoice};
use crate::rollout::select::Workload;
use crate::rollout::{
    make_backend, rng, BackendError, BackendKind, BeliefId, MadeBackend, RewardKind, RewardSpec,
    RolloutBackend, SimRequest,
};

/// Steps of every benchmark simulation (tree path plus rollout): a planning call's depth
/// in the paper's setting (gamma 0.9 and threshold 0.1 give a horizon of 22; 24 rounds
/// it up), so the GPU's buffers are sized for it.
pub const BENCH_DEPTH: u32 = 24;

/// The backends `gpomcp bench --backends` knows.
pub const BENCH_BACKENDS: &[&str] = &["cpu1", "cpu", "gpu", "gpu-f32", "gpu-f64"];

/// Errors of making a benchmark backend.
#[derive(Debug, thiserror::Error)]
pub enum BenchBackendError {
    #[error("unknown backend {0:?} (known: cpu1, cpu, gpu, gpu-f32, gpu-f64)")]
    Unknown(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// The backend a `--backends` name gives: `cpu1` (one thread), `cpu` (all cores), `gpu`
/// (any adapter, f64 where it has it), `gpu-f32`, `gpu-f64`; sized for beliefs of up to
/// `max_samples` samples.
pub fn bench_backend(name: &str, max_samples: u32) -> Result<MadeBackend, BenchBackendError> {
    let (kind, threads, precision) = match name {
        "cpu1" => (BackendKind::Cpu, 1, PrecisionChoice::Auto),
        "cpu" => (BackendKind::Cpu, 0, PrecisionChoice::Auto),
        "gpu" => (BackendKind::Gpu, 0, PrecisionChoice::Auto),
        "gpu-f32" => (BackendKind::Gpu, 0, PrecisionChoice::F32),
        "gpu-f64" => (BackendKind::Gpu, 0, PrecisionChoice::F64),
        other => return Err(BenchBackendError::Unknown(other.to_string())),
    };
    // The benchmark beliefs' shape (well conditioned, so no f32 warning applies).
    let work = Workload {
        episodes: 1,
        simulations_per_episode: 1,
        planning_calls: 1,
        simulations_per_wave: 1,
        rollouts_per_leaf: 1,
        depth: BENCH_DEPTH,
        noise_ratio: bench_hyperparams().noise / bench_hyperparams().outputscale,
    };
    Ok(make_backend(
        kind,
        threads,
        crate::rollout::GpuSizes {
            max_samples,
            max_depth: BENCH_DEPTH,
            table_cells: crate::rollout::gpu::DEFAULT_TABLE_CELLS,
        },
        precision,
        &work,
    )?)
}

/// Hyperparameters of the benchmark beliefs (well conditioned, dynamic-function scale).
pub fn bench_hyperparams() -> Hyperparams {
    Hyperparams {
        mean: 0.02,
        outputscale: 0.03,
        lengthscales: [4.0; 3],
        noise: 0.003,
    }
}

/// `beliefs` beliefs with `n` samples each at keyed random cells of the first 150 time
/// slices, each with a planning call begun at the centre of slice 150 (room for
/// [`BENCH_DEPTH`] steps).
pub fn setup_beliefs(
    backend: &mut dyn RolloutBackend,
    beliefs: usize,
    n: usize,
) -> (Grid, Vec<(BeliefId, CellId)>) {
    let env = DynamicFunction::new();
    let grid = env.grid().clone();
    let reward = RewardSpec::mean_plus_c(RewardKind::MeanPlusCStd, 10.0);
    let root = grid.cell([25, 25, 150]);
    let mut out = Vec::new();
    for b in 0..beliefs as u32 {
        let id = backend
            .open_belief(&grid, bench_hyperparams(), reward)
            .expect("valid benchmark hyperparameters");
        for i in 0..n as u32 {
            let r = |salt: u32, m: u32| {
                rng::pcg_hash(b.wrapping_mul(7919) ^ i.wrapping_mul(3).wrapping_add(salt)) % m
            };
            let cell = grid.cell([r(0, 50), r(1, 50), r(2, 150)]);
            backend
                .observe(id, cell, env.truth(cell))
                .expect("finite samples within capacity");
        }
        backend.begin_call(id, root, BENCH_DEPTH);
        out.push((id, root));
    }
    (grid, out)
}

/// `count` requests spread round-robin over `beliefs`: a keyed tree path of 0–3 steps,
/// then a rollout to [`BENCH_DEPTH`] steps in all.
pub fn requests(grid: &Grid, beliefs: &[(BeliefId, CellId)], count: usize) -> Vec<SimRequest> {
    (0..count as u32)
        .map(|i| {
            let (b, root) = beliefs[i as usize % beliefs.len()];
            let tree = rng::pcg_hash(i ^ 0xabc) % 4;
            let mut path = vec![root];
            for s in 0..tree {
                let a = rng::rollout_action(i, 1000 + s, grid.num_actions() as u32);
                path.push(grid.transition(*path.last().expect("non-empty"), a as usize));
            }
            SimRequest {
                belief: b.0,
                path,
                rollout_depth: BENCH_DEPTH - tree,
                key: rng::pcg_hash(i),
            }
        })
        .collect()
}

/// The sizes of one `gpomcp bench` run, as its flags give them.
#[derive(Debug, Clone, Copy)]
pub struct BenchSizes<'a> {
    pub batches: &'a [usize],
    pub ns: &'a [usize],
    pub min_seconds: f64,
    pub wave: usize,
    pub breakdown_episodes: usize,
    pub breakdown_steps: u32,
}

/// Checks every size against its limit before anything is set up: batches in
/// 1..=[`MAX_BENCH_BATCH`] (0 requests would time nothing; past 2^32 the count wrapped),
/// n ≤ [`MAX_BENCH_SAMPLES`], episodes ≤ [`MAX_BENCH_EPISODES`], `--min-seconds` finite
/// in [0, [`MAX_BENCH_SECONDS`]], and the breakdown's steps within the dynamic function's
/// time slices (as a config's `episode.steps` is). Each error names its flag.
pub fn check_sizes(s: &BenchSizes) -> Result<(), LimitError> {
    if let Some(&b) = s
        .batches
        .iter()
        .find(|&&b| !(1..=MAX_BENCH_BATCH).contains(&b))
    {
        return Err(LimitError::new(
            "--batches",
            format!("a batch of {b} requests is outside 1..={MAX_BENCH_BATCH} (the limit)"),
        ));
    }
    if let Some(&n) = s.ns.iter().find(|&&n| n > MAX_BENCH_SAMPLES) {
        return Err(LimitError::new(
            "--n",
            format!("{n} samples per belief exceeds the limit of {MAX_BENCH_SAMPLES}"),
        ));
    }
    for (flag, v) in [
        ("--wave", s.wave),
        ("--breakdown-episodes", s.breakdown_episodes),
    ] {
        limits::at_most(flag, v as u64, MAX_BENCH_EPISODES as u64, "episodes")?;
    }
    if !(0.0..=MAX_BENCH_SECONDS).contains(&s.min_seconds) {
        return Err(LimitError::new(
            "--min-seconds",
            format!(
                "must lie in [0, {MAX_BENCH_SECONDS}], got {}",
                s.min_seconds
            ),
        ));
    }
    let slices = DynamicFunction::new().grid().dims[2];
    if !(2..=slices).contains(&s.breakdown_steps) {
        return Err(LimitError::new(
            "--breakdown-steps",
            format!(
                "must lie in 2..={slices} (an episode needs two samples; the dynamic function has {slices} time slices), got {}",
                s.breakdown_steps
            ),
        ));
    }
    Ok(())
}

/// One measurement.
#[derive(Debug, Clone)]
pub struct Throughput {
    pub batch: usize,
    pub n: usize,
    /// Seconds per batch (warm: tables and caches already built).
    pub seconds_per_batch: f64,
    pub steps_per_second: f64,
    /// Seconds of the first batch after `begin_call` (includes the per-call setup).
    pub first_batch_seconds: f64,
}

/// Times `simulate` on batches of `batch` requests over `min(batch, 64)` beliefs with `n`
/// samples each; repeats until at least `min_seconds` have been measured.
pub fn measure(
    backend: &mut dyn RolloutBackend,
    batch: usize,
    n: usize,
    min_seconds: f64,
) -> Result<Throughput, BackendError> {
    let (grid, beliefs) = setup_beliefs(backend, batch.clamp(1, 64), n);
    let reqs = requests(&grid, &beliefs, batch);
    let steps: usize = reqs.iter().map(SimRequest::num_steps).sum();
    let mut out = vec![Vec::new(); reqs.len()];
    let t0 = Instant::now();
    backend.simulate(&reqs, &mut out)?;
    let first = t0.elapsed().as_secs_f64();
    let mut reps = 0u32;
    let t = Instant::now();
    while reps < 2 || t.elapsed().as_secs_f64() < min_seconds {
        backend.simulate(&reqs, &mut out)?;
        reps += 1;
    }
    let per = t.elapsed().as_secs_f64() / reps as f64;
    for (b, _) in beliefs {
        backend.close_belief(b);
    }
    Ok(Throughput {
        batch,
        n,
        seconds_per_batch: per,
        steps_per_second: steps as f64 / per,
        first_batch_seconds: first,
    })
}

/// Wall time of one lockstep wave: `episodes` beliefs (n samples each), one simulation
/// each, in one `simulate` call (warm).
pub fn lockstep_wave(
    backend: &mut dyn RolloutBackend,
    episodes: usize,
    n: usize,
) -> Result<f64, BackendError> {
    let (grid, beliefs) = setup_beliefs(backend, episodes, n);
    let reqs = requests(&grid, &beliefs, episodes);
    let mut out = vec![Vec::new(); reqs.len()];
    backend.simulate(&reqs, &mut out)?;
    let reps = 3;
    let t = Instant::now();
    for _ in 0..reps {
        backend.simulate(&reqs, &mut out)?;
    }
    for (b, _) in beliefs {
        backend.close_belief(b);
    }
    Ok(t.elapsed().as_secs_f64() / reps as f64)
}

/// Where a lockstep batch's time goes, per wave.
#[derive(Debug, Clone)]
pub struct WaveBreakdown {
    pub episodes: usize,
    pub waves: u64,
    pub total_seconds: f64,
    /// Per wave, seconds: host encoding and upload, the device's work (submit to done),
    /// reading back and decoding, and everything else (the CPU's tree work: descents,
    /// backups, commitment, real samples).
    pub upload: f64,
    pub dispatch: f64,
    pub readback: f64,
    pub tree: f64,
}

/// Runs `episodes` episodes of `scenario` (seeds 0..) in lockstep on `backend` and splits the
/// wall time per wave; for a backend without wave timings everything counts as `tree`
/// (the CPU does its rollouts inside its waves).
pub fn wave_breakdown(
    backend: &mut dyn RolloutBackend,
    scenario: &crate::scenario::Scenario,
    episodes: usize,
) -> Result<WaveBreakdown, crate::episode::EpisodeError> {
    let before = backend.wave_timings().unwrap_or_default();
    let jobs: Vec<crate::runner::Job> = (0..episodes as u64)
        .map(|seed| crate::runner::Job { scenario, seed })
        .collect();
    let t = Instant::now();
    crate::runner::lockstep::run_lockstep(&jobs, backend, |_, _| {})?;
    let total = t.elapsed().as_secs_f64();
    let after = backend.wave_timings().unwrap_or_default();
    let waves = (after.waves - before.waves).max(1);
    let per = |d: std::time::Duration| d.as_secs_f64() / waves as f64;
    let (upload, dispatch, readback) = (
        per(after.upload - before.upload),
        per(after.dispatch - before.dispatch),
        per(after.readback - before.readback),
    );
    let device = upload + dispatch + readback;
    Ok(WaveBreakdown {
        episodes,
        waves: after.waves - before.waves,
        total_seconds: total,
        upload,
        dispatch,
        readback,
        tree: (total / waves as f64 - device).max(0.0),
    })
}
