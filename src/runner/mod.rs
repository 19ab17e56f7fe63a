//! How episodes execute: the one place that decides it. `run`, `grid-search`/`sweep`,
//! the experiment suites, the Python binding and every later command hand their
//! (scenario, seed) jobs to [`run_episodes`] with an [`Execution`] (backend, threads,
//! precision) and get the results back in job order.
//!
//! The decision: on the CPU, whole episodes are the right grain of parallelism — one
//! single-thread backend per episode, episodes spread over a thread pool. On the GPU, the
//! episodes run in lockstep ([`lockstep`]): one submission per wave for all of them. An
//! episode's numbers are the same either way (tests/it/lockstep.rs checks it).

pub mod lockstep;

use rayon::prelude::*;

use crate::episode::{EpisodeError, EpisodeResult, StepRecord};
use crate::rollout::cpu::CpuBackend;
use crate::rollout::gpu::{GpuError, Precision, PrecisionChoice};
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

/// A caller's choices over what a config asks for: command-line flags, a Python call's
/// arguments, a suite's options. `None` leaves the config's key in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Overrides {
    pub backend: Option<BackendKind>,
    pub precision: Option<PrecisionChoice>,
    /// CPU threads (0 = all cores).
    pub threads: usize,
}

impl Execution {
    /// The one place where an execution is decided: the config's `backend` and
    /// `gpu_precision` unless the caller chose otherwise, and the thread count checked
    /// against its limit (every caller — the CLI, the suites, Python — gets both).
    pub fn resolve(
        backend: BackendKind,
        precision: PrecisionChoice,
        over: Overrides,
    ) -> Result<Self, crate::limits::LimitError> {
        Ok(Self {
            backend: over.backend.unwrap_or(backend),
            threads: crate::limits::threads(over.threads)?,
            precision: over.precision.unwrap_or(precision),
        })
    }

    /// [`Execution::resolve`] over a scenario's config.
    pub fn for_scenario(
        scenario: &Scenario,
        over: Overrides,
    ) -> Result<Self, crate::limits::LimitError> {
        Self::resolve(scenario.backend, scenario.gpu_precision, over)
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

/// A backend chosen for a batch of episodes, before they run: a caller can record which
/// backend it is (a results file's header) before the first episode ends.
pub struct Runner {
    made: crate::rollout::MadeBackend,
    threads: usize,
}

impl Runner {
    /// Makes the backend `exec` names, sized for the largest budget and horizon of
    /// `scenarios` (a sweep's combinations may differ), for `episodes` episodes of the
    /// first scenario's shape (what `auto` decides on).
    pub fn new(
        exec: Execution,
        scenarios: &[&Scenario],
        episodes: usize,
    ) -> Result<Self, RunnerError> {
        let max_steps = scenarios
            .iter()
            .map(|s| s.max_belief_samples())
            .max()
            .unwrap_or(2);
        let max_depth = scenarios
            .iter()
            .map(|s| s.settings.horizon)
            .max()
            .unwrap_or(1);
        let workload = match scenarios.first() {
            Some(s) => s.workload(episodes),
            None => crate::rollout::select::Workload {
                episodes: 0,
                simulations_per_episode: 0,
                planning_calls: 1,
                simulations_per_wave: 1,
                rollouts_per_leaf: 1,
                depth: 1,
                noise_ratio: 1.0,
            },
        };
        // The largest table any scenario asks for (a sweep may vary the key).
        let table_cells = scenarios
            .iter()
            .map(|s| s.gpu_table_cells)
            .max()
            .unwrap_or(crate::rollout::gpu::DEFAULT_TABLE_CELLS);
        let made = make_backend(
            exec.backend,
            exec.threads,
            crate::rollout::GpuSizes {
                max_samples: max_steps,
                max_depth,
                table_cells,
            },
            exec.precision,
            &workload,
        )?;
        Ok(Self {
            made,
            threads: exec.threads,
        })
    }

    /// What `auto` resolved to ([`BackendKind::Cpu`] or [`BackendKind::Gpu`]).
    pub fn kind(&self) -> BackendKind {
        self.made.kind
    }

    /// The backend and arithmetic the episodes compute in, as results headers name them:
    /// ("cpu", "f64"), ("gpu", "f64") or ("gpu", "f32").
    pub fn identity(&self) -> (&'static str, &'static str) {
        match (self.made.kind, self.made.precision) {
            (BackendKind::Gpu, Precision::F32) => ("gpu", "f32"),
            (BackendKind::Gpu, Precision::F64) => ("gpu", "f64"),
            _ => ("cpu", "f64"),
        }
    }

    /// Runs every job and returns the results in job order (see [`run_episodes`]).
    /// `stop()` is asked before each CPU episode starts: once it says so, the episodes
    /// not yet started are skipped (their results are missing from the returned list,
    /// which then holds the finished ones in job order). A lockstep batch runs whole.
    pub fn run(
        self,
        jobs: &[Job<'_>],
        on_step: impl Fn(usize, &StepRecord) + Sync,
        on_finish: impl Fn(usize, &EpisodeResult) + Sync,
        stop: impl Fn() -> bool + Sync,
    ) -> Result<Ran, RunnerError> {
        let made = self.made;
        let mut message = made.message;
        let results = if made.kind == BackendKind::Cpu {
            drop(made.backend);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(self.threads)
                .build()
                .map_err(|e| RunnerError::ThreadPool {
                    threads: self.threads,
                    message: e.to_string(),
                })?;
            let pool_threads = pool.current_num_threads();
            message = format!(
                "{message}; at most {} at a time on {pool_threads} thread(s)",
                jobs.len().clamp(1, pool_threads)
            );
            let results: Vec<Result<Option<EpisodeResult>, EpisodeError>> = pool.install(|| {
                jobs.par_iter()
                    .enumerate()
                    .map(|(i, job)| {
                        if stop() {
                            return Ok(None);
                        }
                        let mut be = CpuBackend::new(1);
                        let r = run_episode_with(job.scenario, job.seed, &mut be, |rec| {
                            on_step(i, rec)
                        })?;
                        on_finish(i, &r);
                        Ok(Some(r))
                    })
                    .collect()
            });
            let mut done = Vec::with_capacity(results.len());
            for r in results {
                done.extend(r?);
            }
            done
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
    if jobs.is_empty() {
        return Ok(Ran {
            results: Vec::new(),
            backend: "backend: none (no episodes to run)".into(),
            kind: exec.backend,
        });
    }
    let scenarios: Vec<&Scenario> = jobs.iter().map(|j| j.scenario).collect();
    Runner::new(exec, &scenarios, jobs.len())?.run(jobs, on_step, on_finish, || false)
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
