//! Writing results: `steps.csv` and `summary.json` per episode, an aggregate over seeds.
//!
//! Every file is written to a temporary sibling and renamed into place, so a failure
//! half-way never leaves a truncated file where a complete one was.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::episode::{EpisodeResult, EpisodeSummary};

/// An I/O error naming the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    pub path: PathBuf,
    pub message: String,
}

/// Writes `bytes` to `path` atomically (temporary file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |e: &dyn std::fmt::Display| WriteError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let mut f = std::fs::File::create(&tmp).map_err(|e| err(&e))?;
    f.write_all(bytes).map_err(|e| err(&e))?;
    f.sync_all().map_err(|e| err(&e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| err(&e))
}

/// The per-step table as CSV text.
pub fn steps_csv(result: &EpisodeResult) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &result.records {
        w.serialize(r).expect("records serialise to CSV");
    }
    w.into_inner().expect("an in-memory CSV writer flushes")
}

/// Writes `DIR/steps.csv` and `DIR/summary.json`.
pub fn write_episode(dir: &Path, result: &EpisodeResult) -> Result<(), WriteError> {
    write_atomic(&dir.join("steps.csv"), &steps_csv(result))?;
    let json = serde_json::to_vec_pretty(&result.summary).expect("summaries serialise");
    write_atomic(&dir.join("summary.json"), &json)
}

/// Mean and sample standard deviation (n − 1; 0 for fewer than two values).
pub fn mean_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = if n > 1.0 {
        values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Mean and spread over several seeds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Aggregate {
    pub runs: usize,
    pub seeds: Vec<u64>,
    pub mean_accumulated_reward: f64,
    /// Sample standard deviation (n − 1); 0 for a single run.
    pub std_accumulated_reward: f64,
    pub mean_total_rollouts: f64,
    pub mean_wall_seconds: f64,
    pub config: String,
}

impl Aggregate {
    pub fn of(summaries: &[EpisodeSummary]) -> Self {
        let n = summaries.len() as f64;
        let mean = |f: &dyn Fn(&EpisodeSummary) -> f64| summaries.iter().map(f).sum::<f64>() / n;
        let (m, std) = mean_std(summaries.iter().map(|s| s.accumulated_reward));
        Self {
            runs: summaries.len(),
            seeds: summaries.iter().map(|s| s.seed).collect(),
            mean_accumulated_reward: m,
            std_accumulated_reward: std,
            mean_total_rollouts: mean(&|s| s.total_rollouts as f64),
            mean_wall_seconds: mean(&|s| s.wall_seconds),
            config: summaries
                .first()
                .map(|s| s.config.clone())
                .unwrap_or_default(),
        }
    }
}
