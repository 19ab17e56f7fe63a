//! Experiments: sweeps over any config keys (the allocation grid search among them) with
//! crash-safe, resumable, shardable results, and the paper's comparison suites.

pub mod adaptive;
pub mod figures;
pub mod grid;
pub mod jsonl;
pub mod merge;
pub mod metric;
pub mod outcome;
pub mod outdir;
pub mod plot;
pub mod png;
pub mod ranking;
pub mod results_file;
pub mod run;
pub mod seeds;
pub mod spec;
pub mod suite;
pub mod sweep;
