//! The binary's files: its clap types ([`args`]) and, per subcommand, the printing and
//! progress around the library call that does the work. Nothing here is logic a library
//! user would need; it is only how the command line says it.

pub mod args;
pub mod bench;
pub mod experiment;
pub mod fit;
pub mod flags;
pub mod plot;
pub mod print;
pub mod run;
pub mod sweep;

use std::path::Path;

use anyhow::{Context, Result};
use gpomcp::config::Config;

/// The built-in default: the paper's baseline planner on the dynamic function.
pub const DEFAULT_CONFIG: &str = include_str!("../../configs/dynamic-baseline.toml");

/// The built-in default config, as `run` and `serve` use it without `--config`.
pub fn default_config() -> Result<Config> {
    Ok(Config::from_toml(
        DEFAULT_CONFIG,
        Path::new("<built-in dynamic-baseline.toml>"),
    )?)
}

/// A config file, read and validated, its detected data format said.
pub fn load_config(path: &Path) -> Result<Config> {
    let cfg = Config::from_path(path)?;
    print::say_detected(&cfg);
    print::say_deadline(&cfg);
    print::say_obstacles(&cfg);
    print::say_sensor_noise(&cfg);
    Ok(cfg)
}

/// `--seeds A..B` as the list of its seeds (the end excluded), checked against the limit.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let (a, b) = s
        .split_once("..")
        .with_context(|| format!("--seeds {s:?}: expected a range A..B such as 0..5"))?;
    let a: u64 = a
        .trim()
        .parse()
        .with_context(|| format!("--seeds {s:?}: start {a:?} is not a non-negative integer"))?;
    let b: u64 = b
        .trim()
        .parse()
        .with_context(|| format!("--seeds {s:?}: end {b:?} is not a non-negative integer"))?;
    Ok(gpomcp::limits::seed_range("--seeds", a, b)?.collect())
}
