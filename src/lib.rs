//! gpomcp: online adaptive sampling with POMCP over a Gaussian-process belief.
//!
//! The crate implements *Adaptive Sampling using POMDPs with Domain-Specific
//! Considerations* (Salhotra et al., ICRA 2021). Layers, top to bottom:
//!
//! - [`experiment`]: grid searches (crash-safe, resumable, shardable) and the paper's
//!   suites; [`experiment::plot`] draws their figures.
//! - [`runner`]: the one place that decides how episodes execute (episode-parallel on the
//!   CPU, lockstep on the GPU, [`runner::lockstep`]).
//! - [`scenario`]: the world an episode runs in, built once from a [`config::Config`].
//! - [`episode`]: plan → commit → execute → sample the ground truth → update the belief;
//!   [`sensor`]: what the simulated sensor measures there (the truth, or truth + noise);
//!   [`records`]: what an episode writes (steps and summary); [`fleet`]: several robots
//!   on one shared belief.
//! - [`live`]: the same loop for live use (samples from the caller, [`live::planner`]);
//!   [`live::serve`] puts it on JSON lines.
//! - [`planner`]: the POMCP tree (flat arrays), UCB1, root bandits, allocation, commitment.
//! - [`rollout`]: the batched simulation boundary, its CPU backend and its WGSL backend.
//! - [`gp`]: the Gaussian-process posterior, fantasy conditioning, fitting;
//!   [`metrics`]: how well the final posterior maps the field.
//! - [`env`]: grids, actions, ground-truth fields and survey loaders; knows nothing of
//!   the planner.
//!
//! ```no_run
//! use gpomcp::config::Config;
//! let cfg = Config::from_path("configs/dynamic-baseline.toml".as_ref()).unwrap();
//! let result = gpomcp::runner::run_episode(&cfg.build().unwrap(), 0).unwrap();
//! println!("accumulated reward {}", result.summary.accumulated_reward);
//! ```

pub mod bench;
pub mod bench_memory;
pub mod config;
pub mod env;
pub mod episode;
pub mod episode_files;
pub mod experiment;
pub mod fleet;
pub mod gp;
pub mod limits;
pub mod live;
pub mod metrics;
pub mod planner;
pub mod records;
pub mod rollout;
pub mod runner;
pub mod scenario;
pub mod sensor;
pub mod simd;
pub mod stats;
