//! TOML configuration: every key known (an unknown key is an error that names it), every
//! value validated, errors naming the file and the key.

pub mod adaptive;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use std::sync::Arc;

use crate::env::field::{GridSize, Interpolation, StaticField};
use crate::env::loaders::{load_scattered_csv, CsvColumns};
use crate::env::{dynamic::DynamicFunction, Environment};
use crate::gp::Hyperparams;
use crate::planner::allocation::{AllocationMode, RolloutAllocation};
use crate::planner::baselines::PlannerKind;
use crate::planner::commit::PlanCommitment;
use crate::planner::{horizon_for, ExplorationConstant, Recommend, RootAlgorithm, SearchSettings};
use crate::rollout::{RewardKind, RewardSpec};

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
    pub environment: EnvironmentConfig,
    pub gp: GpConfig,
    #[serde(default)]
    pub reward: RewardConfig,
    #[serde(default)]
    pub planner: PlannerConfig,
    #[serde(default)]
    pub episode: EpisodeConfig,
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
}

/// Which environment to sample.
// A config exists once per run, so the variants' size difference costs nothing; boxing
// would only complicate the serde layout.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// The paper's dynamic function (eq. 2). (Empty structs rather than unit variants
    /// here and below, so that a key beside the tag is an error: serde ignores the rest of
    /// an internally tagged unit variant's table even with deny_unknown_fields.)
    Dynamic {},
    /// A static field from scattered survey samples (CSV), see [`crate::env::field`].
    Field {
        /// The samples' CSV file, relative to the config file.
        data: PathBuf,
        /// Distance between cells, metres.
        #[serde(default = "default_cell_size")]
        cell_size: f64,
        /// Ground truth between samples: "knn" (mean of the k nearest, the published
        /// code) or "gp" (posterior mean with this config's `[gp]`, the paper).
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
    },
}

/// `format = "auto" | "csv" | "ecomapper" | "raster_csv" | "npy" | "npz" | "geotiff" | "asc"`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum DataFormat {
    /// Detected from the file's content and extension ([`crate::env::loaders::detect_format`]).
    #[default]
    Auto,
    /// Scattered samples with a header row.
    Csv,
    /// An EcoMapper / IVER AUV log.
    Ecomapper,
    /// A CSV matrix (rows = y, columns = x, `nan` = no data).
    RasterCsv,
    /// A 2-D NumPy array of any integer or float dtype.
    Npy,
    /// A NumPy `.npz` archive (one of its arrays, `npz_array`).
    Npz,
    /// A GeoTIFF (band 1; cell size and origin from its tags).
    Geotiff,
    /// An ESRI ASCII grid.
    Asc,
    /// A NetCDF variable (`variable = "chl"`; needs the `netcdf` cargo feature).
    Netcdf,
}

impl std::str::FromStr for DataFormat {
    type Err = String;

    /// The config's spelling (`--format` on the command line takes the same names).
    fn from_str(s: &str) -> Result<Self, String> {
        use serde::de::IntoDeserializer;
        let d: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
            s.into_deserializer();
        Self::deserialize(d).map_err(|_| {
            format!("unknown format {s:?} (known: auto, csv, ecomapper, raster_csv, npy, npz, geotiff, asc, netcdf)")
        })
    }
}

impl DataFormat {
    /// The format a loader reads; `None` for `Auto`.
    pub fn file_format(self) -> Option<crate::env::loaders::FileFormat> {
        use crate::env::loaders::FileFormat as F;
        Some(match self {
            Self::Auto => return None,
            Self::Csv => F::Csv,
            Self::Ecomapper => F::Ecomapper,
            Self::RasterCsv => F::RasterCsv,
            Self::Npy => F::Npy,
            Self::Npz => F::Npz,
            Self::Geotiff => F::Geotiff,
            Self::Asc => F::Asc,
            Self::Netcdf => F::Netcdf,
        })
    }
}

/// Options of [`load_samples_with`] beyond the format.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    pub columns: CsvColumns,
    pub mission_steps: Option<[f64; 2]>,
    pub raster: crate::env::loaders::RasterOptions,
    /// NetCDF: the variable to read.
    pub variable: Option<String>,
}

/// Loads survey samples in `format` (`Auto`: detected), returning the format used.
pub fn load_samples_with(
    file: &Path,
    format: DataFormat,
    opts: &LoadOptions,
) -> Result<
    (
        crate::env::loaders::Samples,
        crate::env::loaders::FileFormat,
    ),
    crate::env::loaders::LoadError,
> {
    let f = match format.file_format() {
        Some(f) => f,
        None => crate::env::loaders::detect_format(file)?,
    };
    Ok((load_samples_as(file, f, opts)?, f))
}

/// Loads survey samples of a file in format `f` (already chosen or detected).
fn load_samples_as(
    file: &Path,
    f: crate::env::loaders::FileFormat,
    opts: &LoadOptions,
) -> Result<crate::env::loaders::Samples, crate::env::loaders::LoadError> {
    use crate::env::loaders::{self as l, FileFormat as F};
    let s = match f {
        F::Csv => load_scattered_csv(file, &opts.columns)?,
        F::Ecomapper => l::load_ecomapper(file, opts.mission_steps.map(|[a, b]| (a, b)))?,
        #[cfg(feature = "netcdf")]
        F::Netcdf => l::netcdf::load_netcdf(file, opts.variable.as_deref(), opts.raster.nodata)?,
        #[cfg(not(feature = "netcdf"))]
        F::Netcdf => {
            return Err(l::LoadError::Data {
                path: file.to_path_buf(),
                message: "a NetCDF/HDF5 file: this gpomcp was built without the `netcdf` \
                          feature (cargo build --features netcdf, with libnetcdf-dev)"
                    .into(),
            })
        }
        raster => l::load_raster(file, raster, &opts.raster)?,
    };
    Ok(s)
}

/// The samples a GP is fitted on (`gpomcp fit --data`), with the format used: the file's
/// samples as [`load_samples_with`] reads them, or — for a time-varying file — its frames
/// as (x, y, t) samples: a NetCDF variable with a time axis (times from its coordinate),
/// or any stack of frames `frame_interval` apart. `opts.variable` is for NetCDF files only.
pub fn load_fit_samples(
    file: &Path,
    format: DataFormat,
    opts: &LoadOptions,
    frame_interval: Option<f64>,
) -> Result<
    (
        crate::env::loaders::Samples,
        crate::env::loaders::FileFormat,
    ),
    crate::env::loaders::LoadError,
> {
    use crate::env::loaders::{self as l, FileFormat as F};
    if let Some(dt) = frame_interval.filter(|dt| !(dt.is_finite() && *dt > 0.0)) {
        return Err(l::LoadError::Data {
            path: file.to_path_buf(),
            message: format!("the frame interval must be finite and > 0, got {dt}"),
        });
    }
    let f = match format.file_format() {
        Some(f) => f,
        None => l::detect_format(file)?,
    };
    let samples = match frame_interval {
        #[cfg(feature = "netcdf")]
        None if f == F::Netcdf && l::netcdf::has_time_axis(file, opts.variable.as_deref())? => {
            l::netcdf::load_netcdf_frames(file, opts.variable.as_deref())?.samples()
        }
        None => load_samples_as(file, f, opts)?,
        Some(dt) => l::load_frames(file, f, &opts.raster, dt)?.samples(),
    };
    if opts.variable.is_some() && f != F::Netcdf {
        return Err(l::LoadError::Data {
            path: file.to_path_buf(),
            message: format!("a variable names a NetCDF variable; this file is {f}"),
        });
    }
    Ok((samples, f))
}

/// `interpolation = "knn" | "gp"`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum InterpolationKind {
    #[default]
    Knn,
    Gp,
}

fn default_cell_size() -> f64 {
    3.0
}
fn default_k() -> usize {
    10
}

/// A field environment built once per config (its ground truth is precomputed).
#[derive(Clone)]
pub struct LoadedField(pub Arc<StaticField>);

impl std::fmt::Debug for LoadedField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LoadedField({})", self.0.name())
    }
}

impl PartialEq for LoadedField {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// GP hyperparameters, in workspace units.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GpConfig {
    pub mean: f64,
    pub outputscale: f64,
    /// One lengthscale for every input dimension (isotropic RBF)...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lengthscale: Option<f64>,
    /// ...or one per dimension (x, y, third axis).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::limits::exact_array"
    )]
    pub lengthscales: Option<[f64; 3]>,
    /// Observation-noise variance.
    pub noise: f64,
}

impl GpConfig {
    /// The `[gp]` table of fitted hyperparameters: one `lengthscale` unless `per_dimension`.
    pub fn from_hyperparams(h: &Hyperparams, per_dimension: bool) -> Self {
        Self {
            mean: h.mean,
            outputscale: h.outputscale,
            lengthscale: (!per_dimension).then_some(h.lengthscales[0]),
            lengthscales: per_dimension.then_some(h.lengthscales),
            noise: h.noise,
        }
    }

    /// The table as TOML, headed `[gp]`, ready to paste into a config.
    pub fn to_toml_table(&self) -> String {
        #[derive(Serialize)]
        struct Table<'a> {
            gp: &'a GpConfig,
        }
        toml::to_string(&Table { gp: self }).expect("finite hyperparameters serialise")
    }
}

/// The reward of a visited cell.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    #[serde(default)]
    pub kind: RewardKind,
    /// Exploration weight c.
    #[serde(default = "default_c")]
    pub c: f64,
}

fn default_c() -> f64 {
    10.0
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            kind: RewardKind::default(),
            c: default_c(),
        }
    }
}

/// `exploration = 3.5` or `exploration = "observed"`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum ExplorationSpec {
    Fixed(f64),
    Named(String),
}

/// The tree search.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Which planner: POMCP (default) or a baseline ([`crate::planner::baselines`]).
    #[serde(default, skip_serializing_if = "PlannerKind::is_pomcp")]
    pub kind: PlannerKind,
    /// Discount γ.
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Steps per simulation; when absent, the smallest d with γ^d < `horizon_threshold`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<u32>,
    #[serde(default = "default_threshold")]
    pub horizon_threshold: f64,
    /// b of UCB1: a number, or "observed".
    #[serde(default = "default_exploration")]
    pub exploration: ExplorationSpec,
    /// The root's arm-selection algorithm (b above is UCB1's constant, used below the
    /// root and at the root under `uct`).
    #[serde(default)]
    pub root_algorithm: RootAlgorithm,
    /// How the executed action is chosen: "mean" or "algorithm".
    #[serde(default)]
    pub recommend: Recommend,
    /// How many planned actions to execute before replanning.
    #[serde(default)]
    pub commitment: PlanCommitment,
    /// K: random rollouts per new leaf, their mean backed up (1 = the paper). Omitted from
    /// written configs at 1, so results of the paper's setting read as before.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub rollouts_per_leaf: u32,
    /// W: simulations per planning call handed out together with a virtual loss (1 = the
    /// paper's sequential search).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub simulations_per_wave: u32,
}

/// The largest K and W accepted: a lockstep wave holds episodes × W × K rollouts, and
/// beyond these the tree sees too few waves per call to be a search at all.
pub const MAX_ROLLOUTS_PER_LEAF: u32 = 1024;
pub const MAX_SIMULATIONS_PER_WAVE: u32 = 1024;

fn one() -> u32 {
    1
}
fn is_one(v: &u32) -> bool {
    *v == 1
}
fn is_default_precision(p: &crate::rollout::gpu::PrecisionChoice) -> bool {
    *p == crate::rollout::gpu::PrecisionChoice::default()
}

fn default_gamma() -> f64 {
    0.8
}
fn default_threshold() -> f64 {
    0.005
}
fn default_exploration() -> ExplorationSpec {
    ExplorationSpec::Named("observed".into())
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            kind: PlannerKind::default(),
            gamma: default_gamma(),
            horizon: None,
            horizon_threshold: default_threshold(),
            exploration: default_exploration(),
            root_algorithm: RootAlgorithm::default(),
            recommend: Recommend::default(),
            commitment: PlanCommitment::default(),
            rollouts_per_leaf: 1,
            simulations_per_wave: 1,
        }
    }
}

/// How rollouts are spread over an episode:
/// `allocation = { kind = "fixed" }` or `{ kind = "beta", alpha = 6, beta = 1, mode = "slice" }`.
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

/// The episode loop.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Samples of the episode (the paper's path budget B, in steps); the loop runs while
    /// more than one step is left, so `steps − 1` actions are executed and `steps` samples
    /// taken.
    #[serde(default = "default_steps")]
    pub steps: u32,
    /// The episode's simulation budget: tree descents over all planning calls, each
    /// with `planner.rollouts_per_leaf` random rollouts (the paper's rollout budget at
    /// K = 1).
    #[serde(default = "default_total")]
    pub total_simulations: u32,
    #[serde(default = "default_allocation")]
    pub allocation: AllocationConfig,
}

fn default_steps() -> u32 {
    200
}
fn default_total() -> u32 {
    30_000
}
fn default_allocation() -> AllocationConfig {
    AllocationConfig::Fixed {}
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            steps: default_steps(),
            total_simulations: default_total(),
            allocation: default_allocation(),
        }
    }
}

/// The `[gp]` key a lengthscale came from: `gp.lengthscales` when given per dimension.
fn lengthscale_key(g: &GpConfig) -> &'static str {
    if g.lengthscales.is_some() {
        "gp.lengthscales"
    } else {
        "gp.lengthscale"
    }
}

/// The GP's values within the magnitudes where its figures stay finite
/// ([`crate::limits::MAX_GP_MAGNITUDE`]: `gp.mean = 1e308` made the map metrics ∞), and
/// each lengthscale large enough that −1/(2ℓ²) is finite (ℓ² underflowing to 0 made the
/// kernel's diagonal 0 × ∞ = NaN). Run after the basic checks (finite, > 0).
fn check_gp_magnitudes(g: &GpConfig) -> Result<(), crate::limits::LimitError> {
    use crate::limits::{LimitError, MAX_GP_MAGNITUDE, MIN_GP_OUTPUTSCALE};
    if g.mean.abs() > MAX_GP_MAGNITUDE {
        return Err(LimitError::new(
            "gp.mean",
            format!(
                "|mean| must be at most {MAX_GP_MAGNITUDE:e} (so that squared errors over a whole grid stay finite), got {:?}",
                g.mean
            ),
        ));
    }
    for (key, v, lo) in [
        ("gp.outputscale", g.outputscale, MIN_GP_OUTPUTSCALE),
        ("gp.noise", g.noise, 0.0),
    ] {
        if !(lo..=MAX_GP_MAGNITUDE).contains(&v) {
            return Err(LimitError::new(
                key,
                format!(
                    "must lie in [{lo:e}, {MAX_GP_MAGNITUDE:e}] (so that the GP's products and the metrics' squares stay finite and normal), got {v:?}"
                ),
            ));
        }
    }
    for l in g.lengthscales.unwrap_or([g.lengthscale.unwrap_or(1.0); 3]) {
        // The kernel's own factor (gp::Kernel::new). Only its overflow is refused: a
        // lengthscale merely small against the cell spacing makes the kernel between
        // cells exactly 0 (the kernel's exp returns 0 below e^-708), which computes
        // correctly and ran before; 1/(2ℓ²) = ∞ makes the value at distance 0 ∞ · 0 = NaN.
        if !(-0.5 / (l * l)).is_finite() {
            return Err(LimitError::new(
                lengthscale_key(g),
                format!("{l:e} is too small: 1/(2ℓ²) overflows, leaving the kernel's value at distance 0 undefined"),
            ));
        }
    }
    Ok(())
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut cfg = Self::from_toml(&text, path)?;
        cfg.source = Some(path.to_path_buf());
        Ok(cfg)
    }

    /// Parses and validates TOML text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate(path)?;
        cfg.load_field(path)?;
        crate::config::adaptive::check_budget(&cfg, path)?;
        Ok(cfg)
    }

    fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let err = |key: &str, message: String| ConfigError::Value {
            path: path.to_path_buf(),
            key: key.to_string(),
            message,
        };
        let g = &self.gp;
        match (g.lengthscale, g.lengthscales) {
            (Some(_), Some(_)) => {
                return Err(err(
                    "gp.lengthscale",
                    "give either `lengthscale` or `lengthscales`, not both".into(),
                ))
            }
            (None, None) => {
                return Err(err(
                    "gp.lengthscale",
                    "missing: give `lengthscale` (isotropic) or `lengthscales` (per dimension)"
                        .into(),
                ))
            }
            _ => {}
        }
        self.hyperparams().validate().map_err(|e| match e {
            crate::gp::GpError::BadHyperparameter {
                name,
                expected,
                value,
            } => {
                let key = match (name, g.lengthscales.is_some()) {
                    ("lengthscale", true) => "gp.lengthscales".to_string(),
                    (n, _) => format!("gp.{n}"),
                };
                err(&key, format!("must be {expected}, got {value}"))
            }
            other => err("gp", other.to_string()),
        })?;
        check_gp_magnitudes(g).map_err(|l| err(&l.key, l.message))?;
        if !(self.reward.c.is_finite() && self.reward.c >= 0.0) {
            return Err(err(
                "reward.c",
                format!("must be finite and >= 0, got {}", self.reward.c),
            ));
        }
        let p = &self.planner;
        if !(p.gamma > 0.0 && p.gamma < 1.0) {
            return Err(err(
                "planner.gamma",
                format!("must lie in (0, 1), got {}", p.gamma),
            ));
        }
        if !(p.horizon_threshold > 0.0 && p.horizon_threshold < 1.0) {
            return Err(err(
                "planner.horizon_threshold",
                format!("must lie in (0, 1), got {}", p.horizon_threshold),
            ));
        }
        if p.horizon == Some(0) {
            return Err(err("planner.horizon", "must be >= 1, got 0".into()));
        }
        for (key, v, max) in [
            (
                "planner.rollouts_per_leaf",
                p.rollouts_per_leaf,
                MAX_ROLLOUTS_PER_LEAF,
            ),
            (
                "planner.simulations_per_wave",
                p.simulations_per_wave,
                MAX_SIMULATIONS_PER_WAVE,
            ),
        ] {
            if !(1..=max).contains(&v) {
                return Err(err(key, format!("must lie in 1..={max}, got {v}")));
            }
        }
        match &p.exploration {
            ExplorationSpec::Fixed(b) if !(b.is_finite() && *b >= 0.0) => {
                return Err(err(
                    "planner.exploration",
                    format!("must be a number >= 0 or \"observed\", got {b}"),
                ))
            }
            ExplorationSpec::Named(s) if s != "observed" => {
                return Err(err(
                    "planner.exploration",
                    format!("must be a number >= 0 or \"observed\", got \"{s}\""),
                ))
            }
            _ => {}
        }
        p.root_algorithm
            .validate("planner.root_algorithm")
            .and_then(|()| p.commitment.validate("planner.commitment"))
            .map_err(|l| err(&l.key, l.message))?;
        let e = &self.episode;
        if let AllocationConfig::Beta { alpha, beta, .. } = e.allocation {
            for (key, v) in [
                ("episode.allocation.alpha", alpha),
                ("episode.allocation.beta", beta),
            ] {
                crate::limits::beta_shape(key, v).map_err(|l| err(&l.key, l.message))?;
            }
        }
        if let AllocationConfig::Adaptive { .. } = e.allocation {
            crate::config::adaptive::validate(&e.allocation, &err)?;
        }
        if e.steps < 2 {
            return Err(err(
                "episode.steps",
                format!(
                    "must be >= 2 (one action needs two samples), got {}",
                    e.steps
                ),
            ));
        }
        if matches!(self.environment, EnvironmentConfig::Dynamic {}) {
            // Every action advances the dynamic function's time axis by one slice, so a
            // budget past its last slice would sample the last slice over and over.
            let slices = DynamicFunction::new().grid().dims[2];
            if e.steps > slices {
                return Err(err(
                    "episode.steps",
                    format!(
                        "must be <= {slices} for the dynamic function (its time slices), got {}",
                        e.steps
                    ),
                ));
            }
        }
        self.limits
            .validate()
            .and_then(|()| {
                crate::limits::episode_budget(
                    e.steps,
                    e.total_simulations,
                    self.limits.episode_budget(),
                )
            })
            .map_err(|l| err(&l.key, l.message))?;
        if e.total_simulations < e.steps {
            return Err(err(
                "episode.total_simulations",
                format!(
                    "must be at least episode.steps ({}) so every planning call gets a simulation, got {}",
                    e.steps, e.total_simulations
                ),
            ));
        }
        Ok(())
    }

    /// Loads a field environment's data (relative to the config file's directory).
    fn load_field(&mut self, path: &Path) -> Result<(), ConfigError> {
        let EnvironmentConfig::Field {
            data,
            cell_size,
            interpolation,
            k,
            columns,
            format,
            nodata,
            npz_array,
            time_step,
            frame_interval,
            variable,
            mission_steps,
            raster_cell_size,
            cells,
            start,
        } = &self.environment
        else {
            return Ok(());
        };
        let err = |key: &str, message: String| ConfigError::Value {
            path: path.to_path_buf(),
            key: key.into(),
            message,
        };
        let file = path.parent().unwrap_or(Path::new(".")).join(data);
        let raster_cell = raster_cell_size.unwrap_or(*cell_size);
        if !(raster_cell.is_finite() && raster_cell > 0.0) {
            return Err(err(
                // Blame the key the value came from.
                if raster_cell_size.is_some() {
                    "environment.raster_cell_size"
                } else {
                    "environment.cell_size"
                },
                format!("must be finite and > 0, got {raster_cell}"),
            ));
        }
        if let Some(v) = nodata {
            if !v.is_finite() {
                return Err(err(
                    "environment.nodata",
                    format!("must be finite (NaN is always no data), got {v}"),
                ));
            }
        }
        let opts = LoadOptions {
            columns: columns.clone(),
            mission_steps: *mission_steps,
            raster: crate::env::loaders::RasterOptions {
                cell: raster_cell,
                nodata: *nodata,
                npz_array: npz_array.clone(),
            },
            variable: variable.clone(),
        };
        let name = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("field")
            .to_string();
        if let Some(ts) = time_step {
            let interval = frame_interval.unwrap_or(1.0);
            if !(interval.is_finite() && interval > 0.0) {
                return Err(err(
                    "environment.frame_interval",
                    format!("must be finite and > 0, got {interval}"),
                ));
            }
            if cells.is_some() {
                return Err(err(
                    "environment.cells",
                    "a time-varying field's grid is its data's cells".into(),
                ));
            }
            let fmt = match format.file_format() {
                Some(f) => f,
                None => crate::env::loaders::detect_format(&file)
                    .map_err(|e| err("environment.data", e.to_string()))?,
            };
            let frames = match fmt {
                #[cfg(feature = "netcdf")]
                crate::env::loaders::FileFormat::Netcdf => {
                    if frame_interval.is_some() {
                        return Err(err(
                            "environment.frame_interval",
                            "a NetCDF file's time coordinate gives the frame interval".into(),
                        ));
                    }
                    crate::env::loaders::netcdf::load_netcdf_frames(&file, variable.as_deref())
                }
                _ => crate::env::loaders::load_frames(&file, fmt, &opts.raster, interval),
            }
            .map_err(|e| err("environment.data", e.to_string()))?;
            let field = StaticField::time_varying(&name, &frames, *ts, *start)
                .map_err(|e| err("environment.time_step", e.to_string()))?;
            if *format == DataFormat::Auto {
                self.detected_format = Some((file.clone(), fmt));
            }
            self.field = Some(LoadedField(Arc::new(field)));
            return Ok(());
        }
        if frame_interval.is_some() {
            return Err(err(
                "environment.frame_interval",
                "only with time_step (a time-varying field)".into(),
            ));
        }
        let (samples, detected) = load_samples_with(&file, *format, &opts)
            .map_err(|e| err("environment.data", e.to_string()))?;
        if *format == DataFormat::Auto {
            self.detected_format = Some((file.clone(), detected));
        }
        let how = match interpolation {
            InterpolationKind::Knn => Interpolation::Knn { k: *k },
            InterpolationKind::Gp => Interpolation::Gp(self.hyperparams()),
        };
        let field = StaticField::with_truth_limit(
            &name,
            &samples,
            match cells {
                Some(c) => GridSize::Counts(*c),
                None => GridSize::CellSize(*cell_size),
            },
            *start,
            how,
            self.limits.truth_cost(),
        )
        .map_err(|e| match e {
            crate::env::field::FieldError::Limit(l) => err(&l.key, l.message),
            e => err("environment", e.to_string()),
        })?;
        self.field = Some(LoadedField(Arc::new(field)));
        Ok(())
    }

    /// The GP hyperparameters.
    pub fn hyperparams(&self) -> Hyperparams {
        let g = &self.gp;
        Hyperparams {
            mean: g.mean,
            outputscale: g.outputscale,
            lengthscales: g
                .lengthscales
                .unwrap_or([g.lengthscale.unwrap_or(f64::NAN); 3]),
            noise: g.noise,
        }
    }

    /// The reward function.
    pub fn reward_spec(&self) -> RewardSpec {
        RewardSpec {
            kind: self.reward.kind,
            c: self.reward.c,
        }
    }

    /// The tree-search settings.
    pub fn search_settings(&self) -> SearchSettings {
        let p = &self.planner;
        SearchSettings {
            gamma: p.gamma,
            horizon: p
                .horizon
                .unwrap_or_else(|| horizon_for(p.gamma, p.horizon_threshold)),
            exploration: match p.exploration {
                ExplorationSpec::Fixed(b) => ExplorationConstant::Fixed(b),
                ExplorationSpec::Named(_) => ExplorationConstant::Observed,
            },
            root: p.root_algorithm,
            recommend: p.recommend,
            rollouts_per_leaf: p.rollouts_per_leaf,
            simulations_per_wave: p.simulations_per_wave,
        }
    }

    /// The plan-commitment policy.
    pub fn plan_commitment(&self) -> PlanCommitment {
        self.planner.commitment
    }

    /// The rollout allocation.
    pub fn rollout_allocation(&self) -> RolloutAllocation {
        match self.episode.allocation {
            AllocationConfig::Fixed {} => RolloutAllocation::Fixed,
            AllocationConfig::Beta { alpha, beta, mode } => {
                RolloutAllocation::Beta { alpha, beta, mode }
            }
            ref a @ AllocationConfig::Adaptive { .. } => {
                RolloutAllocation::Adaptive(crate::config::adaptive::resolve(a).expect("validated"))
            }
        }
    }

    /// The environment the config names; `None` for a field whose data is not loaded (a
    /// config assembled by hand rather than parsed).
    pub fn environment(&self) -> Option<Arc<dyn Environment>> {
        match (&self.environment, &self.field) {
            (EnvironmentConfig::Dynamic {}, _) => Some(Arc::new(DynamicFunction::new())),
            (EnvironmentConfig::Field { .. }, Some(f)) => Some(f.0.clone()),
            (EnvironmentConfig::Field { .. }, None) => None,
        }
    }

    /// This config with dotted keys replaced ("reward.c" = 3.0, a sweep's parameters),
    /// validated like a file. An unknown key or a value of the wrong type is an error
    /// naming the key; an integer given for a float key is taken as that float. Field data
    /// is loaded again only when a key under `environment` changes.
    pub fn with_overrides(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<Config, ConfigError> {
        let path = self
            .source
            .clone()
            .unwrap_or_else(|| PathBuf::from("<config>"));
        let err = |key: &str, message: String| ConfigError::Value {
            path: path.clone(),
            key: key.to_string(),
            message,
        };
        // Two keys of one subtree ("reward" and "reward.c", or one key twice) would apply
        // in list order, the later silently overriding part of the earlier.
        if let Some((first, second)) = overlapping_keys(overrides.iter().map(|(k, _)| k.as_str())) {
            return Err(err(
                second,
                format!("overlaps `{first}`: one names a part of the other, which the later would silently override; give the table or the keys inside it, not both"),
            ));
        }
        let base = toml::Value::try_from(self).expect("a config serialises");
        let apply = |value: &mut toml::Value, key: &str, v: &toml::Value| {
            if matches!(key, "seed" | "backend") {
                return Err(err(
                    key,
                    "not a sweep key (seeds and the backend are given separately)".into(),
                ));
            }
            set_dotted(value, key, v.clone()).map_err(|m| err(key, m))
        };
        // Each key alone first, so a bad one is named even when several change.
        for (key, v) in overrides {
            let mut one = base.clone();
            apply(&mut one, key, v)?;
            one.try_into::<Config>()
                .map_err(|e| err(key, e.to_string().trim_end().to_string()))?;
        }
        let mut value = base;
        for (key, v) in overrides {
            apply(&mut value, key, v)?;
        }
        let mut cfg: Config = value.try_into().map_err(|e| {
            let keys: Vec<&str> = overrides.iter().map(|(k, _)| k.as_str()).collect();
            err(&keys.join(", "), e.to_string().trim_end().to_string())
        })?;
        cfg.validate(&path)?;
        cfg.source = self.source.clone();
        if overrides.iter().any(|(k, _)| {
            k == "environment"
                || k.starts_with("environment.")
                || k == "limits"
                || k.starts_with("limits.")
        }) {
            cfg.load_field(&path)?;
        } else {
            cfg.field = self.field.clone();
        }
        crate::config::adaptive::check_budget(&cfg, &path)?;
        Ok(cfg)
    }

    /// The config as TOML (recorded in every summary).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated config serialises")
    }
}

/// The first pair of dotted keys that set overlapping parts of a config: the same key
/// twice, or one key a prefix of the other at a dot ("reward" and "reward.c", in either
/// order). Returns (the earlier key, the later one) in `keys`' order. Linear in the keys'
/// total length (a hash set of every key and its dotted prefixes), so a file of many keys
/// costs no quadratic scan.
pub fn overlapping_keys<'a>(keys: impl IntoIterator<Item = &'a str>) -> Option<(&'a str, &'a str)> {
    // Every key seen, and every dotted prefix of one (mapped to the key it came from).
    let mut whole: std::collections::HashSet<&'a str> = Default::default();
    let mut prefixes: std::collections::HashMap<&'a str, &'a str> = Default::default();
    for key in keys {
        if let Some(earlier) = whole.get(key).or_else(|| prefixes.get(key)) {
            return Some((earlier, key));
        }
        for (i, _) in key.match_indices('.') {
            if let Some(earlier) = whole.get(&key[..i]) {
                return Some((earlier, key));
            }
        }
        whole.insert(key);
        for (i, _) in key.match_indices('.') {
            prefixes.entry(&key[..i]).or_insert(key);
        }
    }
    None
}

/// Sets `key` ("a.b.c") in a TOML table, creating missing tables on the way (an unknown
/// key then fails deserialisation, naming the field).
fn set_dotted(root: &mut toml::Value, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("not a dotted key path such as \"reward.c\"".into());
    }
    let mut cur = root;
    for (i, part) in parts.iter().enumerate() {
        let table = cur
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is not a table", parts[..i].join(".")))?;
        if i + 1 == parts.len() {
            let value = match (table.get(*part), value) {
                // Integers for float keys ("reward.c" = [0, 1, 3]) mean those floats.
                (Some(toml::Value::Float(_)), toml::Value::Integer(n)) => {
                    toml::Value::Float(n as f64)
                }
                (_, v) => v,
            };
            table.insert(part.to_string(), value);
            return Ok(());
        }
        cur = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::map::Map::new()));
    }
    unreachable!("the loop returns at the last part")
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_fitted_gp_table_reads_back_as_the_same_hyperparameters() {
        let h = crate::gp::Hyperparams {
            mean: 0.1,
            outputscale: 2.5e-3,
            lengthscales: [1.25, 3.0, 0.1 + 0.2],
            noise: 1e-7,
        };
        for per_dimension in [false, true] {
            let text = super::GpConfig::from_hyperparams(&h, per_dimension).to_toml_table();
            assert!(text.starts_with("[gp]\n"), "{text}");
            #[derive(serde::Deserialize)]
            struct T {
                gp: super::GpConfig,
            }
            let back: T = toml::from_str(&text).unwrap();
            assert_eq!(back.gp.mean, h.mean);
            assert_eq!(back.gp.noise, h.noise);
            match per_dimension {
                true => assert_eq!(back.gp.lengthscales, Some(h.lengthscales)),
                false => assert_eq!(back.gp.lengthscale, Some(1.25)),
            }
        }
    }

    use super::*;

    fn base() -> Config {
        Config::from_toml(
            "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n",
            "base.toml".as_ref(),
        )
        .unwrap()
    }

    /// The planner's strategy tables parse straight into the planner's own types, and a
    /// bad parameter is an error naming its full key.
    #[test]
    fn planner_tables_parse_into_domain_types_and_bad_values_name_their_key() {
        let with = |planner: &str| {
            Config::from_toml(
                &format!("[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[planner]\n{planner}\n"),
                "p.toml".as_ref(),
            )
        };
        let c = with("root_algorithm = { algorithm = \"ugapeb\", epsilon = 2.5 }\nrecommend = \"algorithm\"\ncommitment = { kind = \"ugapec\", epsilon = 5.0 }").unwrap();
        assert_eq!(
            c.planner.root_algorithm,
            RootAlgorithm::UGapEb { epsilon: 2.5 }
        );
        assert_eq!(
            c.search_settings().root,
            RootAlgorithm::UGapEb { epsilon: 2.5 }
        );
        assert_eq!(c.planner.recommend, Recommend::Algorithm);
        // delta defaults to 0.1 (UGapEc's confidence 90 %).
        assert_eq!(
            c.plan_commitment(),
            PlanCommitment::UGapEc {
                epsilon: 5.0,
                delta: 0.1
            }
        );
        let c = with("root_algorithm = { algorithm = \"successive_rejects\" }\ncommitment = { kind = \"ttest\", p = 0.05 }").unwrap();
        assert_eq!(
            c.planner.root_algorithm,
            RootAlgorithm::SuccessiveRejects {}
        );
        assert_eq!(c.plan_commitment(), PlanCommitment::TTest { p: 0.05 });
        let d = base();
        assert_eq!(
            (d.planner.root_algorithm, d.plan_commitment()),
            (RootAlgorithm::Uct {}, PlanCommitment::First {})
        );
        // A written config reads back as the same planner.
        let again = Config::from_toml(&c.to_toml(), "again.toml".as_ref()).unwrap();
        assert_eq!(again.planner, c.planner);
        for (planner, key) in [
            (
                "root_algorithm = { algorithm = \"ugapeb\", epsilon = 0.0 }",
                "planner.root_algorithm.epsilon",
            ),
            (
                "commitment = { kind = \"fixed\", k = 0 }",
                "planner.commitment.k",
            ),
            (
                "commitment = { kind = \"ttest\", p = 1.0 }",
                "planner.commitment.p",
            ),
            (
                "commitment = { kind = \"ugapec\", epsilon = -1.0 }",
                "planner.commitment.epsilon",
            ),
            (
                "commitment = { kind = \"ugapec\", epsilon = 1.0, delta = 0.0 }",
                "planner.commitment.delta",
            ),
        ] {
            match with(planner) {
                Err(ConfigError::Value { key: k, .. }) => assert_eq!(k, key, "{planner}"),
                other => panic!("{planner}: {other:?}"),
            }
        }
        for planner in [
            "root_algorithm = { algorithm = \"ucb\" }",
            "root_algorithm = { algorithm = \"uct\", epsilon = 1.0 }",
            "root_exploration = { algorithm = \"uct\" }",
            "commitment = { kind = \"ttest\" }",
            "recommend = \"best\"",
            "commitment = { kind = \"first\", k = 3 }",
            "root_algorithm = { algorithm = \"successive_rejects\", epsilon = 1.0 }",
        ] {
            assert!(
                matches!(with(planner), Err(ConfigError::Parse { .. })),
                "{planner}"
            );
        }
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

    #[test]
    fn fit_samples_load_a_survey_and_refuse_options_it_cannot_have() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("survey.csv");
        std::fs::write(&csv, "x,y,value\n0,0,1.5\n1,0,2.5\n0,2,3.5\n").unwrap();
        let opts = LoadOptions::default();
        let (s, f) = load_fit_samples(&csv, DataFormat::Auto, &opts, None).unwrap();
        assert_eq!(f, crate::env::loaders::FileFormat::Csv);
        assert_eq!(s.values, vec![1.5, 2.5, 3.5]);
        assert_eq!(s.points[2], [0.0, 2.0, 0.0]);
        let with_variable = LoadOptions {
            variable: Some("chl".into()),
            ..LoadOptions::default()
        };
        let e = load_fit_samples(&csv, DataFormat::Auto, &with_variable, None).unwrap_err();
        assert!(
            e.to_string().contains("NetCDF variable") && e.to_string().contains("survey.csv"),
            "{e}"
        );
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = load_fit_samples(&csv, DataFormat::Auto, &opts, Some(dt)).unwrap_err();
            assert!(e.to_string().contains("frame interval"), "{dt}: {e}");
        }
        // Scattered samples are not frames: an error, not a panic.
        assert!(load_fit_samples(&csv, DataFormat::Auto, &opts, Some(1.0)).is_err());
    }

    #[test]
    fn overrides_set_dotted_keys_and_name_bad_ones() {
        let b = base();
        let c = b
            .with_overrides(&[
                ("reward.c".into(), toml::Value::Integer(3)),
                ("planner.gamma".into(), toml::Value::Float(0.5)),
                ("planner.kind".into(), toml::Value::String("greedy".into())),
            ])
            .unwrap();
        assert_eq!(c.reward.c, 3.0);
        assert_eq!(c.planner.gamma, 0.5);
        assert_eq!(c.planner.kind, PlannerKind::Greedy);
        assert_eq!(b.reward.c, 10.0, "the base is untouched");
        let bad = |key: &str, v: toml::Value| {
            let e = b
                .with_overrides(&[
                    ("reward.c".into(), toml::Value::Float(1.0)),
                    (key.into(), v),
                ])
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("`{key}`")), "{key}: {e}");
            e
        };
        bad("reward.cc", toml::Value::Float(1.0));
        bad("rewrd.c", toml::Value::Float(1.0));
        let e = bad("planner.gamma", toml::Value::String("high".into()));
        assert!(e.contains("invalid type"), "{e}");
        let e = bad("planner.gamma", toml::Value::Float(1.5));
        assert!(e.contains("(0, 1)"), "{e}");
        bad("reward.c.x", toml::Value::Float(1.0));
        bad("seed", toml::Value::Integer(1));
        let e = bad("episode.steps", toml::Value::Integer(500));
        assert!(e.contains("200"), "{e}");
    }
}
