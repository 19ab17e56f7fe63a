//! The command line's clap types: every subcommand and flag (the library carries none).

use clap::{Parser, Subcommand};
use std::path::PathBuf;

pub use super::flags::{BackendArg, GpuPrecisionArg};

#[derive(Parser)]
#[command(name = "gpomcp", version)]
#[command(about = "POMCP with a Gaussian-process belief for adaptive sampling")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run episodes of a config and write steps.csv and summary.json.
    Run(RunArgs),
    /// Sweep over any config keys (a sweep TOML: `base`, `seeds`, a `[grid]` of dotted keys
    /// and their values); crash-safe, resumable, shardable like grid-search; prints the
    /// top combinations.
    Sweep {
        /// Sweep TOML.
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        run: SweepArgs,
    },
    /// Grid search over beta rollout-allocation curves (crash-safe results, resumable,
    /// shardable); prints the top curves.
    GridSearch {
        /// Grid-search TOML (a `[grid_search]` table naming a base config).
        #[arg(long, default_value = "configs/grid-search-dynamic.toml")]
        config: PathBuf,
        #[command(flatten)]
        run: SweepArgs,
    },
    /// Run one of the paper's comparison suites over seeds and write a markdown table:
    /// allocation (Fig. 3a), commitment (Fig. 3d-e), combined (Fig. 4), wallclock (appendix),
    /// baselines (random walk, greedy and lawnmower beside the baseline and combined method),
    /// adaptive (adaptive rollout allocation beside fixed, beta curves and the combined method).
    Experiment(ExperimentArgs),
    /// Merge the results of grid-search or sweep shards (directories or results.jsonl files).
    Merge {
        /// Output directory for the merged results.jsonl and top.md.
        #[arg(long)]
        out: PathBuf,
        /// Merge even when the shards miss some of the search's jobs.
        #[arg(long)]
        partial: bool,
        /// What top.md ranks by (as for `sweep`).
        #[arg(long, default_value = "accumulated_reward")]
        metric: String,
        inputs: Vec<PathBuf>,
    },
    /// Print the per-step rollout allocation of a beta curve (and draw it), to see a
    /// curve before spending a grid search on it.
    Curves(CurvesArgs),
    /// Draw the figures of a grid-search, sweep or experiment output directory (SVG; --png
    /// also renders each as PNG in-process, with the shipped font).
    Plot {
        dir: PathBuf,
        #[arg(long)]
        png: bool,
    },
    /// Measure rollout throughput (simulated steps per second) per backend, batch size and
    /// n, and the wall time of one lockstep wave; prints a markdown table.
    Bench(BenchArgs),
    /// List the GPU adapters wgpu sees (Vulkan, Metal, DX12), whether each has f64 shaders, and which one
    /// `--backend gpu` uses.
    Adapters,
    /// Plan live over JSON lines on stdin/stdout (one request per line: observe, plan,
    /// belief, info, reset; see the README), for robot stacks in any language.
    Serve {
        /// Read requests from stdin and write replies to stdout (the only transport).
        #[arg(long, required = true)]
        stdio: bool,
        /// TOML config (default: the built-in dynamic-function baseline).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Rollout seed (overrides the config's `seed`).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Write a synthetic EcoMapper survey log (lawnmower-undulate, ~186 × 210 × 15 m)
    /// through a chlorophyll-like field: variant 1 (two plumes, ~6-23 ug/L) or 2 (four,
    /// ~20-90 ug/L).
    SynthLake {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=2))]
        variant: u32,
    },
    /// Fit GP hyperparameters by maximum marginal likelihood — on survey data (--data) or
    /// on an environment's oracle grid — and print them as a `[gp]` TOML block.
    Fit(FitArgs),
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// TOML config (default: the built-in dynamic-function baseline).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed (overrides the config's `seed`).
    #[arg(long, conflicts_with = "seeds")]
    pub seed: Option<u64>,
    /// Range of seeds A..B (B excluded, as Rust ranges: 0..5 = seeds 0-4), run in parallel.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Output directory (default: runs/<config name>-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// CPU threads: seeds run as independent one-thread episodes, this many at a time
    /// (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Rollout backend (overrides the config's `backend`): auto = a hardware GPU where
    /// the cost model says it is faster for the job, else the CPU.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// GPU arithmetic (overrides the config's `gpu_precision`): auto = f64 where the
    /// adapter has it, else f32.
    #[arg(long, value_enum)]
    pub gpu_precision: Option<GpuPrecisionArg>,
    /// --out holds an earlier run of this config: keep its finished seeds, run the rest.
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// --out holds an earlier run: clear gpomcp's results from it first.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// allocation | commitment | combined | wallclock | baselines | adaptive
    pub suite: String,
    /// Environment prefix of the config files.
    #[arg(long, default_value = "dynamic")]
    pub env: String,
    /// Directory of the config files (configs/fitted-gp for our own fitted GP).
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Seeds A..B (end excluded).
    #[arg(long, default_value = "0..5")]
    pub seeds: String,
    /// Output directory (default: runs/experiment-<suite>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// CPU threads (0 = all cores; the wallclock suite always uses one).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Rollout backend (overrides the configs' `backend`; the wallclock suite always
    /// runs on one CPU thread, as the paper timed it).
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    #[arg(long, value_enum)]
    pub gpu_precision: Option<GpuPrecisionArg>,
    /// --out holds an earlier run of this suite: keep its finished seeds, run the rest.
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// The metric of the table's paired differences (as for `sweep`).
    #[arg(long, default_value = "accumulated_reward")]
    pub metric: String,
    /// --out holds an earlier run: clear gpomcp's results from it first.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args)]
pub struct CurvesArgs {
    #[arg(long)]
    pub alpha: f64,
    #[arg(long)]
    pub beta: f64,
    /// carry_over or slice.
    #[arg(long, default_value = "carry_over")]
    pub mode: String,
    #[arg(long, default_value_t = 200)]
    pub steps: u32,
    #[arg(long, default_value_t = 30000)]
    pub total: u32,
    /// Actions A (the floor is A + 2 simulations per call).
    #[arg(long, default_value_t = 5)]
    pub actions: usize,
    /// Also draw the per-step and cumulative allocation to this SVG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Backends: cpu1 (one thread), cpu (all cores), gpu (any adapter, f64 where it
    /// has it), gpu-f32, gpu-f64.
    #[arg(long, value_delimiter = ',', default_value = "cpu1,cpu,gpu")]
    pub backends: Vec<String>,
    /// Batch sizes (requests per simulate call).
    #[arg(long, value_delimiter = ',', default_value = "1,16,256,4096,65536")]
    pub batches: Vec<usize>,
    /// Real samples per belief.
    #[arg(long, value_delimiter = ',', default_value = "50,200")]
    pub n: Vec<usize>,
    /// Minimum measured seconds per cell of the table.
    #[arg(long, default_value_t = 0.5)]
    pub min_seconds: f64,
    /// Episodes in the lockstep-wave measurement (0 = skip it).
    #[arg(long, default_value_t = 245)]
    pub wave: usize,
    /// Episodes of the built-in baseline (shortened to --breakdown-steps) run in
    /// lockstep to split a wave's latency into upload, device, readback and CPU tree
    /// work (0 = skip it).
    #[arg(long, default_value_t = 16)]
    pub breakdown_episodes: usize,
    #[arg(long, default_value_t = 20)]
    pub breakdown_steps: u32,
    /// Instead of timing: the GPU backend's device bytes per episode (n = 50, 200,
    /// 1000), the lockstep batch that fits --device-memory, and the FLOPs per planning
    /// call of its table work and its simulations, counted on the host for one built-in
    /// baseline episode (no device needed).
    #[arg(long)]
    pub memory: bool,
    /// The device memory --memory fits batches into (e.g. 80GB, 141GB, 24GiB).
    #[arg(long, default_value = "80GB")]
    pub device_memory: String,
}

#[derive(clap::Args)]
pub struct FitArgs {
    /// Survey data to fit (instead of an oracle grid).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Format of --data (auto: detected from its content and extension).
    #[arg(long, default_value = "auto")]
    pub format: gpomcp::config::DataFormat,
    /// Rasters: a no-data value besides NaN (overrides the file's own).
    #[arg(long, allow_hyphen_values = true)]
    pub nodata: Option<f64>,
    /// .npz: the array to fit.
    #[arg(long)]
    pub npz_array: Option<String>,
    /// NetCDF: the variable to fit (default: the only data variable). A variable with a
    /// time axis is fitted on its (x, y, t) samples.
    #[arg(long)]
    pub variable: Option<String>,
    /// Fit a time-varying field: --data is a 3-D array (t, y, x) of frames this far
    /// apart in time; the samples are (x, y, t) (use --per-dimension).
    #[arg(long)]
    pub frame_interval: Option<f64>,
    /// Value column of a CSV file (x, y, z are the coordinate columns).
    #[arg(long, default_value = "value")]
    pub value_column: String,
    /// EcoMapper: keep mission steps A,B (inclusive).
    #[arg(long, value_delimiter = ',')]
    pub mission_steps: Option<Vec<f64>>,
    /// Rasters: metres between cells.
    #[arg(long, default_value_t = 1.0)]
    pub raster_cell_size: f64,
    /// Environment whose oracle grid to fit (the reference procedure: a 10 × 10 × 10
    /// grid of the function over its workspace).
    #[arg(long, default_value = "dynamic")]
    pub env: String,
    /// Points per axis of the oracle grid.
    #[arg(long, default_value_t = 10)]
    pub points: usize,
    /// One lengthscale per dimension.
    #[arg(long)]
    pub per_dimension: bool,
    /// Fit on at most this many points (an evenly strided subsample above it; the
    /// cost is O(n³) per step).
    #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(2..=50_000))]
    pub max_points: u64,
}

/// How `sweep` and `grid-search` run their jobs (flags shared by both).
#[derive(clap::Args)]
pub struct SweepArgs {
    /// Output directory (default: runs/<config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue an interrupted run in --out, skipping finished episodes.
    #[arg(long)]
    pub resume: bool,
    /// Run only part I of N of the jobs (0-based), e.g. 0/4.
    #[arg(long)]
    pub shard: Option<String>,
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// CPU threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// What top.md ranks by: accumulated_reward | max_found | map_rmse | regret (lower is better).
    #[arg(long, default_value = "accumulated_reward")]
    pub metric: String,
}
