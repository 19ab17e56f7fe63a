//! Crash-safe results: one JSON line per finished episode, appended and synced to disk.
//!
//! The first line is a header naming the search and a fingerprint of its configuration,
//! so a results file written by another configuration is refused instead of mixed in. A
//! run that is killed loses only the episodes in flight; a last line cut short (power
//! loss) is detected, dropped, and its episode run again on resume. Every line read back
//! (on resume, by [`super::merge`]) must be a job of the header's configuration — its key, seed
//! and parameters — and of its shard, or the file is refused naming the line.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use super::jsonl::{fingerprint, EpisodeLine, Header};

/// Errors of a results file.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: written by a different configuration (hash {found}, this search is {expected}); use another --out directory")]
    ConfigMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{path}: written by the {found} backend, this run is {expected}; use another --out directory (results of different backends differ)")]
    BackendMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{path}: line {line} is not a valid result ({message}); only one damaged line (a write cut short) can be repaired")]
    Corrupt {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: episode {key} appears twice (lines {first} and {second})")]
    Duplicate {
        path: PathBuf,
        key: String,
        first: usize,
        second: usize,
    },
    #[error("{path}: cannot append ({message}); the file was truncated back to its last complete line ({episodes} episodes kept) and the run stopped: free space and rerun with --resume")]
    Append {
        path: PathBuf,
        message: String,
        episodes: usize,
    },
    #[error(
        "{path}: episode {key} has a non-finite {field}; results files hold only finite numbers"
    )]
    NonFinite {
        path: PathBuf,
        key: String,
        field: &'static str,
    },
    #[error("{path}: line {line}: {message}")]
    ForeignRow {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: holds shard {found}, this run is shard {expected}; resume a shard with its own --shard, or use another --out directory")]
    ShardMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("merge: the output {out} is the input {input}; merging would overwrite it: choose another --out")]
    OutIsInput { out: PathBuf, input: PathBuf },
    #[error("merge: incomplete: {present} of {jobs} jobs present, {missing} missing ({detail}); pass --partial to merge them anyway")]
    Incomplete {
        present: usize,
        jobs: u64,
        missing: u64,
        detail: String,
    },
}

/// What an existing results file holds.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub header: Header,
    pub episodes: Vec<EpisodeLine>,
    /// The line number (1-based) of each of `episodes`, for messages.
    pub lines: Vec<usize>,
    /// Whether a cut-short last line was found (and must be dropped before appending).
    pub truncated_tail: bool,
    /// The line number of a damaged line inside the file (a write cut short, then more
    /// lines appended after it), dropped from `episodes`; its episode runs again.
    pub damaged_line: Option<usize>,
    /// Byte length of the valid part of the file.
    valid_len: u64,
}

/// The episode a damaged line ends with, if any: a write cut short and followed by a
/// complete line leaves `{"key":"a",..{"key":"b",...}` — the complete line `b` is the
/// text from its last `{"key":`.
fn trailing_episode(line: &[u8]) -> Option<EpisodeLine> {
    const START: &[u8] = b"{\"key\":";
    let at = (1..line.len())
        .rev()
        .find(|&i| line[i..].starts_with(START))?;
    serde_json::from_slice(&line[at..]).ok()
}

/// Reads a results file: the header, every complete episode line, and whether the last
/// line was cut short. One damaged line inside the file (a torn write followed by later
/// appends) is tolerated and reported in [`Loaded::damaged_line`]; a complete line
/// glued to its end is kept. More damage than that is an error.
pub fn load(path: &Path) -> Result<Loaded, ResultsError> {
    let io = |e: std::io::Error| ResultsError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let text = std::fs::read(path).map_err(io)?;
    let mut lines: Vec<(usize, &[u8])> = Vec::new();
    let mut start = 0;
    for (i, &b) in text.iter().enumerate() {
        if b == b'\n' {
            lines.push((start, &text[start..i]));
            start = i + 1;
        }
    }
    // A final segment without its newline was cut short (every line is written with one).
    let tail_cut = start < text.len();
    let corrupt = |line: usize, message: String| ResultsError::Corrupt {
        path: path.to_path_buf(),
        line,
        message,
    };
    let (_, first) = lines
        .first()
        .ok_or_else(|| corrupt(1, "no header line".into()))?;
    let header: Header = serde_json::from_slice(first).map_err(|e| corrupt(1, e.to_string()))?;
    if header.format != "gpomcp-results" {
        return Err(corrupt(1, format!("unknown format {:?}", header.format)));
    }
    let mut episodes = Vec::new();
    let mut line_numbers = Vec::new();
    let mut valid_len = (first.len() + 1) as u64;
    let mut seen = std::collections::HashMap::new();
    let mut damaged_line = None;
    for (k, &(offset, line)) in lines.iter().enumerate().skip(1) {
        let line_no = k + 1;
        let ep = match serde_json::from_slice::<EpisodeLine>(line) {
            Ok(ep) => ep,
            Err(e) => {
                if damaged_line.is_some() {
                    return Err(corrupt(line_no, e.to_string()));
                }
                damaged_line = Some(line_no);
                match trailing_episode(line) {
                    Some(ep) => ep,
                    None => continue,
                }
            }
        };
        if let Some(first) = seen.insert(ep.key.clone(), line_no) {
            return Err(ResultsError::Duplicate {
                path: path.to_path_buf(),
                key: ep.key,
                first,
                second: line_no,
            });
        }
        episodes.push(ep);
        line_numbers.push(line_no);
        valid_len = (offset + line.len() + 1) as u64;
    }
    Ok(Loaded {
        header,
        episodes,
        lines: line_numbers,
        truncated_tail: tail_cut,
        damaged_line,
        valid_len,
    })
}

/// The whole text of a results file: the header, then one line per episode.
pub(super) fn file_text(header: &Header, episodes: &[EpisodeLine]) -> Vec<u8> {
    let mut text = serde_json::to_vec(header).expect("headers serialise");
    text.push(b'\n');
    for e in episodes {
        text.extend(serde_json::to_vec(e).expect("episode lines serialise"));
        text.push(b'\n');
    }
    text
}

/// Refuses a line holding a number JSON cannot (serde_json would write `null`, which no
/// reader takes back).
fn check_finite(path: &Path, ep: &EpisodeLine) -> Result<(), ResultsError> {
    let bad = |field: &'static str| ResultsError::NonFinite {
        path: path.to_path_buf(),
        key: ep.key.clone(),
        field,
    };
    let scalars = [
        ("accumulated_reward", Some(ep.accumulated_reward)),
        ("wall_seconds", Some(ep.wall_seconds)),
        ("map_rmse", ep.map_rmse),
        ("map_mae", ep.map_mae),
        ("alpha", ep.alpha),
        ("beta", ep.beta),
    ];
    for (field, v) in scalars {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(bad(field));
        }
    }
    if ep.reward_curve.iter().any(|v| !v.is_finite()) {
        return Err(bad("reward_curve"));
    }
    Ok(())
}

/// An open results file that episodes are appended to.
pub struct ResultsWriter {
    path: PathBuf,
    file: File,
    /// Length of the file's complete lines (what a failed append truncates back to).
    len: u64,
    /// Episodes in the file.
    episodes: usize,
    /// Set by a failed append: the writer refuses further lines.
    failed: bool,
}

impl ResultsWriter {
    /// Creates `path` with `header`, or — with `resume` — reopens it after checking that
    /// its header matches (configuration and backend) and dropping a cut-short last line
    /// or repairing one damaged interior line (rewritten without it). Returns the writer
    /// and the episodes already finished. The caller holds the directory's lock
    /// ([`super::outdir::lock`]).
    pub fn open(
        path: &Path,
        header: &Header,
        resume: bool,
    ) -> Result<(Self, Vec<EpisodeLine>), ResultsError> {
        let io = |e: std::io::Error| ResultsError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        if path.exists() {
            if !resume {
                return Err(ResultsError::Io {
                    path: path.to_path_buf(),
                    message:
                        "already exists: pass --resume to continue it, or choose another --out"
                            .into(),
                });
            }
            let loaded = load(path)?;
            check_identity(path, &loaded.header, header)?;
            // A shard's file continues only as that shard (its header names it, and a
            // merge checks its lines against it).
            if coverage(&loaded.header.shard).is_some_and(|s| s.count > 1)
                && loaded.header.shard != header.shard
            {
                return Err(ResultsError::ShardMismatch {
                    path: path.to_path_buf(),
                    found: loaded.header.shard.clone(),
                    expected: header.shard.clone(),
                });
            }
            // Every line must be a job of this run's configuration and shard: a line of
            // another search would be kept, counted as done and ranked.
            if let Some(list) = job_list(path, header)? {
                check_rows(path, &loaded, &list, coverage(&header.shard))?;
            }
            if let Some(line) = loaded.damaged_line {
                // Rewrite the file without the damaged line (atomically: a crash now
                // leaves either the old file or the repaired one).
                eprintln!(
                    "{}: line {line} was damaged (a write cut short); dropped, its episode runs again",
                    path.display()
                );
                crate::episode_files::write_atomic(
                    path,
                    &file_text(&loaded.header, &loaded.episodes),
                )
                .map_err(|e| ResultsError::Io {
                    path: e.path,
                    message: e.message,
                })?;
                let len = std::fs::metadata(path).map_err(io)?.len();
                let file = OpenOptions::new().append(true).open(path).map_err(io)?;
                let n = loaded.episodes.len();
                return Ok((Self::at(path, file, len, n), loaded.episodes));
            }
            let file = OpenOptions::new().write(true).open(path).map_err(io)?;
            // Drop a cut-short last line; its episode runs again.
            file.set_len(loaded.valid_len).map_err(io)?;
            drop(file);
            let file = OpenOptions::new().append(true).open(path).map_err(io)?;
            let n = loaded.episodes.len();
            return Ok((Self::at(path, file, loaded.valid_len, n), loaded.episodes));
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        let mut line = serde_json::to_vec(header).expect("headers serialise");
        line.push(b'\n');
        if let Err(e) = file.write_all(&line).and_then(|()| file.sync_data()) {
            // No header, no file: a later run starts afresh instead of finding a torn one.
            drop(file);
            let _ = std::fs::remove_file(path);
            return Err(io(e));
        }
        Ok((Self::at(path, file, line.len() as u64, 0), Vec::new()))
    }

    fn at(path: &Path, file: File, len: u64, episodes: usize) -> Self {
        Self {
            path: path.to_path_buf(),
            file,
            len,
            episodes,
            failed: false,
        }
    }

    /// Appends one episode as a single write of the whole line, then syncs it to disk.
    /// On a failure (a full disk) the file is truncated back to its last complete line
    /// and the writer refuses further lines, so the file never holds a torn line.
    pub fn append(&mut self, ep: &EpisodeLine) -> Result<(), ResultsError> {
        check_finite(&self.path, ep)?;
        let mut line = serde_json::to_vec(ep).expect("episode lines serialise");
        line.push(b'\n');
        let fail = |w: &mut Self, e: std::io::Error| {
            w.failed = true;
            let undo = w.file.set_len(w.len).and_then(|()| w.file.sync_data());
            ResultsError::Append {
                path: w.path.clone(),
                message: match undo {
                    Ok(()) => e.to_string(),
                    Err(u) => format!("{e}; truncating it back failed too: {u}"),
                },
                episodes: w.episodes,
            }
        };
        if self.failed {
            return Err(ResultsError::Append {
                path: self.path.clone(),
                message: "an earlier append failed".into(),
                episodes: self.episodes,
            });
        }
        if let Err(e) = self.file.write_all(&line) {
            return Err(fail(self, e));
        }
        if let Err(e) = self.file.sync_data() {
            return Err(fail(self, e));
        }
        self.len += line.len() as u64;
        self.episodes += 1;
        Ok(())
    }

    /// Whether an append failed (the run should stop).
    pub fn failed(&self) -> bool {
        self.failed
    }
}

/// Refuses a results file whose header is of another configuration or backend.
pub(super) fn check_identity(
    path: &Path,
    found: &Header,
    expected: &Header,
) -> Result<(), ResultsError> {
    if found.config_hash != expected.config_hash {
        return Err(ResultsError::ConfigMismatch {
            path: path.to_path_buf(),
            found: found.config_hash.clone(),
            expected: expected.config_hash.clone(),
        });
    }
    if found.backend_differs(expected) {
        return Err(ResultsError::BackendMismatch {
            path: path.to_path_buf(),
            found: found.backend_text(),
            expected: expected.backend_text(),
        });
    }
    Ok(())
}

/// The jobs of the configuration a header records, or `None` for a header whose
/// configuration is not a sweep's or grid search's canonical text (written by another
/// tool: its lines cannot be checked). A sweep's text that does not match the header's
/// hash was edited, and is refused: the jobs would be of a configuration that never ran.
pub(super) fn job_list(
    path: &Path,
    header: &Header,
) -> Result<Option<super::sweep::JobList>, ResultsError> {
    let corrupt = |message: String| ResultsError::Corrupt {
        path: path.to_path_buf(),
        line: 1,
        message,
    };
    let Some(list) = super::sweep::JobList::from_canonical(&header.config).map_err(corrupt)? else {
        return Ok(None);
    };
    if fingerprint(&header.config) != header.config_hash {
        return Err(corrupt(format!(
            "the header's configuration does not match its config_hash {} (edited?)",
            header.config_hash
        )));
    }
    Ok(Some(list))
}

/// Refuses a line that is not a job of `list` (its key, seed and parameters all a job's),
/// or whose job is not in `shard` (when known).
pub(super) fn check_rows(
    path: &Path,
    loaded: &Loaded,
    list: &super::sweep::JobList,
    shard: Option<super::spec::Shard>,
) -> Result<(), ResultsError> {
    use super::sweep::JobParams;
    for (ep, &line) in loaded.episodes.iter().zip(&loaded.lines) {
        let foreign = |message: String| ResultsError::ForeignRow {
            path: path.to_path_buf(),
            line,
            message,
        };
        let Some(job) = list.find(&ep.key) else {
            return Err(foreign(format!(
                "episode {} is not a job of this configuration",
                ep.key
            )));
        };
        if ep.seed != job.seed {
            return Err(foreign(format!(
                "episode {} has seed {}, its job has seed {}",
                ep.key, ep.seed, job.seed
            )));
        }
        match &list.params[job.combo] {
            JobParams::AlphaBeta(a, b) => {
                if ep.alpha != Some(*a) || ep.beta != Some(*b) || ep.params.is_some() {
                    let number = |v: Option<f64>| v.map_or("none".into(), |v| format!("{v}"));
                    return Err(foreign(format!(
                        "episode {} has alpha {}, beta {}{}; its job's curve is alpha {a}, beta {b}",
                        ep.key,
                        number(ep.alpha),
                        number(ep.beta),
                        if ep.params.is_some() { " and params" } else { "" }
                    )));
                }
            }
            JobParams::Params(p) => {
                if ep.params.as_ref() != Some(p) || ep.alpha.is_some() || ep.beta.is_some() {
                    return Err(foreign(format!(
                        "episode {} has params {}{}; its job's are {}",
                        ep.key,
                        ep.params
                            .as_ref()
                            .map_or("none".into(), |m| serde_json::Value::Object(m.clone())
                                .to_string()),
                        if ep.alpha.is_some() || ep.beta.is_some() {
                            " and alpha/beta"
                        } else {
                            ""
                        },
                        serde_json::Value::Object(p.clone())
                    )));
                }
            }
        }
        if let Some(s) = shard {
            if !s.contains(job.index) {
                return Err(foreign(format!(
                    "episode {} is job {} of the search, which is not in shard {s}",
                    ep.key, job.index
                )));
            }
        }
    }
    Ok(())
}

/// The part of the job list a header's `shard` names ("all" and "merged" = every job;
/// "partial" or unknown = not known).
pub(super) fn coverage(shard: &str) -> Option<super::spec::Shard> {
    match shard {
        "all" | "merged" => Some(super::spec::Shard::ALL),
        s => super::spec::Shard::parse(s).ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::EpisodeLine;

    /// A line written before `total_rollouts`/`rollout_curve` were renamed still reads
    /// (`gpomcp merge` and `plot` over old directories); it is written in the new words.
    #[test]
    fn episode_lines_read_the_old_spelling_and_write_the_new() {
        let old = r#"{"key":"alpha=1,beta=1,seed=0","alpha":1.0,"beta":1.0,"seed":0,"accumulated_reward":4.5,"total_rollouts":300,"planning_calls":2,"steps":3,"wall_seconds":0.1,"reward_curve":[1.0,2.0,4.5],"rollout_curve":[0,150,300]}"#;
        let line: EpisodeLine = serde_json::from_str(old).unwrap();
        assert_eq!(line.total_simulations, 300);
        assert_eq!(line.simulation_curve, vec![0, 150, 300]);
        let new = serde_json::to_string(&line).unwrap();
        assert!(
            new.contains("\"total_simulations\":300")
                && new.contains("\"simulation_curve\":[0,150,300]"),
            "{new}"
        );
        assert_eq!(serde_json::from_str::<EpisodeLine>(&new).unwrap(), line);
    }
}
