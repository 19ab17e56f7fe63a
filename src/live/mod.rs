//! Live use: the episode loop with the samples coming from the caller.
//!
//! [`planner`] holds a live episode between calls (`plan`, `observe`, `belief`, `reset`);
//! [`serve`] puts it on JSON lines (`gpomcp serve --stdio`).

pub mod planner;
pub mod serve;
