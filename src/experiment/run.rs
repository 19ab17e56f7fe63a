//! Running a grid search: skip finished jobs, run the rest (episode-parallel on the CPU,
//! lockstep on the GPU), append each result the moment its episode ends.

use std::path::Path;
use std::sync::Mutex;

use super::grid::{GridSearch, Shard};
use super::jsonl::EpisodeLine;
use super::results_file::{ResultsError, ResultsWriter};
use super::sweep::{Sweep, SweepJob};
use crate::config::ConfigError;
use crate::runner::{Execution, Runner, RunnerError};

/// Errors of a grid search.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error(transparent)]
    Runner(#[from] RunnerError),
    #[error(transparent)]
    Config(#[from] ConfigError),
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
    exec: Execution,
    on_episode: impl Fn() + Sync,
) -> Result<RunOutcome, RunError> {
    run_sweep(&search.sweep()?, shard, dir, resume, exec, on_episode)
}

/// Runs the shard's unfinished jobs of `sweep`, appending to `dir/results.jsonl`: the one
/// implementation behind `sweep` and `grid-search`.
pub fn run_sweep(
    search: &Sweep,
    shard: Shard,
    dir: &Path,
    resume: bool,
    exec: Execution,
    on_episode: impl Fn() + Sync,
) -> Result<RunOutcome, RunError> {
    crate::limits::threads(exec.threads)?;
    // One writer per directory: a second process is refused here, before any work.
    let _lock = super::outdir::lock(dir)?;
    let path = dir.join("results.jsonl");
    let mut header = search.header(shard);
    // The finished jobs first (read only), so the backend is sized for what is left and
    // the file's backend can be checked against the one this run uses.
    let finished: std::collections::HashSet<String> = if resume && path.exists() {
        super::results_file::load(&path)?
            .episodes
            .into_iter()
            .map(|e| e.key)
            .collect()
    } else {
        Default::default()
    };
    let todo: Vec<SweepJob> = search
        .jobs()
        .into_iter()
        .filter(|j| shard.contains(j.index) && !finished.contains(&j.key))
        .collect();
    let scenarios: Vec<&crate::scenario::Scenario> =
        search.combos.iter().map(|c| &c.scenario).collect();
    let runner = Runner::new(exec, &scenarios, todo.len())?;
    let (kind, precision) = runner.identity();
    header.backend = Some(kind.into());
    header.precision = Some(precision.into());
    let (writer, done) = ResultsWriter::open(&path, &header, resume)?;
    // Jobs whose line was dropped by the repair run again too.
    let done_keys: std::collections::HashSet<&str> = done.iter().map(|e| e.key.as_str()).collect();
    let todo: Vec<SweepJob> = search
        .jobs()
        .into_iter()
        .filter(|j| shard.contains(j.index) && !done_keys.contains(j.key.as_str()))
        .collect();
    let jobs: Vec<crate::runner::Job> = todo
        .iter()
        .map(|j| crate::runner::Job {
            scenario: search.scenario_for(j),
            seed: j.seed,
        })
        .collect();
    let writer = Mutex::new(writer);
    let write_error: Mutex<Option<ResultsError>> = Mutex::new(None);
    // Lines in the order their episodes finished (as they were appended).
    let lines = Mutex::new(Vec::new());
    let ran = runner.run(
        &jobs,
        |_, _| {},
        |i, r| {
            let line = search.episode_line(&todo[i], r);
            if let Err(e) = writer.lock().expect("no writer panicked").append(&line) {
                write_error
                    .lock()
                    .expect("no writer panicked")
                    .get_or_insert(e);
            }
            on_episode();
            lines.lock().expect("no writer panicked").push(line);
        },
        // After a failed append the run stops: episodes not yet started are skipped.
        || writer.lock().expect("no writer panicked").failed(),
    )?;
    if let Some(e) = write_error.into_inner().expect("no writer panicked") {
        return Err(e.into());
    }
    let backend_line = ran.backend;
    let new_lines = lines.into_inner().expect("no writer panicked");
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
