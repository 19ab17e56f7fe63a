//! Output directories: one writer at a time (an advisory lock naming its holder's pid),
//! and the rule that `run --out` never writes into an earlier run's results unless told
//! how (`--resume` keeps finished seeds, `--force` clears them first).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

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
    /// From `run`'s `--resume` and `--force` (clap refuses both at once).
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
        || name
            .strip_prefix("seed-")
            .is_some_and(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        || is_temp_name(name)
}

/// Whether `name` is one of [`crate::results::write_atomic`]'s temporary files.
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
            let foreign: Vec<String> = names
                .iter()
                .filter(|n| !is_run_output(n) || !only_run_files(&dir.join(n)))
                .cloned()
                .collect();
            if !foreign.is_empty() {
                return Err(OutDirError::Foreign {
                    dir: dir.to_path_buf(),
                    found: listing(&foreign),
                });
            }
            for n in &names {
                let p = dir.join(n);
                if p.is_dir() {
                    std::fs::remove_dir_all(&p).map_err(io(&p))?;
                } else {
                    std::fs::remove_file(&p).map_err(io(&p))?;
                }
            }
            Ok(Vec::new())
        }
        Existing::Resume => {
            let mut kept = Vec::new();
            for &seed in seeds {
                let d = if per_seed {
                    dir.join(format!("seed-{seed}"))
                } else {
                    dir.to_path_buf()
                };
                let summary = d.join("summary.json");
                // A seed counts as finished only with both of its files (each written
                // atomically, summary.json last).
                if !(summary.is_file() && d.join("steps.csv").is_file()) {
                    continue;
                }
                let bytes = std::fs::read(&summary).map_err(io(&summary))?;
                let s: EpisodeSummary =
                    serde_json::from_slice(&bytes).map_err(|e| OutDirError::Io {
                        path: summary.clone(),
                        message: format!("not a summary gpomcp wrote ({e}); --force replaces it"),
                    })?;
                if s.seed != seed || s.config != config {
                    return Err(OutDirError::Mismatch { path: summary });
                }
                kept.push(s);
            }
            Ok(kept)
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
