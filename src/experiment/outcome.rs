//! What a suite run yields and how it fails: shared by the suites (`suite.rs`) and the
//! adaptive-allocation report (`adaptive.rs`), below both, so that neither imports the
//! other's types.

use super::metric::Metric;
use crate::config::ConfigError;
use crate::episode::EpisodeSummary;
use crate::episode_files::WriteError;
use crate::runner::RunnerError;
use crate::stats::{Aggregate, PairedDiff};

/// Errors of a suite.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error(
        "unknown experiment {0:?} (known: allocation, commitment, combined, wallclock, baselines, adaptive)"
    )]
    Unknown(String),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Runner(#[from] RunnerError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Plot(#[from] super::plot::PlotError),
    #[error(transparent)]
    OutDir(#[from] super::outdir::OutDirError),
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

/// One configuration's outcome.
#[derive(Debug, Clone)]
pub struct ConfigOutcome {
    pub name: String,
    pub aggregate: Aggregate,
    pub mean_planning_calls: f64,
    /// Every seed's summary, in seed order (for the paired comparisons).
    pub summaries: Vec<EpisodeSummary>,
    /// Wall time of all its episodes run one after another on one thread (wallclock suite).
    pub sequential_seconds: Option<f64>,
    /// Seeds of an earlier run kept by `--resume` (not run again).
    pub kept: usize,
}

/// The paired difference of `o` to `reference` in `metric` over their common seeds (those
/// where both have it).
pub(crate) fn paired(
    o: &ConfigOutcome,
    reference: &ConfigOutcome,
    metric: Metric,
) -> Option<PairedDiff> {
    let pairs: Vec<(f64, f64)> = o
        .summaries
        .iter()
        .filter_map(|s| {
            let r = reference.summaries.iter().find(|r| r.seed == s.seed)?;
            Some((metric.of_summary(s)?, metric.of_summary(r)?))
        })
        .collect();
    PairedDiff::of(&pairs)
}
