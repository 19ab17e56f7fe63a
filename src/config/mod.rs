//! TOML configuration: every key known (an unknown key is an error that names it), every
//! value validated, errors naming the file and the key.
//!
//! This file is the schema: the file's types and their defaults. Each section's values
//! are checked where its type is defined ([`GpConfig`] in `gp.rs`, [`PlannerConfig`] in
//! `planner.rs`, the domain types such as [`RootAlgorithm`](crate::planner::RootAlgorithm)
//! in their own modules); `validate.rs` runs them in order and holds the checks that span
//! sections. [`file`] reads TOML (for sweeps and grid searches too), `overrides.rs` applies
//! a sweep's dotted keys, and `resolve.rs` turns a config into what runs: the field's data
//! (through [`crate::env::loaders`]), the domain values and [`Config::build`]'s scenario.

pub mod adaptive;
pub mod file;
mod fleet;
mod gp;
mod gpu;
mod overrides;
mod planner;
mod resolve;
mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::loaders::CsvColumns;
use crate::env::obstacles::sources::{BlockedSide, NoData};
use crate::planner::allocation::AllocationMode;
use crate::rollout::{Incumbent, RewardKind};

mod environment;
pub use environment::{LoadedField, LoadedObstacles};
pub use fleet::FleetConfig;
pub use gp::GpConfig;
pub use gpu::GpuConfig;
pub use overrides::overlapping_keys;
pub use planner::{ExplorationSpec, PlannerConfig};
// Loading a field's data belongs to the loaders (one options type for a config, `gpomcp
// fit` and Python); the names stay reachable here for the callers that used them here.
pub use crate::env::loaders::{load_fit_samples, load_samples_with, DataFormat, LoadOptions};

/// A configuration error, with the file it came from.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("invalid config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid config file {path}: key `{key}`: {message}")]
    Value {
        path: PathBuf,
        key: String,
        message: String,
    },
}

/// The whole configuration of an episode.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Seed of the planner's random rollouts (overridden by `--seed`).
    #[serde(default)]
    pub seed: u64,
    /// Which rollout backend to use (overridden by `--backend`).
    #[serde(default)]
    pub backend: crate::rollout::BackendKind,
    /// The GPU shaders' arithmetic (overridden by `--gpu-precision`): "auto" = f64 where
    /// the adapter has it.
    #[serde(default, skip_serializing_if = "is_default_precision")]
    pub gpu_precision: crate::rollout::gpu::PrecisionChoice,
    /// The GPU backend's memory: `[gpu] table_cells` (results never depend on it).
    #[serde(default, skip_serializing_if = "GpuConfig::is_default")]
    pub gpu: GpuConfig,
    pub environment: EnvironmentConfig,
    pub gp: GpConfig,
    #[serde(default)]
    pub reward: RewardConfig,
    #[serde(default)]
    pub planner: PlannerConfig,
    #[serde(default)]
    pub episode: EpisodeConfig,
    /// Several robots on one shared belief ([`crate::fleet`]); left out, one robot.
    #[serde(default, skip_serializing_if = "FleetConfig::is_default")]
    pub fleet: FleetConfig,
    /// Cost limits raised above their defaults ([`crate::limits`]).
    #[serde(
        default,
        skip_serializing_if = "crate::limits::LimitsConfig::is_default"
    )]
    pub limits: crate::limits::LimitsConfig,
    /// Where the config was read from (not a key; filled in by [`Config::from_path`]).
    #[serde(skip)]
    pub source: Option<PathBuf>,
    /// The loaded field of a `kind = "field"` environment (not a key).
    #[serde(skip)]
    pub field: Option<LoadedField>,
    /// The data file and the format detected from its content, when the config left
    /// `format` at "auto" (not a key): the library reports it, a caller says it (the CLI
    /// prints `FILE: detected format F`).
    #[serde(skip)]
    pub detected_format: Option<(PathBuf, crate::env::loaders::FileFormat)>,
    /// Whether the field's `interpolation` was left to the data's format and resolved when
    /// it was loaded (not a key): a sweep that changes the data resolves it again.
    #[serde(skip)]
    pub interpolation_from_format: bool,
    /// The blocked cells the environment's obstacles give (not a key): from
    /// `obstacles` or a raster's `no_data = "obstacle"`, with what they leave reachable.
    #[serde(skip)]
    pub obstacles: Option<LoadedObstacles>,
}

/// Which environment to sample.
// A config exists once per run, so the variants' size difference costs nothing; boxing
// would only complicate the serde layout.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// The paper's dynamic function (eq. 2). (A struct variant rather than a unit one, so
    /// that a key beside the tag is an error: serde ignores the rest of an internally
    /// tagged unit variant's table even with deny_unknown_fields.)
    Dynamic {
        /// Cells the robot may not enter: a mask raster or GeoJSON polygons, relative to
        /// the config file ([`crate::env::obstacles`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        obstacles: Option<PathBuf>,
        /// GeoJSON obstacles: which side of the polygons is blocked (default "outside").
        #[serde(default, skip_serializing_if = "Option::is_none")]
        blocked: Option<BlockedSide>,
        /// The simulated sensor's noise σ (field units; 0, the default: the truth), read
        /// with [`EnvironmentConfig::sensor_noise`] ([`crate::sensor`]).
        #[serde(default, skip_serializing_if = "is_zero")]
        sensor_noise: f64,
    },
    /// A static field from scattered survey samples (CSV), see [`crate::env::field`].
    // The keys are the file's, flat under `[environment]`; those about reading the file
    // become a [`LoadOptions`] when it is loaded (`resolve.rs`). They cannot be that type
    // here: serde's `flatten` does not combine with `deny_unknown_fields`, and a written
    // config must keep its keys in this order.
    Field {
        /// The samples' CSV file, relative to the config file.
        data: PathBuf,
        /// Distance between cells, metres.
        #[serde(default = "default_cell_size")]
        cell_size: f64,
        /// Ground truth between samples: "knn" (mean of the k nearest, the published
        /// code), "gp" (posterior mean with this config's `[gp]`, the paper) or, for a
        /// raster, "raster" (its own values, bilinear between its cells). Left out (or
        /// "auto"): "raster" for a raster format, "knn" for scattered samples; a loaded
        /// config holds (and writes) the kind it resolved to.
        #[serde(default)]
        interpolation: InterpolationKind,
        #[serde(default = "default_k")]
        k: usize,
        /// Column names of the CSV file.
        #[serde(default)]
        columns: CsvColumns,
        /// The file's format (default: detected from its content and extension).
        #[serde(default)]
        format: DataFormat,
        /// Rasters: a no-data value besides NaN (e.g. -9999); overrides the file's own.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        nodata: Option<f64>,
        /// `.npz` only: the array to read (needed when the archive holds several).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        npz_array: Option<String>,
        /// A time-varying field: the data is a 3-D array (t, y, x) and every robot step
        /// advances time by this much (the data's time units).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        time_step: Option<f64>,
        /// Time-varying fields: time between the array's frames (default 1; NetCDF: from
        /// its time coordinate).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        frame_interval: Option<f64>,
        /// NetCDF: the variable to read (default: the only data variable).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        variable: Option<String>,
        /// EcoMapper only: keep the rows whose `Current Step` is in [a, b].
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "crate::limits::exact_array"
        )]
        mission_steps: Option<[f64; 2]>,
        /// Rasters only: metres between raster cells (default: `cell_size`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        raster_cell_size: Option<f64>,
        /// Cells per axis [x, y, depth] spanning the data, instead of `cell_size`.
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "crate::limits::exact_array"
        )]
        cells: Option<[u32; 3]>,
        /// Start cell [ix, iy, iz] (default: the x-y centre at depth index 0).
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "crate::limits::exact_array"
        )]
        start: Option<[u32; 3]>,
        /// Cells the robot may not enter: a mask raster or GeoJSON polygons, relative to
        /// the config file ([`crate::env::obstacles`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        obstacles: Option<PathBuf>,
        /// GeoJSON obstacles: which side of the polygons is blocked (default "outside").
        #[serde(default, skip_serializing_if = "Option::is_none")]
        blocked: Option<BlockedSide>,
        /// Rasters: "interpolate" (the default) fills no-data cells from the nearest data;
        /// "obstacle" blocks them (land around a lake).
        #[serde(default, skip_serializing_if = "is_default_no_data")]
        no_data: NoData,
        /// The simulated sensor's noise σ, as for the dynamic function.
        #[serde(default, skip_serializing_if = "is_zero")]
        sensor_noise: f64,
    },
}

fn is_default_no_data(n: &NoData) -> bool {
    *n == NoData::default()
}

/// `interpolation = "auto" | "knn" | "gp" | "raster"`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum InterpolationKind {
    /// The data format's default: `Raster` for a raster, `Knn` for scattered samples
    /// (resolved when the data is loaded).
    #[default]
    Auto,
    Knn,
    Gp,
    /// A raster's own values: exact on its cells, bilinear between them.
    Raster,
}

fn default_cell_size() -> f64 {
    3.0
}
fn default_k() -> usize {
    10
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_default_precision(p: &crate::rollout::gpu::PrecisionChoice) -> bool {
    *p == crate::rollout::gpu::PrecisionChoice::default()
}

/// The reward of a visited cell. Keys left out take [`RewardConfig::default`]'s values.
// The file's spelling of [`crate::rollout::RewardSpec`] (the backends' type, converted by
// `Config::reward_spec`). The keys of one kind only (`incumbent`, `xi`, `samples`) are
// options, so that a key given for another kind is an error naming it rather than
// silently unused, and a config that leaves them out is written back without them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    pub kind: RewardKind,
    /// Exploration weight c (the `mean_plus_c_*` kinds).
    pub c: f64,
    /// Expected improvement's incumbent: "best_observed" (default) or "best_mean".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub incumbent: Option<Incumbent>,
    /// Expected improvement's margin ξ (default 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub xi: Option<f64>,
    /// Max-value entropy's sampled maxima per planning call (default 10).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<u32>,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            kind: RewardKind::default(),
            c: 10.0,
            incumbent: None,
            xi: None,
            samples: None,
        }
    }
}

/// How rollouts are spread over an episode:
/// `allocation = { kind = "fixed" }` or `{ kind = "beta", alpha = 6, beta = 1, mode = "slice" }`.
// The file's spelling of [`crate::planner::allocation::RolloutAllocation`]: an adaptive
// allocation records which keys the file gave (a written config must say the same), and
// the defaults are filled in only when it is resolved (`adaptive::resolve`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AllocationConfig {
    /// total_simulations / steps at every planning call.
    Fixed {},
    /// The cumulative Beta(alpha, beta) curve over episode progress.
    Beta {
        alpha: f64,
        beta: f64,
        /// "carry_over" (default: unused simulations carry over) or "slice" (a skipped
        /// step's slice is lost).
        #[serde(default = "default_mode")]
        mode: AllocationMode,
    },
    /// Each call stops when `rule` says the root's choice is settled (or at its cap), the
    /// budget left re-spread over the steps left ([`crate::planner::adaptive`]). Keys left
    /// out take the defaults `crate::planner::adaptive::DEFAULT_*` (README: "Adaptive
    /// rollout allocation"); a key of another rule is an error.
    Adaptive {
        /// "ugapec", "ttest" or "voi".
        rule: AdaptiveRuleName,
        /// ttest: stop once p < this.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p: Option<f64>,
        /// ugapec: stop once B_J < epsilon · b.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        epsilon: Option<f64>,
        /// ugapec: confidence 1 − delta.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        delta: Option<f64>,
        /// voi: stop once the expected opportunity cost ≤ threshold · b.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        threshold: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        check_every: Option<u32>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cap_factor: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min_share: Option<f64>,
    },
}

/// The stopping rule of an adaptive allocation.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AdaptiveRuleName {
    Ugapec,
    Ttest,
    Voi,
}

fn default_mode() -> AllocationMode {
    AllocationMode::CarryOver
}

/// The episode loop. Keys left out take [`EpisodeConfig::default`]'s values.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Samples of the episode (the paper's path budget B, in steps); the loop runs while
    /// more than one step is left, so `steps − 1` actions are executed and `steps` samples
    /// taken.
    pub steps: u32,
    /// The episode's simulation budget: tree descents over all planning calls, each
    /// with `planner.rollouts_per_leaf` random rollouts (the paper's rollout budget at
    /// K = 1).
    pub total_simulations: u32,
    pub allocation: AllocationConfig,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            steps: 200,
            total_simulations: 30_000,
            allocation: AllocationConfig::Fixed {},
        }
    }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let mut cfg = Self::from_toml(&file::read_text(path)?, path)?;
        cfg.source = Some(path.to_path_buf());
        Ok(cfg)
    }

    /// Parses and validates TOML text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: Config = file::parse(text, path)?;
        cfg.validate(path)?;
        cfg.load_field(path)?;
        adaptive::check_budget(&cfg, path)?;
        Ok(cfg)
    }

    /// The config as TOML (recorded in every summary).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated config serialises")
    }
}

/// The smallest valid config the sections' unit tests start from (the dynamic function, a
/// unit GP).
#[cfg(test)]
pub(crate) const TEST_BASE: &str = "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n";

#[cfg(test)]
pub(crate) fn test_base() -> Config {
    Config::from_toml(TEST_BASE, "base.toml".as_ref()).expect("TEST_BASE is a valid config")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An in-memory field's keys are those of a file that gives only them.
    #[test]
    fn an_in_memory_field_has_the_defaults_of_a_file() {
        let made = EnvironmentConfig::in_memory_field(
            "<array>".into(),
            1.5,
            InterpolationKind::Gp,
            4,
            Some([3, 4, 1]),
            Some([1, 2, 0]),
        );
        let read: EnvironmentConfig = toml::from_str(
            "kind = \"field\"\ndata = \"<array>\"\ncell_size = 1.5\ninterpolation = \"gp\"\nk = 4\ncells = [3, 4, 1]\nstart = [1, 2, 0]\n",
        )
        .unwrap();
        assert_eq!(made, read);
    }

    /// A key beside a parameterless tag is an unknown key, not silently dropped.
    #[test]
    fn keys_beside_a_parameterless_tag_are_errors() {
        let gp = "[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n";
        for (text, ok) in [
            (format!("[environment]\nkind = \"dynamic\"\n{gp}"), true),
            (format!("[environment]\nkind = \"dynamic\"\ndata = \"x.csv\"\n{gp}"), false),
            (format!("[environment]\nkind = \"dynamic\"\n{gp}[episode]\nallocation = {{ kind = \"fixed\" }}\n"), true),
            (format!("[environment]\nkind = \"dynamic\"\n{gp}[episode]\nallocation = {{ kind = \"fixed\", alpha = 2.0 }}\n"), false),
        ] {
            let r = Config::from_toml(&text, "t.toml".as_ref());
            match ok {
                true => assert!(r.is_ok(), "{text}: {r:?}"),
                false => assert!(
                    matches!(&r, Err(ConfigError::Parse { message, .. }) if message.contains("unknown field")),
                    "{text}: {r:?}"
                ),
            }
        }
    }
}
