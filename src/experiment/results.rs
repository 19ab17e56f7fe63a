//! Crash-safe results: one JSON line per finished episode, appended and synced to disk.
//!
//! The first line is a header naming the search and a fingerprint of its configuration,
//! so a results file written by another configuration is refused instead of mixed in. A
//! run that is killed loses only the episodes in flight; a last line cut short (power
//! loss) is detected, dropped, and its episode run again on resume.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The header line of a results file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Header {
    /// Always "gpomcp-results".
    pub format: String,
    /// A fingerprint of the full configuration (FNV-1a of its canonical TOML).
    pub config_hash: String,
    /// The configuration itself.
    pub config: String,
    /// Which part of the job list this file holds: "I/N", or "all".
    pub shard: String,
}

/// One finished episode.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EpisodeLine {
    /// The job's key, unique within the search ("alpha=6,beta=1,seed=0").
    pub key: String,
    /// The grid search's beta curve (absent in other sweeps' lines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<f64>,
    /// A sweep's parameters: dotted config key → value (absent in grid-search lines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<serde_json::Map<String, serde_json::Value>>,
    pub seed: u64,
    pub accumulated_reward: f64,
    pub total_rollouts: u64,
    pub planning_calls: u32,
    pub steps: u32,
    pub wall_seconds: f64,
    /// The episode summary's map metrics (absent in files written before they existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_rmse: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_mae: Option<f64>,
    /// Accumulated reward after every step (for the reward-vs-step plots).
    pub reward_curve: Vec<f64>,
    /// Total simulations after every step.
    pub rollout_curve: Vec<u64>,
}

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
    #[error("{path}: line {line} is not a valid result ({message}); only a cut-short last line can be repaired")]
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
}

/// FNV-1a, 64 bits: a stable fingerprint (std's hasher is not stable across releases).
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// What an existing results file holds.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub header: Header,
    pub episodes: Vec<EpisodeLine>,
    /// Whether a cut-short last line was found (and must be dropped before appending).
    pub truncated_tail: bool,
    /// Byte length of the valid part of the file.
    valid_len: u64,
}

/// Reads a results file: the header, every complete episode line, and whether the last
/// line was cut short.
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
    let mut valid_len = (first.len() + 1) as u64;
    let mut seen = std::collections::HashMap::new();
    for (k, &(offset, line)) in lines.iter().enumerate().skip(1) {
        let line_no = k + 1;
        match serde_json::from_slice::<EpisodeLine>(line) {
            Ok(ep) => {
                if let Some(first) = seen.insert(ep.key.clone(), line_no) {
                    return Err(ResultsError::Duplicate {
                        path: path.to_path_buf(),
                        key: ep.key,
                        first,
                        second: line_no,
                    });
                }
                episodes.push(ep);
                valid_len = (offset + line.len() + 1) as u64;
            }
            Err(e) => return Err(corrupt(line_no, e.to_string())),
        }
    }
    Ok(Loaded {
        header,
        episodes,
        truncated_tail: tail_cut,
        valid_len,
    })
}

/// An open results file that episodes are appended to.
pub struct ResultsWriter {
    path: PathBuf,
    file: File,
}

impl ResultsWriter {
    /// Creates `path` with `header`, or — with `resume` — reopens it after checking that
    /// its header matches and dropping a cut-short last line. Returns the writer and the
    /// episodes already finished.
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
            if loaded.header.config_hash != header.config_hash {
                return Err(ResultsError::ConfigMismatch {
                    path: path.to_path_buf(),
                    found: loaded.header.config_hash,
                    expected: header.config_hash.clone(),
                });
            }
            let file = OpenOptions::new().write(true).open(path).map_err(io)?;
            // Drop a cut-short last line; its episode runs again.
            file.set_len(loaded.valid_len).map_err(io)?;
            drop(file);
            let file = OpenOptions::new().append(true).open(path).map_err(io)?;
            return Ok((
                Self {
                    path: path.to_path_buf(),
                    file,
                },
                loaded.episodes,
            ));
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
        file.write_all(&line).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            Vec::new(),
        ))
    }

    /// Appends one episode as a single write, then syncs it to disk.
    pub fn append(&mut self, ep: &EpisodeLine) -> Result<(), ResultsError> {
        let io = |e: std::io::Error| ResultsError::Io {
            path: self.path.clone(),
            message: e.to_string(),
        };
        let mut line = serde_json::to_vec(ep).expect("episode lines serialise");
        line.push(b'\n');
        self.file.write_all(&line).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// Combines the results files `inputs` (shards of one search) into `out`, refusing files
/// of different configurations and episodes that appear in more than one file. Returns
/// the merged episodes, sorted by key.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<Vec<EpisodeLine>, ResultsError> {
    let mut header: Option<(PathBuf, Header)> = None;
    let mut episodes: Vec<EpisodeLine> = Vec::new();
    let mut origin: std::collections::HashMap<String, PathBuf> = std::collections::HashMap::new();
    for path in inputs {
        let loaded = load(path)?;
        if loaded.truncated_tail {
            return Err(ResultsError::Corrupt {
                path: path.clone(),
                line: loaded.episodes.len() + 2,
                message: "the last line is cut short; finish that shard with --resume first".into(),
            });
        }
        match &header {
            None => header = Some((path.clone(), loaded.header.clone())),
            Some((_, h)) if h.config_hash != loaded.header.config_hash => {
                return Err(ResultsError::ConfigMismatch {
                    path: path.clone(),
                    found: loaded.header.config_hash,
                    expected: h.config_hash.clone(),
                })
            }
            Some(_) => {}
        }
        for e in loaded.episodes {
            if let Some(prev) = origin.insert(e.key.clone(), path.clone()) {
                return Err(ResultsError::Io {
                    path: path.clone(),
                    message: format!(
                        "episode {} is also in {}: shards overlap",
                        e.key,
                        prev.display()
                    ),
                });
            }
            episodes.push(e);
        }
    }
    let (_, mut h) = header.ok_or_else(|| ResultsError::Io {
        path: out.to_path_buf(),
        message: "no input results files".into(),
    })?;
    h.shard = "merged".into();
    episodes.sort_by(|a, b| a.key.cmp(&b.key));
    let mut text = serde_json::to_vec(&h).expect("headers serialise");
    text.push(b'\n');
    for e in &episodes {
        text.extend(serde_json::to_vec(e).expect("episode lines serialise"));
        text.push(b'\n');
    }
    crate::results::write_atomic(out, &text).map_err(|e| ResultsError::Io {
        path: e.path,
        message: e.message,
    })?;
    Ok(episodes)
}
