//! The integration tests: one test binary (one link instead of one per file), one module
//! per theme. Unit tests of pure code live next to it in `src/`; these are the properties
//! that cross layers (the CLI, the GPU backend against the CPU's, lockstep batches, crash-safe
//! runs). Run one theme with `cargo test --test it gpu::`.

mod common;

mod adaptive;
mod baselines;
mod cli;
mod commitment;
mod deadline;
mod descending;
mod env_planner;
mod faults;
mod field;
mod fleet;
mod formats;
mod fuzz;
mod gp;
mod gpu;
mod gpu_tables;
mod grid_search;
mod lake;
mod lockstep;
mod netcdf;
mod objectives;
mod obstacles;
mod online;
mod raster;
mod raster_truth;
mod reliability;
mod sensor_noise;
mod serve;
mod simd;
mod sizes;
mod structure;
mod time_field;
