//! How episodes execute: the one place that decides it. `run`, `grid-search`/`sweep`,
//! the experiment suites, the Python binding and every later command hand their
//! (scenario, seed) jobs to [`run_episodes`] with an [`Execution`] (backend, threads,
//! precision) and get the results back in job order.
//!
//! The decision: on the CPU, whole episodes are the right grain of parallelism — one
//! single-thread backend per episode, episodes spread over a thread pool. On the GPU, the
//! episodes run in lockstep ([`lockstep`]): one submission per wave for all of them. An
//! episode's numbers are the same either way (tests/lockstep.rs checks it).

pub mod lockstep;

use rayon::prelude::*;

use crate::episode::{EpisodeError, EpisodeResult, StepRecord};
use crate::rollout::cpu::CpuBackend;
use crate::rollout::gpu::{GpuError, PrecisionChoice};
use crate::rollout::{make_backend, BackendKind, RolloutBackend};
use crate::scenario::Scenario;

/// How to execute a batch of episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Execution {
    /// `auto` decides by the cost model ([`crate::rollout::select`]).
    pub backend: BackendKind,
    /// CPU threads (0 = all cores). On the CPU, episodes run this many at a time.
    pub threads: usize,
    pub precision: PrecisionChoice,
}

impl Execution {
    /// The execution a scenario asks for (its config's `backend` and `gpu_precision`), with
    /// a command line's choices taking precedence.
    pub fn for_scenario(
        scenario: &Scenario,
        backend: Option<BackendKind>,
        precision: Option<PrecisionChoice>,
        threads: usize,
    ) -> Self {
        Self {
            backend: backend.unwrap_or(scenario.backend),
            threads,
            precision: precision.unwrap_or(scenario.gpu_precision),
        }
    }

    /// One episode after another on one CPU thread (the paper's wall-clock setting).
    pub const SEQUENTIAL_CPU: Execution = Execution {
        backend: BackendKind::Cpu,
        threads: 1,
        precision: PrecisionChoice::Auto,
    };
}

/// One episode to run.
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    pub scenario: &'a Scenario,
    pub seed: u64,
}

/// Errors of a batch of episodes.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("cannot start a pool of {threads} thread(s): {message}")]
    ThreadPool { threads: usize, message: String },
}

/// What a batch did.
#[derive(Debug)]
pub struct Ran {
    /// One result per job, in job order.
    pub results: Vec<EpisodeResult>,
    /// Which backend ran and why ("backend: ...", or auto's reasoning).
    pub backend: String,
    /// What `auto` resolved to ([`BackendKind::Cpu`] or [`BackendKind::Gpu`]).
    pub kind: BackendKind,
}

/// Runs every job on the backend `exec` names and returns the results in job order.
/// `on_step(i, record)` reports job i's executed steps as they happen; `on_finish(i,
/// result)` is called the moment job i ends, so a caller writes finished results before
/// the batch is over. Both may be called from several threads at once.
pub fn run_episodes(
    jobs: &[Job<'_>],
    exec: Execution,
    on_step: impl Fn(usize, &StepRecord) + Sync,
    on_finish: impl Fn(usize, &EpisodeResult) + Sync,
) -> Result<Ran, RunnerError> {
    let Some(first) = jobs.first() else {
        return Ok(Ran {
            results: Vec::new(),
            backend: "backend: none (no episodes to run)".into(),
            kind: exec.backend,
        });
    };
    // Jobs may differ in budget or horizon (a sweep): size the backend for the largest.
    let max_steps = jobs.iter().map(|j| j.scenario.steps).max().unwrap_or(2);
    let max_depth = jobs
        .iter()
        .map(|j| j.scenario.settings.horizon)
        .max()
        .unwrap_or(1);
    let made = make_backend(
        exec.backend,
        exec.threads,
        max_steps,
        max_depth,
        exec.precision,
        &first.scenario.workload(jobs.len()),
    )?;
    let mut message = made.message;
    let results = if made.kind == BackendKind::Cpu {
        drop(made.backend);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(exec.threads)
            .build()
            .map_err(|e| RunnerError::ThreadPool {
                threads: exec.threads,
                message: e.to_string(),
            })?;
        message = format!(
            "{message}; episodes in parallel on {} thread(s)",
            pool.current_num_threads()
        );
        let results: Vec<Result<EpisodeResult, EpisodeError>> = pool.install(|| {
            jobs.par_iter()
                .enumerate()
                .map(|(i, job)| {
                    let mut be = CpuBackend::new(1);
                    let r =
                        run_episode_with(job.scenario, job.seed, &mut be, |rec| on_step(i, rec))?;
                    on_finish(i, &r);
                    Ok(r)
                })
                .collect()
        });
        results.into_iter().collect::<Result<Vec<_>, _>>()?
    } else {
        let mut be = made.backend;
        lockstep::run_lockstep_with(jobs, be.as_mut(), on_step, on_finish)?
    };
    Ok(Ran {
        results,
        backend: message,
        kind: made.kind,
    })
}

/// Runs one episode on a single-threaded CPU backend.
pub fn run_episode(scenario: &Scenario, seed: u64) -> Result<EpisodeResult, EpisodeError> {
    let mut backend = CpuBackend::new(1);
    run_episode_with(scenario, seed, &mut backend, |_| {})
}

/// Runs one episode on `backend`; `on_step` is called after every executed action.
///
/// This is [`lockstep::run_lockstep`] with a batch of one, so an episode behaves the same
/// alone and inside a batch.
pub fn run_episode_with(
    scenario: &Scenario,
    seed: u64,
    backend: &mut dyn RolloutBackend,
    mut on_step: impl FnMut(&StepRecord),
) -> Result<EpisodeResult, EpisodeError> {
    let mut results =
        lockstep::run_lockstep(&[Job { scenario, seed }], backend, |_, r| on_step(r))?;
    Ok(results.pop().expect("one episode in, one result out"))
}
