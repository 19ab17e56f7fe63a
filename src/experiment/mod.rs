//! Experiments: the allocation grid search with crash-safe, resumable, shardable results.

pub mod grid;
pub mod results;
pub mod run;
pub mod suite;
