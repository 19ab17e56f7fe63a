//! One way to run a config over seeds: the job list (the seeds not kept from an earlier
//! run), the `seed-N` directory layout, each seed's files written the moment its episode
//! ends, the aggregate `summary.json`, and the first write error. `gpomcp run`, the
//! experiment suites and (without an output directory) the Python binding call
//! [`run_seeds`]; a caller follows it through [`SeedEvent`]s (the CLI's progress bar and
//! messages).
//!
//! Taking a directory's lock and deciding what an earlier run's files mean (`--resume`,
//! `--force`) stays with the caller ([`super::outdir`]): a run and a suite lay out their
//! directories differently, and a caller without a directory has neither.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use crate::episode::{EpisodeResult, EpisodeSummary, StepRecord};
use crate::episode_files::{write_atomic, write_episode, WriteError};
use crate::rollout::BackendKind;
use crate::runner::{run_episodes, Execution, Job, RunnerError};
use crate::scenario::Scenario;
use crate::stats::Aggregate;

/// What comes before a seed in the name of its directory.
const SEED_DIR_PREFIX: &str = "seed-";

/// The name of `seed`'s directory in a run of several seeds: `seed-N` (the one spelling
/// every writer and reader of the layout uses).
pub fn seed_dir_name(seed: u64) -> String {
    format!("{SEED_DIR_PREFIX}{seed}")
}

/// `dir/seed-N`.
pub fn seed_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(seed_dir_name(seed))
}

/// The digits of a `seed-N` name (`None` for any other name); the digits may be too many
/// for a `u64`, which still makes the name one of the layout's.
pub fn seed_digits(name: &str) -> Option<&str> {
    name.strip_prefix(SEED_DIR_PREFIX)
        .filter(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
}

/// Where [`run_seeds`] writes its files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout<'a> {
    /// Nothing is written: the caller keeps the results (the Python binding).
    InMemory,
    /// One seed's `steps.csv` and `summary.json` in the directory itself.
    Single(&'a Path),
    /// `DIR/seed-N/` for each seed and the aggregate `DIR/summary.json`.
    PerSeed(&'a Path),
}

/// What [`run_seeds`] reports while it runs, in this order.
#[derive(Debug, Clone, Copy)]
pub enum SeedEvent<'a> {
    /// An episode executed a step (called from several threads at once).
    Step { seed: u64, record: &'a StepRecord },
    /// Every episode ended, before a write error is reported: which backend ran them (and
    /// why) and how many episodes it ran.
    Ran { backend: &'a str, episodes: usize },
    /// Every episode's files are written (before the aggregate is): the episodes run now.
    Written { results: &'a [EpisodeResult] },
}

/// Errors of [`run_seeds`].
#[derive(Debug, thiserror::Error)]
pub enum SeedsError {
    #[error(transparent)]
    Runner(#[from] RunnerError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What [`run_seeds`] did.
#[derive(Debug)]
pub struct SeedsOutcome {
    /// The episodes run now, in the order of their seeds in the request.
    pub results: Vec<EpisodeResult>,
    /// The kept summaries and those of the episodes run now, in seed order.
    pub summaries: Vec<EpisodeSummary>,
    /// Their aggregate (the one `summary.json` holds in [`Layout::PerSeed`]).
    pub aggregate: Aggregate,
    /// Which backend ran and why ("backend: ...", or auto's reasoning).
    pub backend: String,
    /// What `auto` resolved to.
    pub kind: BackendKind,
    /// Wall time of the episodes run now with their files written (not the aggregate's).
    pub seconds: f64,
}

/// The seeds of `seeds` that `kept` (an earlier run's finished seeds) does not hold: the
/// episodes [`run_seeds`] runs.
pub fn to_run(seeds: &[u64], kept: &[EpisodeSummary]) -> Vec<u64> {
    seeds
        .iter()
        .copied()
        .filter(|s| !kept.iter().any(|k| k.seed == *s))
        .collect()
}

/// Runs `scenario` for each of `seeds` that `kept` does not hold, on `exec`, and writes
/// each episode's files by `layout` the moment the episode ends (a later failure cannot
/// take finished results with it), then, for [`Layout::PerSeed`], the aggregate over the
/// kept and new summaries. The first write error fails the run once every episode ended.
pub fn run_seeds(
    scenario: &Scenario,
    seeds: &[u64],
    kept: Vec<EpisodeSummary>,
    exec: Execution,
    layout: Layout<'_>,
    on_event: impl Fn(SeedEvent<'_>) + Sync,
) -> Result<SeedsOutcome, SeedsError> {
    let started = Instant::now();
    let todo = to_run(seeds, &kept);
    let jobs: Vec<Job> = todo.iter().map(|&seed| Job { scenario, seed }).collect();
    // The first error of any writer; the others are likely the same one again.
    let write_error: Mutex<Option<WriteError>> = Mutex::new(None);
    let ran = run_episodes(
        &jobs,
        exec,
        |i, record| {
            on_event(SeedEvent::Step {
                seed: todo[i],
                record,
            })
        },
        |i, r| {
            let dir = match layout {
                Layout::InMemory => return,
                Layout::Single(dir) => dir.to_path_buf(),
                Layout::PerSeed(dir) => seed_dir(dir, todo[i]),
            };
            if let Err(e) = write_episode(&dir, r) {
                write_error
                    .lock()
                    .expect("no writer panicked")
                    .get_or_insert(e);
            }
        },
    )?;
    on_event(SeedEvent::Ran {
        backend: &ran.backend,
        episodes: todo.len(),
    });
    if let Some(e) = write_error.into_inner().expect("no writer panicked") {
        return Err(e.into());
    }
    on_event(SeedEvent::Written {
        results: &ran.results,
    });
    let mut summaries = kept;
    summaries.extend(ran.results.iter().map(|r| r.summary.clone()));
    summaries.sort_by_key(|s| s.seed);
    let seconds = started.elapsed().as_secs_f64();
    let aggregate = Aggregate::of(&summaries);
    if let Layout::PerSeed(dir) = layout {
        write_atomic(
            &dir.join("summary.json"),
            &serde_json::to_vec_pretty(&aggregate).expect("aggregates serialise"),
        )?;
    }
    Ok(SeedsOutcome {
        results: ran.results,
        summaries,
        aggregate,
        backend: ran.backend,
        kind: ran.kind,
        seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn small() -> Scenario {
        let mut cfg = Config::from_toml(
            include_str!("../../configs/test-small.toml"),
            Path::new("test-small.toml"),
        )
        .unwrap();
        cfg.episode.steps = 6;
        cfg.episode.total_simulations = 100;
        cfg.build().unwrap()
    }

    #[test]
    fn a_seed_directory_is_named_and_read_back_one_way() {
        assert_eq!(seed_dir_name(12), "seed-12");
        assert_eq!(seed_dir(Path::new("out"), 3), Path::new("out/seed-3"));
        assert_eq!(
            seed_digits(&seed_dir_name(u64::MAX)),
            Some("18446744073709551615")
        );
        for other in ["seed-", "seed-1x", "seeds-1", "summary.json"] {
            assert_eq!(seed_digits(other), None, "{other}");
        }
    }

    #[test]
    fn seeds_run_alike_in_memory_and_on_disk_and_kept_ones_are_not_rerun() {
        let scenario = small();
        let exec = Execution {
            threads: 2,
            ..Execution::SEQUENTIAL_CPU
        };
        let events = Mutex::new(Vec::new());
        let memory = run_seeds(
            &scenario,
            &[0, 1],
            Vec::new(),
            exec,
            Layout::InMemory,
            |e| {
                let name = match e {
                    SeedEvent::Step { .. } => return,
                    SeedEvent::Ran { episodes, .. } => format!("ran {episodes}"),
                    SeedEvent::Written { results } => format!("written {}", results.len()),
                };
                events.lock().unwrap().push(name);
            },
        )
        .unwrap();
        assert_eq!(events.into_inner().unwrap(), ["ran 2", "written 2"]);
        assert_eq!(memory.results.len(), 2);
        assert_eq!(memory.aggregate.runs, 2);

        let dir = tempfile::tempdir().unwrap();
        // Seed 0 kept from an earlier run: only seed 1 runs, the aggregate covers both.
        let kept = vec![memory.summaries[0].clone()];
        let disk = run_seeds(
            &scenario,
            &[0, 1],
            kept,
            exec,
            Layout::PerSeed(dir.path()),
            |_| {},
        )
        .unwrap();
        assert_eq!(disk.results.len(), 1);
        assert_eq!(disk.results[0].summary.seed, 1);
        let reward =
            |s: &[EpisodeSummary]| -> Vec<f64> { s.iter().map(|s| s.accumulated_reward).collect() };
        assert_eq!(reward(&disk.summaries), reward(&memory.summaries));
        assert!(seed_dir(dir.path(), 1).join("steps.csv").is_file());
        assert!(
            !seed_dir(dir.path(), 0).exists(),
            "a kept seed is not written again"
        );
        let written: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(written["seeds"], serde_json::json!([0, 1]));

        // One seed in the directory itself, no aggregate.
        let one = tempfile::tempdir().unwrap();
        run_seeds(
            &scenario,
            &[4],
            Vec::new(),
            exec,
            Layout::Single(one.path()),
            |_| {},
        )
        .unwrap();
        assert!(one.path().join("steps.csv").is_file());
        assert!(!seed_dir(one.path(), 4).exists());
    }
}
