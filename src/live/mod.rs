//! Live use: the episode loop with the samples coming from the caller.
//!
//! [`planner`] holds a live episode between calls (`plan`, `observe`, `belief`, `reset`);
//! [`serve`] puts it on JSON lines (`gpomcp serve --stdio`). A fleet's requests name
//! their robot (`fleet.rs`).

mod answers;
mod fleet;
pub mod planner;
pub mod serve;
