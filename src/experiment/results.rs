//! The old path of a search's results file ([`super::results_file`]: loading, appending,
//! its errors), its JSONL format ([`super::jsonl`]) and merging shards
//! ([`super::merge`]), re-exported for the callers that name `results::`.

pub use super::jsonl::{fingerprint, EpisodeLine, Header};
pub use super::merge::{check_out_not_input, merge, Merged};
pub use super::results_file::{load, Loaded, ResultsError, ResultsWriter};
