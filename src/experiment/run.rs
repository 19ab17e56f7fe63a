//! Running a grid search: skip finished jobs, run the rest (episode-parallel on the CPU,
//! lockstep on the GPU), append each result the moment its episode ends.

use std::path::Path;
use std::sync::Mutex;

use rayon::prelude::*;

use super::grid::{GridSearch, Shard};
use super::results::{EpisodeLine, ResultsError, ResultsWriter};
use super::sweep::{Job, Sweep};
use crate::batch::run_lockstep_with;
use crate::config::Config;
use crate::episode::{run_episode_with, EpisodeError};
use crate::rollout::cpu::CpuBackend;
use crate::rollout::gpu::GpuError;
use crate::rollout::{make_backend, BackendKind};

/// Errors of a grid search.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    OutDir(#[from] super::outdir::OutDirError),
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

/// What a run did.
#[derive(Debug)]
pub struct RunOutcome {
    /// Every finished episode of the shard (earlier runs' included), in job order.
    pub episodes: Vec<EpisodeLine>,
    /// Episodes this run computed.
    pub ran: usize,
    /// The backend line ("backend: ...").
    pub backend: String,
}

/// Runs the shard's unfinished jobs of `search`, appending to `dir/results.jsonl`.
/// `on_episode` is called once per episode this run finishes.
pub fn run_grid_search(
    search: &GridSearch,
    shard: Shard,
    dir: &Path,
    resume: bool,
    backend: BackendKind,
    threads: usize,
    on_episode: impl Fn() + Sync,
) -> Result<RunOutcome, RunError> {
    run_sweep(
        &search.sweep(),
        shard,
        dir,
        resume,
        backend,
        threads,
        on_episode,
    )
}

/// Runs the shard's unfinished jobs of `sweep`, appending to `dir/results.jsonl`: the one
/// implementation behind `sweep` and `grid-search`.
pub fn run_sweep(
    search: &Sweep,
    shard: Shard,
    dir: &Path,
    resume: bool,
    backend: BackendKind,
    threads: usize,
    on_episode: impl Fn() + Sync,
) -> Result<RunOutcome, RunError> {
    crate::limits::threads(threads)?;
    // One writer per directory: a second process is refused here, before any work.
    let _lock = super::outdir::lock(dir)?;
    let path = dir.join("results.jsonl");
    let mut header = search.header(shard);
    // The finished jobs first (read only), so the backend is sized for what is left and
    // the file's backend can be checked against the one this run uses.
    let finished: std::collections::HashSet<String> = if resume && path.exists() {
        super::results::load(&path)?
            .episodes
            .into_iter()
            .map(|e| e.key)
            .collect()
    } else {
        Default::default()
    };
    let todo: Vec<Job> = search
        .jobs()
        .into_iter()
        .filter(|j| shard.contains(j.index) && !finished.contains(&j.key))
        .collect();
    let made = make_backend(
        backend,
        threads,
        // A sweep may vary the budget or the horizon: size the backend for the largest.
        search
            .combos
            .iter()
            .map(|c| c.config.episode.steps)
            .max()
            .unwrap_or(search.base.episode.steps),
        search
            .combos
            .iter()
            .map(|c| c.config.search_settings().horizon)
            .max()
            .unwrap_or(search.base.search_settings().horizon),
        search.base.gpu_precision,
        &crate::rollout::select::Workload::of(&search.base, todo.len()),
    )?;
    let (kind, precision) = identity(&made);
    header.backend = Some(kind.into());
    header.precision = Some(precision.into());
    let (writer, done) = ResultsWriter::open(&path, &header, resume)?;
    // Jobs whose line was dropped by the repair run again too.
    let done_keys: std::collections::HashSet<&str> = done.iter().map(|e| e.key.as_str()).collect();
    let todo: Vec<Job> = search
        .jobs()
        .into_iter()
        .filter(|j| shard.contains(j.index) && !done_keys.contains(j.key.as_str()))
        .collect();
    let configs: Vec<&Config> = todo.iter().map(|j| search.config_for(j)).collect();
    let writer = Mutex::new(writer);
    let write_error: Mutex<Option<ResultsError>> = Mutex::new(None);
    let mut new_lines: Vec<EpisodeLine> = Vec::new();
    let record = |job: &Job, r: &crate::episode::EpisodeResult| -> EpisodeLine {
        let line = search.episode_line(job, r);
        if let Err(e) = writer.lock().expect("no writer panicked").append(&line) {
            write_error
                .lock()
                .expect("no writer panicked")
                .get_or_insert(e);
        }
        on_episode();
        line
    };
    // After a failed append the run stops: episodes not yet started are skipped.
    let stopped = || writer.lock().expect("no writer panicked").failed();
    let backend_line = made.message.clone();
    if made.kind == BackendKind::Cpu {
        drop(made.backend);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool builds");
        let lines: Vec<Result<Option<EpisodeLine>, EpisodeError>> = pool.install(|| {
            todo.par_iter()
                .zip(configs.par_iter())
                .map(|(job, cfg)| {
                    if stopped() {
                        return Ok(None);
                    }
                    let mut be = CpuBackend::new(1);
                    let r = run_episode_with(cfg, job.seed, &mut be, |_| {})?;
                    Ok(Some(record(job, &r)))
                })
                .collect()
        });
        for l in lines {
            new_lines.extend(l?);
        }
    } else {
        let mut be = made.backend;
        let jobs: Vec<(&Config, u64)> = configs
            .iter()
            .zip(&todo)
            .map(|(c, j)| (*c, j.seed))
            .collect();
        let lines = Mutex::new(Vec::new());
        run_lockstep_with(
            &jobs,
            be.as_mut(),
            |_, _| {},
            |i, r| {
                let l = record(&todo[i], r);
                lines.lock().expect("no writer panicked").push(l);
            },
        )?;
        new_lines = lines.into_inner().expect("no writer panicked");
    }
    if let Some(e) = write_error.into_inner().expect("no writer panicked") {
        return Err(e.into());
    }
    let ran = new_lines.len();
    let mut episodes = done;
    episodes.extend(new_lines);
    let order: std::collections::HashMap<String, usize> = search
        .jobs()
        .into_iter()
        .map(|j| (j.key, j.index))
        .collect();
    episodes.sort_by_key(|e| order.get(&e.key).copied().unwrap_or(usize::MAX));
    Ok(RunOutcome {
        episodes,
        ran,
        backend: backend_line,
    })
}

/// The backend and arithmetic a made backend computes in, as results headers name them.
pub fn identity(made: &crate::rollout::MadeBackend) -> (&'static str, &'static str) {
    match made.kind {
        BackendKind::Gpu if made.backend.label() == "gpu-f32" => ("gpu", "f32"),
        BackendKind::Gpu => ("gpu", "f64"),
        _ => ("cpu", "f64"),
    }
}
