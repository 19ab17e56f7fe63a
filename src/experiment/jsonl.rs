//! The results file's format: its header line, one JSON line per finished episode, and
//! the configuration fingerprint that ties them. Below the writer (`results_file.rs`), the
//! sweep and the grid search, which all speak it.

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
    /// The rollout backend that computed the episodes ("cpu" or "gpu") and its arithmetic
    /// ("f64" or "f32"): part of the file's identity, since a GPU's numbers differ from
    /// the CPU's (absent in files written before they were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<String>,
    /// Jobs of the whole search (every shard together), so `merge` can tell a complete
    /// union from a partial one (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jobs: Option<u64>,
}

impl Header {
    /// "cpu (f64)", or "unrecorded" for older files.
    pub fn backend_text(&self) -> String {
        match (&self.backend, &self.precision) {
            (Some(b), Some(p)) => format!("{b} ({p})"),
            (Some(b), None) => b.clone(),
            _ => "unrecorded".into(),
        }
    }

    /// Whether both headers record a backend and they differ.
    pub(crate) fn backend_differs(&self, other: &Header) -> bool {
        self.backend.is_some()
            && other.backend.is_some()
            && (self.backend != other.backend || self.precision != other.precision)
    }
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
    /// Files written before the rename spell it `total_rollouts` (and `rollout_curve`).
    #[serde(alias = "total_rollouts")]
    pub total_simulations: u64,
    pub planning_calls: u32,
    pub steps: u32,
    pub wall_seconds: f64,
    /// The episode summary's map metrics (absent in files written before they existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_rmse: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_mae: Option<f64>,
    /// The summary's `max_found` and `regret` (absent in files written before them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_found: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regret: Option<f64>,
    /// Accumulated reward after every step (for the reward-vs-step plots).
    pub reward_curve: Vec<f64>,
    /// Total simulations after every step.
    #[serde(alias = "rollout_curve")]
    pub simulation_curve: Vec<u64>,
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
