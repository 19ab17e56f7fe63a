//! A search's identity as its results header records it, below the grid search, the
//! sweep and the results writer that all need it: the `[grid_search]` table, the marker
//! between a sweep's text and its base config, and the shard of the job list.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::planner::allocation::AllocationMode;

/// Separates a results header's sweep text from the base config it ran on (readers split
/// on it to recover the base).
pub const BASE_MARKER: &str = "\n# base\n";

/// The `[grid_search]` table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GridSearchSpec {
    /// The base configuration, relative to the grid-search file.
    pub base: PathBuf,
    pub alpha: Vec<f64>,
    pub beta: Vec<f64>,
    pub seeds: Vec<u64>,
    #[serde(default = "default_mode")]
    pub mode: AllocationMode,
}

fn default_mode() -> AllocationMode {
    AllocationMode::CarryOver
}

/// A part of the job list: `index` of `count` (0-based), or everything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses "I/N" with 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard {s:?}: expected I/N, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("--shard {s:?}: {i:?} is not an index"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("--shard {s:?}: {n:?} is not a count"))?;
        if count == 0 || index >= count {
            return Err(format!("--shard {s:?}: need 0 <= I < N"));
        }
        Ok(Self { index, count })
    }

    /// Whether job `index` belongs to this shard.
    pub fn contains(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.count == 1 {
            write!(f, "all")
        } else {
            write!(f, "{}/{}", self.index, self.count)
        }
    }
}
