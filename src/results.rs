//! The old path of [`crate::episode_files`] (an episode's files, the atomic write) and
//! [`crate::stats`] (mean and spread, aggregates, paired differences), re-exported for the
//! callers that name `results::`.

pub use crate::episode_files::{steps_csv, write_atomic, write_episode, WriteError};
pub use crate::stats::{mean_std, Aggregate, PairedDiff};
