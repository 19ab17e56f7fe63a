//! Output directories: one writer at a time (an advisory lock naming its holder's pid),
//! and the rule that `run --out` and `experiment --out` never write into an earlier run's
//! results unless told how (`--resume` keeps finished seeds, `--force` clears them first).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use super::seeds::{seed_digits, seed_dir};
use crate::episode::EpisodeSummary;

/// The lock file every writer of a directory holds (it stays behind, empty of meaning
/// once its holder exits: the lock is the kernel's, released with the process).
pub const LOCK_FILE: &str = ".gpomcp.lock";

/// Errors of an output directory.
#[derive(Debug, thiserror::Error)]
pub enum OutDirError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{dir} is in use by another gpomcp process (pid {pid}); wait for it to finish or choose another --out")]
    Locked { dir: PathBuf, pid: String },
    #[error("{dir} holds results of an earlier run ({found}); pass --resume to keep its finished seeds, --force to clear it first, or choose another --out")]
    NotEmpty { dir: PathBuf, found: String },
    #[error("{dir}: --force clears only gpomcp's own results, but it also holds {found}; clear it yourself or choose another --out")]
    Foreign { dir: PathBuf, found: String },
    #[error("{path}: written by a different configuration or seed; --resume continues only the same run (choose another --out, or --force to replace it)")]
    Mismatch { path: PathBuf },
    #[error("{dir} holds {found}, and this is {this}: the two lay their files out differently (one seed: DIR/steps.csv and DIR/summary.json; several: DIR/seed-N/ and an aggregate DIR/summary.json), so --resume cannot continue it; --force replaces it, or choose another --out")]
    Layout {
        dir: PathBuf,
        found: &'static str,
        this: &'static str,
    },
    #[error("{dir} holds results this run would not write ({found}); --resume continues only the same run, with the same or more seeds (pass them all), --force clears it first, or choose another --out")]
    Stale { dir: PathBuf, found: String },
    #[error("{dir}: --resume of the wallclock suite would time one config's episodes in two processes (its one-thread total is one measurement); --force runs it afresh, or choose another --out")]
    WallclockResume { dir: PathBuf },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> OutDirError + '_ {
    move |e| OutDirError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// An exclusive hold on an output directory, released when dropped (or when the process
/// dies: the kernel drops the lock with the file descriptor, so no stale lock survives a
/// `kill -9`).
#[derive(Debug)]
pub struct DirLock {
    _file: File,
    pub dir: PathBuf,
}

/// Creates `dir` if needed and takes its lock, refusing at once (naming the holder's pid)
/// when another process holds it.
pub fn lock(dir: &Path) -> Result<DirLock, OutDirError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io(&path))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            let pid = pid.trim();
            return Err(OutDirError::Locked {
                dir: dir.to_path_buf(),
                pid: if pid.is_empty() {
                    "unknown".into()
                } else {
                    pid.into()
                },
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
    }
    // The holder's pid, for the message a second writer gets.
    file.set_len(0).map_err(io(&path))?;
    file.rewind().map_err(io(&path))?;
    write!(file, "{}", std::process::id()).map_err(io(&path))?;
    file.sync_data().map_err(io(&path))?;
    Ok(DirLock {
        _file: file,
        dir: dir.to_path_buf(),
    })
}

/// How `run --out` treats a directory that already holds results.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    /// Refuse it.
    Refuse,
    /// Keep its finished seeds (same config and seed) and run only the others.
    Resume,
    /// Remove gpomcp's own results from it first.
    Force,
}

impl Existing {
    /// From `run`'s or `experiment`'s `--resume` and `--force` (clap refuses both at once).
    pub fn from_flags(resume: bool, force: bool) -> Self {
        match (resume, force) {
            (true, _) => Existing::Resume,
            (_, true) => Existing::Force,
            _ => Existing::Refuse,
        }
    }
}

/// Whether `name` is a file or directory `run` writes.
fn is_run_output(name: &str) -> bool {
    matches!(name, "steps.csv" | "summary.json" | LOCK_FILE)
        || seed_digits(name).is_some()
        || is_temp_name(name)
}

/// Whether `name` is one of [`crate::episode_files::write_atomic`]'s temporary files.
pub fn is_temp_name(name: &str) -> bool {
    name.ends_with(".tmp") && name.contains(".gpomcp-")
}

fn entries(dir: &Path) -> Result<Vec<String>, OutDirError> {
    let mut names = Vec::new();
    match std::fs::read_dir(dir) {
        Ok(rd) => {
            for e in rd {
                let e = e.map_err(io(dir))?;
                names.push(e.file_name().to_string_lossy().into_owned());
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io(dir)(e)),
    }
    names.sort();
    Ok(names)
}

fn listing(names: &[String]) -> String {
    let shown: Vec<&str> = names.iter().take(4).map(String::as_str).collect();
    let more = names.len().saturating_sub(shown.len());
    if more > 0 {
        format!("{} and {more} more", shown.join(", "))
    } else {
        shown.join(", ")
    }
}

/// Prepares `dir` (already locked by the caller) for a `run` of `seeds` with the config
/// TOML `config`; `per_seed` says whether each seed has its own `seed-N` directory.
/// Returns the summaries of the seeds a resumed run keeps (they are not run again).
pub fn prepare_run(
    dir: &Path,
    existing: Existing,
    config: &str,
    seeds: &[u64],
    per_seed: bool,
) -> Result<Vec<EpisodeSummary>, OutDirError> {
    let names: Vec<String> = entries(dir)?
        .into_iter()
        .filter(|n| n != LOCK_FILE)
        .collect();
    if names.is_empty() {
        return Ok(Vec::new());
    }
    match existing {
        Existing::Refuse => Err(OutDirError::NotEmpty {
            dir: dir.to_path_buf(),
            found: listing(&names),
        }),
        Existing::Force => {
            clear_ours(dir, &names, |n| {
                is_run_output(n) && only_run_files(&dir.join(n))
            })?;
            Ok(Vec::new())
        }
        Existing::Resume => {
            check_layout(dir, &names, per_seed)?;
            if per_seed {
                let stale = stale_seeds(dir, seeds)?;
                if !stale.is_empty() {
                    return Err(OutDirError::Stale {
                        dir: dir.to_path_buf(),
                        found: listing(&stale),
                    });
                }
            }
            let mut kept = Vec::new();
            for &seed in seeds {
                let d = if per_seed {
                    seed_dir(dir, seed)
                } else {
                    dir.to_path_buf()
                };
                kept.extend(finished(&d, config, seed)?);
            }
            Ok(kept)
        }
    }
}

/// The summary of `seed` in `d` (`d/summary.json` and `d/steps.csv`) when it finished under
/// `config`; `None` when it has not finished; an error when another run wrote it.
fn finished(d: &Path, config: &str, seed: u64) -> Result<Option<EpisodeSummary>, OutDirError> {
    let summary = d.join("summary.json");
    // A seed counts as finished only with both of its files (each written atomically,
    // summary.json last).
    if !(summary.is_file() && d.join("steps.csv").is_file()) {
        return Ok(None);
    }
    let bytes = std::fs::read(&summary).map_err(io(&summary))?;
    let s: EpisodeSummary = serde_json::from_slice(&bytes).map_err(|e| OutDirError::Io {
        path: summary.clone(),
        message: format!("not a summary gpomcp wrote ({e}); --force replaces it"),
    })?;
    if s.seed != seed || s.config != config {
        return Err(OutDirError::Mismatch { path: summary });
    }
    Ok(Some(s))
}

/// The seed of a `seed-N` name.
fn seed_of(name: &str) -> Option<u64> {
    seed_digits(name)?.parse().ok()
}

/// The `seed-N` directories of `dir` whose seed is not in `seeds`: a resumed run would
/// leave them beside its own, and `plot` would draw them with its results.
fn stale_seeds(dir: &Path, seeds: &[u64]) -> Result<Vec<String>, OutDirError> {
    Ok(entries(dir)?
        .into_iter()
        .filter(|n| seed_of(n).is_some_and(|s| !seeds.contains(&s)) && dir.join(n).is_dir())
        .collect())
}

/// Refuses to resume a run of one layout in a directory of the other: a single seed writes
/// `DIR/steps.csv` and its own `DIR/summary.json`, several seeds `DIR/seed-N/` and an
/// aggregate `DIR/summary.json` (which one resumed in the other's layout would overwrite).
fn check_layout(dir: &Path, names: &[String], per_seed: bool) -> Result<(), OutDirError> {
    let seed_dirs = names
        .iter()
        .any(|n| seed_of(n).is_some() && dir.join(n).is_dir());
    // The top summary.json says which it is: an aggregate has `runs`, an episode `seed`.
    let top: Option<serde_json::Value> = std::fs::read(dir.join("summary.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let aggregate = top.as_ref().is_some_and(|v| v.get("runs").is_some());
    let episode = top
        .as_ref()
        .is_some_and(|v| v.get("runs").is_none() && v.get("seed").is_some());
    let single = dir.join("steps.csv").exists() || episode;
    let multi = seed_dirs || aggregate;
    let (found, this) = if per_seed && single {
        (
            "a single-seed run (steps.csv, summary.json)",
            "a run of several seeds (--seeds)",
        )
    } else if !per_seed && multi {
        (
            "a run of several seeds (seed-N/, an aggregate summary.json)",
            "a single-seed run",
        )
    } else {
        return Ok(());
    };
    Err(OutDirError::Layout {
        dir: dir.to_path_buf(),
        found,
        this,
    })
}

/// The files an experiment writes at the top of its directory besides the configs' own
/// directories (`table.md`, the adaptive suite's figures) and the figures `plot` adds.
const SUITE_FILES: &[&str] = &[
    "table.md",
    "allocation-per-step.svg",
    "allocation-cumulative.svg",
    "reward.svg",
    "rollouts.svg",
    "trajectories.svg",
    "allocation-per-step.png",
    "allocation-cumulative.png",
    "reward.png",
    "rollouts.png",
    "trajectories.png",
];

/// Whether `path` is a directory holding only a suite config's results: its aggregate
/// `summary.json` and `seed-N` directories of `run`'s per-seed files.
fn is_config_results(path: &Path) -> bool {
    path.is_dir()
        && entries(path).is_ok_and(|names| {
            names.iter().all(|n| {
                n == "summary.json"
                    || is_temp_name(n)
                    || (seed_of(n).is_some()
                        && path.join(n).is_dir()
                        && only_run_files(&path.join(n)))
            })
        })
}

/// Prepares `dir` (already locked by the caller) for an `experiment` whose configs are
/// `configs` (each config's directory name and the config TOML its episodes record) over
/// `seeds`. Returns, per config, the summaries of the seeds a resumed run keeps (in seed
/// order; they are not run again).
///
/// Resuming refuses what the run would leave beside its own results for `plot` to draw:
/// `seed-N` directories of other seeds, and results directories of configs it does not
/// run (another suite's or another environment's).
pub fn prepare_suite(
    dir: &Path,
    existing: Existing,
    configs: &[(String, String)],
    seeds: &[u64],
) -> Result<Vec<Vec<EpisodeSummary>>, OutDirError> {
    let names: Vec<String> = entries(dir)?
        .into_iter()
        .filter(|n| n != LOCK_FILE)
        .collect();
    let none = vec![Vec::new(); configs.len()];
    if names.is_empty() {
        return Ok(none);
    }
    let ours = |n: &String| {
        is_temp_name(n) || SUITE_FILES.contains(&n.as_str()) || is_config_results(&dir.join(n))
    };
    match existing {
        Existing::Refuse => Err(OutDirError::NotEmpty {
            dir: dir.to_path_buf(),
            found: listing(&names),
        }),
        Existing::Force => {
            clear_ours(dir, &names, ours)?;
            Ok(none)
        }
        Existing::Resume => {
            let mut stale: Vec<String> = names
                .iter()
                .filter(|n| {
                    !configs.iter().any(|(c, _)| c == *n)
                        && dir.join(n).is_dir()
                        && is_config_results(&dir.join(n))
                })
                .cloned()
                .collect();
            for (name, _) in configs {
                let d = dir.join(name);
                for n in stale_seeds(&d, seeds)? {
                    stale.push(format!("{name}/{n}"));
                }
            }
            if !stale.is_empty() {
                return Err(OutDirError::Stale {
                    dir: dir.to_path_buf(),
                    found: listing(&stale),
                });
            }
            configs
                .iter()
                .map(|(name, config)| {
                    let mut kept = Vec::new();
                    for &seed in seeds {
                        kept.extend(finished(&seed_dir(&dir.join(name), seed), config, seed)?);
                    }
                    Ok(kept)
                })
                .collect()
        }
    }
}

/// Whether `path` is a file, or a directory holding only `run`'s per-seed files.
fn only_run_files(path: &Path) -> bool {
    if !path.is_dir() {
        return true;
    }
    entries(path).is_ok_and(|names| {
        names
            .iter()
            .all(|n| matches!(n.as_str(), "steps.csv" | "summary.json") || is_temp_name(n))
    })
}

/// `--force`: removes the entries `names` of `dir`, all of them gpomcp's own by `ours`;
/// refuses (removing nothing) when any is not.
fn clear_ours(
    dir: &Path,
    names: &[String],
    ours: impl Fn(&String) -> bool,
) -> Result<(), OutDirError> {
    let foreign: Vec<String> = names.iter().filter(|n| !ours(n)).cloned().collect();
    if !foreign.is_empty() {
        return Err(OutDirError::Foreign {
            dir: dir.to_path_buf(),
            found: listing(&foreign),
        });
    }
    for n in names {
        let p = dir.join(n);
        if p.is_dir() {
            std::fs::remove_dir_all(&p).map_err(io(&p))?;
        } else {
            std::fs::remove_file(&p).map_err(io(&p))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let held = lock(dir.path()).unwrap();
        // flock locks belong to the open file description: a second open in this very
        // process conflicts just as another process's would.
        match lock(dir.path()) {
            Err(OutDirError::Locked { pid, .. }) => {
                assert_eq!(pid, std::process::id().to_string())
            }
            other => panic!("expected Locked, got {other:?}"),
        }
        drop(held);
        lock(dir.path()).unwrap();
    }

    #[test]
    fn output_names_are_recognised() {
        assert!(is_run_output("seed-12"));
        assert!(!is_run_output("seed-"));
        assert!(!is_run_output("seed-1x"));
        assert!(is_run_output("summary.json"));
        assert!(is_run_output("summary.json.gpomcp-12-3.tmp"));
        assert!(!is_run_output("notes.txt"));
    }
}
