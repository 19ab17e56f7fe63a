//! Live use: the episode loop with the samples coming from the caller.
//!
//! [`planner`] holds a live episode between calls (`plan`, `observe`, `belief`, `reset`);
//! [`serve`] puts it on JSON lines (`gpomcp serve --stdio`). The crate root re-exports
//! them as `gpomcp::online` and `gpomcp::serve`, the paths callers used before.

pub mod planner;
pub mod serve;
