//! Running a grid search: skip finished jobs, run the rest (episode-parallel on the CPU,
//! lockstep on the GPU), append each result the moment its episode ends.

use std::path::Path;
use std::sync::Mutex;

use super::grid::{GridSearch, Shard};
use super::results::{EpisodeLine, ResultsError, ResultsWriter};
use super::sweep::{Job, Sweep};
use crate::config::ConfigError;
use crate::runner::{run_episodes, Execution, RunnerError};

/// Errors of a grid search.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error(transparent)]
    Runner(#[from] RunnerError),
    #[error(transparent)]
    Config(#[from] ConfigError),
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
    let path = dir.join("results.jsonl");
    let (writer, done) = ResultsWriter::open(&path, &search.header(shard), resume)?;
    let finished: std::collections::HashSet<String> = done.iter().map(|e| e.key.clone()).collect();
    let todo: Vec<Job> = search
        .jobs()
        .into_iter()
        .filter(|j| shard.contains(j.index) && !finished.contains(&j.key))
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
    let ran = run_episodes(
        &jobs,
        exec,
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
