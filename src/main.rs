//! The `gpomcp` command line. Thin by design: parsing, progress and messages live here;
//! everything else is in the library.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use gpomcp::batch::run_lockstep_with;
use gpomcp::config::Config;
use gpomcp::env::dynamic::DynamicFunction;
use gpomcp::episode::{run_episode_with, EpisodeError, EpisodeResult};
use gpomcp::experiment::grid::{top_table, GridSearch, Shard};
use gpomcp::experiment::run::run_sweep;
use gpomcp::gp::fit::{fit, FitOptions};
use gpomcp::results::{write_atomic, write_episode, Aggregate};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::PrecisionChoice;
use gpomcp::rollout::{make_backend, BackendKind};
use rayon::prelude::*;

/// The built-in default: the paper's baseline planner on the dynamic function.
const DEFAULT_CONFIG: &str = include_str!("../configs/dynamic-baseline.toml");

#[derive(Parser)]
#[command(
    name = "gpomcp",
    version,
    about = "POMCP with a Gaussian-process belief for adaptive sampling"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run episodes of a config and write steps.csv and summary.json.
    Run {
        /// TOML config (default: the built-in dynamic-function baseline).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seed (overrides the config's `seed`).
        #[arg(long, conflicts_with = "seeds")]
        seed: Option<u64>,
        /// Range of seeds A..B (B excluded, as Rust ranges: 0..5 = seeds 0-4), run in parallel.
        #[arg(long)]
        seeds: Option<String>,
        /// Output directory (default: runs/<config name>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Threads of the CPU backend, which runs the seeds' simulations in parallel
        /// (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Rollout backend (overrides the config's `backend`): auto = a hardware GPU when
        /// there is one, else the CPU.
        #[arg(long, value_enum)]
        backend: Option<BackendKind>,
        /// GPU arithmetic (overrides the config's `gpu_precision`): auto = f64 where the
        /// adapter has it, else f32.
        #[arg(long, value_enum)]
        gpu_precision: Option<GpuPrecisionArg>,
        /// --out holds an earlier run of this config: keep its finished seeds, run the rest.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// --out holds an earlier run: clear gpomcp's results from it first.
        #[arg(long)]
        force: bool,
    },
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
    /// baselines (random walk, greedy and lawnmower beside the baseline and combined method).
    Experiment {
        /// allocation | commitment | combined | wallclock | baselines
        suite: String,
        /// Environment prefix of the config files.
        #[arg(long, default_value = "dynamic")]
        env: String,
        /// Directory of the config files (configs/fitted-gp for our own fitted GP).
        #[arg(long, default_value = "configs")]
        configs: PathBuf,
        /// Seeds A..B (end excluded).
        #[arg(long, default_value = "0..5")]
        seeds: String,
        /// Output directory (default: runs/experiment-<suite>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// CPU threads (0 = all cores; the wallclock suite always uses one).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Merge the results of grid-search shards (directories or results.jsonl files).
    Merge {
        /// Output directory for the merged results.jsonl and top.md.
        #[arg(long)]
        out: PathBuf,
        /// Merge even when the shards miss some of the search's jobs.
        #[arg(long)]
        partial: bool,
        inputs: Vec<PathBuf>,
    },
    /// Print the per-step rollout allocation of a beta curve (and draw it), to see a
    /// curve before spending a grid search on it.
    Curves {
        #[arg(long)]
        alpha: f64,
        #[arg(long)]
        beta: f64,
        /// carry_over or slice.
        #[arg(long, default_value = "carry_over")]
        mode: String,
        #[arg(long, default_value_t = 200)]
        steps: u32,
        #[arg(long, default_value_t = 30000)]
        total: u32,
        /// Actions K (the floor is K + 2 per call).
        #[arg(long, default_value_t = 5)]
        actions: usize,
        /// Also draw the per-step and cumulative allocation to this SVG file.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Draw the figures of a grid-search or experiment output directory (SVG; --png also
    /// converts them with rsvg-convert).
    Plot {
        dir: PathBuf,
        #[arg(long)]
        png: bool,
    },
    /// Measure rollout throughput (simulated steps per second) per backend, batch size and
    /// n, and the wall time of one lockstep wave; prints a markdown table.
    Bench {
        /// Backends: cpu1 (one thread), cpu (all cores), gpu (any adapter, f64 where it
        /// has it), gpu-f32, gpu-f64.
        #[arg(long, value_delimiter = ',', default_value = "cpu1,cpu,gpu")]
        backends: Vec<String>,
        /// Batch sizes (requests per simulate call).
        #[arg(long, value_delimiter = ',', default_value = "1,16,256,4096,65536")]
        batches: Vec<usize>,
        /// Real samples per belief.
        #[arg(long, value_delimiter = ',', default_value = "50,200")]
        n: Vec<usize>,
        /// Minimum measured seconds per cell of the table.
        #[arg(long, default_value_t = 0.5)]
        min_seconds: f64,
        /// Episodes in the lockstep-wave measurement (0 = skip it).
        #[arg(long, default_value_t = 245)]
        wave: usize,
        /// Episodes of the built-in baseline (shortened to --breakdown-steps) run in
        /// lockstep to split a wave's latency into upload, device, readback and CPU tree
        /// work (0 = skip it).
        #[arg(long, default_value_t = 16)]
        breakdown_episodes: usize,
        #[arg(long, default_value_t = 20)]
        breakdown_steps: u32,
    },
    /// List the Vulkan adapters wgpu sees, whether each has f64 shaders, and which one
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
    Fit {
        /// Survey data to fit (instead of an oracle grid).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Format of --data (auto: detected from its content and extension).
        #[arg(long, value_enum, default_value = "auto")]
        format: gpomcp::config::DataFormat,
        /// Rasters: a no-data value besides NaN (overrides the file's own).
        #[arg(long, allow_hyphen_values = true)]
        nodata: Option<f64>,
        /// .npz: the array to fit.
        #[arg(long)]
        npz_array: Option<String>,
        /// Fit a time-varying field: --data is a 3-D array (t, y, x) of frames this far
        /// apart in time; the samples are (x, y, t) (use --per-dimension).
        #[arg(long)]
        frame_interval: Option<f64>,
        /// Value column of a CSV file (x, y, z are the coordinate columns).
        #[arg(long, default_value = "value")]
        value_column: String,
        /// EcoMapper: keep mission steps A,B (inclusive).
        #[arg(long, value_delimiter = ',')]
        mission_steps: Option<Vec<f64>>,
        /// Rasters: metres between cells.
        #[arg(long, default_value_t = 1.0)]
        raster_cell_size: f64,
        /// Environment whose oracle grid to fit (the reference procedure: a 10 × 10 × 10
        /// grid of the function over its workspace).
        #[arg(long, default_value = "dynamic")]
        env: String,
        /// Points per axis of the oracle grid.
        #[arg(long, default_value_t = 10)]
        points: usize,
        /// One lengthscale per dimension.
        #[arg(long)]
        per_dimension: bool,
        /// Fit on at most this many points (an evenly strided subsample above it; the
        /// cost is O(n³) per step).
        #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(2..=50_000))]
        max_points: u64,
    },
}

fn parse_seeds(s: &str) -> Result<Vec<u64>> {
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

fn progress(total: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} steps ({per_sec}, eta {eta})",
        )
        .expect("the template is valid"),
    );
    pb
}

// The lead's runner refactor (issue 9) gathers these into one struct.
#[allow(clippy::too_many_arguments)]
fn run(
    config: Option<PathBuf>,
    seed: Option<u64>,
    seeds: Option<String>,
    out: Option<PathBuf>,
    threads: usize,
    backend: Option<BackendKind>,
    gpu_precision: Option<GpuPrecisionArg>,
    existing: gpomcp::experiment::outdir::Existing,
) -> Result<()> {
    gpomcp::limits::threads(threads)?;
    let (mut cfg, stem) = match &config {
        Some(p) => (
            Config::from_path(p)?,
            p.file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("run")
                .to_string(),
        ),
        None => (
            Config::from_toml(
                DEFAULT_CONFIG,
                Path::new("<built-in dynamic-baseline.toml>"),
            )?,
            "dynamic-baseline".to_string(),
        ),
    };
    let seed_list = match &seeds {
        Some(s) => parse_seeds(s)?,
        None => vec![seed.unwrap_or(cfg.seed)],
    };
    let out = out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from(format!("runs/{stem}-{secs}"))
    });
    if let Some(p) = gpu_precision {
        cfg.gpu_precision = p.into();
    }
    let multi = seeds.is_some();
    // One writer per directory, and never into an earlier run's results unless told how.
    let _lock = gpomcp::experiment::outdir::lock(&out)?;
    let kept =
        gpomcp::experiment::outdir::prepare_run(&out, existing, &cfg.to_toml(), &seed_list, multi)?;
    if !kept.is_empty() {
        eprintln!(
            "{}: {} finished seed(s) kept, {} to run",
            out.display(),
            kept.len(),
            seed_list.len() - kept.len()
        );
    }
    let seed_list: Vec<u64> = seed_list
        .into_iter()
        .filter(|s| !kept.iter().any(|k| k.seed == *s))
        .collect();
    let kind = backend.unwrap_or(cfg.backend);
    let made = make_backend(
        kind,
        threads,
        cfg.episode.steps,
        cfg.search_settings().horizon,
        cfg.gpu_precision,
        &gpomcp::rollout::select::Workload::of(&cfg, seed_list.len()),
    )?;
    let steps_per_episode = (cfg.episode.steps - 1) as u64;
    let pb = progress(steps_per_episode * seed_list.len() as u64);
    let dir_of = |seed: u64| {
        if multi {
            out.join(format!("seed-{seed}"))
        } else {
            out.clone()
        }
    };
    // Each episode's files are written the moment it ends, so a later failure cannot take
    // finished results with it.
    let write_error = std::sync::Mutex::new(None);
    let save = |r: &EpisodeResult| {
        if let Err(e) = write_episode(&dir_of(r.summary.seed), r) {
            write_error
                .lock()
                .expect("no writer panicked")
                .get_or_insert(e);
        }
    };
    let done = if made.kind == BackendKind::Cpu {
        // On the CPU, whole episodes are the right grain of parallelism: one single-thread
        // backend per episode, episodes spread over the pool. Each episode's numbers are
        // those of the lockstep run (tests/lockstep.rs checks it).
        drop(made.backend);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .context("cannot start the thread pool")?;
        eprintln!(
            "{}; {} episode(s), in parallel on {} thread(s)",
            made.message,
            seed_list.len(),
            pool.current_num_threads()
        );
        let results: Vec<Result<EpisodeResult, EpisodeError>> = pool.install(|| {
            seed_list
                .par_iter()
                .map(|&s| {
                    let mut be = CpuBackend::new(1);
                    let r = run_episode_with(&cfg, s, &mut be, |_| pb.inc(1))?;
                    save(&r);
                    Ok(r)
                })
                .collect()
        });
        results.into_iter().collect::<Result<Vec<_>, _>>()?
    } else {
        eprintln!("{}", made.message);
        let mut be = made.backend;
        let jobs: Vec<(&Config, u64)> = seed_list.iter().map(|&s| (&cfg, s)).collect();
        run_lockstep_with(&jobs, be.as_mut(), |_, _| pb.inc(1), |_, r| save(r))?
    };
    pb.finish_and_clear();
    if let Some(e) = write_error.into_inner().expect("no writer panicked") {
        return Err(e.into());
    }
    for r in &done {
        let s = &r.summary;
        println!(
            "seed {:>3}: accumulated reward {:.4}, {} steps, {} rollouts, {:.2} s, map RMSE {}",
            s.seed,
            s.accumulated_reward,
            s.steps,
            s.total_rollouts,
            s.wall_seconds,
            s.map_rmse.map_or("—".into(), |m| format!("{m:.4}"))
        );
    }
    if multi {
        let mut summaries: Vec<_> = kept;
        summaries.extend(done.iter().map(|r| r.summary.clone()));
        summaries.sort_by_key(|s| s.seed);
        let agg = Aggregate::of(&summaries);
        write_atomic(
            &out.join("summary.json"),
            &serde_json::to_vec_pretty(&agg).expect("aggregates serialise"),
        )?;
        println!(
            "{} runs: accumulated reward {:.4} ± {:.4} (std), mean rollouts {:.0}",
            agg.runs,
            agg.mean_accumulated_reward,
            agg.std_accumulated_reward,
            agg.mean_total_rollouts
        );
    }
    println!("results in {}", out.display());
    Ok(())
}

fn serve(config: Option<PathBuf>, seed: Option<u64>) -> Result<()> {
    let cfg = match &config {
        Some(p) => Config::from_path(p)?,
        None => Config::from_toml(
            DEFAULT_CONFIG,
            Path::new("<built-in dynamic-baseline.toml>"),
        )?,
    };
    let mut planner = gpomcp::online::Planner::new(&cfg, seed.unwrap_or(cfg.seed))?;
    let stdin = std::io::stdin();
    gpomcp::serve::serve(&mut planner, stdin.lock(), std::io::stdout().lock())
        .context("serve: stdin/stdout")
}

fn grid_search(config: &Path, run: SweepArgs, sweep_file: bool) -> Result<()> {
    let SweepArgs {
        out,
        resume,
        shard,
        backend,
        threads,
    } = run;
    // A grid search is a sweep over the allocation's alpha and beta.
    let search = if sweep_file {
        gpomcp::experiment::sweep::Sweep::from_path(config)?
    } else {
        GridSearch::from_path(config)?.sweep()
    };
    let shard = match shard {
        Some(s) => Shard::parse(&s).map_err(anyhow::Error::msg)?,
        None => Shard::ALL,
    };
    let stem = config
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("grid-search");
    let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/{stem}")));
    let total = search
        .jobs()
        .iter()
        .filter(|j| shard.contains(j.index))
        .count();
    let pb = if std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(total as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} episodes ({per_sec}, eta {eta})",
            )
            .expect("the template is valid"),
        );
        pb
    } else {
        ProgressBar::hidden()
    };
    let kind = backend.unwrap_or(search.base.backend);
    let outcome = run_sweep(&search, shard, &out, resume, kind, threads, || pb.inc(1))?;
    pb.finish_and_clear();
    eprintln!("{}", outcome.backend);
    let table = top_table(&outcome.episodes, 5);
    write_atomic(&out.join("top.md"), table.as_bytes())?;
    println!(
        "{} episodes in {} ({} run now, shard {shard})",
        outcome.episodes.len(),
        out.join("results.jsonl").display(),
        outcome.ran
    );
    print!("{table}");
    Ok(())
}

fn merge(out: &Path, inputs: &[PathBuf], partial: bool) -> Result<()> {
    if inputs.is_empty() {
        bail!("merge: give the shards' directories or results.jsonl files");
    }
    let files: Vec<PathBuf> = inputs
        .iter()
        .map(|p| {
            if p.is_dir() {
                p.join("results.jsonl")
            } else {
                p.clone()
            }
        })
        .collect();
    let _lock = gpomcp::experiment::outdir::lock(out)?;
    let episodes = gpomcp::experiment::results::merge(&files, &out.join("results.jsonl"), partial)?;
    let table = top_table(&episodes, 5);
    write_atomic(&out.join("top.md"), table.as_bytes())?;
    println!(
        "{} episodes merged into {}",
        episodes.len(),
        out.join("results.jsonl").display()
    );
    print!("{table}");
    Ok(())
}

fn curves(
    alpha: f64,
    beta: f64,
    mode: &str,
    steps: u32,
    total: u32,
    actions: usize,
    plot: Option<PathBuf>,
) -> Result<()> {
    use gpomcp::planner::allocation::{AllocationMode, RolloutAllocation};
    if !(alpha.is_finite() && alpha > 0.0 && beta.is_finite() && beta > 0.0) {
        bail!("--alpha and --beta must be finite and > 0 (got {alpha}, {beta})");
    }
    if steps < 2 {
        bail!("--steps must be >= 2, got {steps}");
    }
    let mode = match mode {
        "carry_over" => AllocationMode::CarryOver,
        "slice" => AllocationMode::Slice,
        other => bail!("--mode {other:?}: expected carry_over or slice"),
    };
    let alloc = RolloutAllocation::Beta { alpha, beta, mode };
    println!("step,allocated,cumulative");
    let mut used = 0u64;
    let mut per = Vec::new();
    let mut cum = Vec::new();
    for u in 0..steps - 1 {
        let n = alloc.allocate(u, steps, total, used, actions);
        used += n as u64;
        println!("{u},{n},{used}");
        per.push(n as f64);
        cum.push(used as f64);
    }
    eprintln!(
        "{} planning calls, {used} rollouts in all (budget {total})",
        steps - 1
    );
    if let Some(p) = plot {
        gpomcp::plot::band(
            &p,
            &format!("beta({alpha}, {beta}) allocation, {mode:?}: cumulative rollouts"),
            "rollouts used",
            &[("cumulative".to_string(), vec![cum])],
        )?;
        println!("plot in {}", p.display());
    }
    Ok(())
}

/// Reads one column of a CSV file as numbers.
fn csv_column(path: &Path, column: &str) -> Result<Vec<f64>> {
    let mut rdr =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let idx = rdr
        .headers()?
        .iter()
        .position(|h| h == column)
        .with_context(|| format!("{}: no column {column:?}", path.display()))?;
    let mut out = Vec::new();
    for (line, rec) in rdr.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: line {}", path.display(), line + 2))?;
        out.push(rec[idx].parse().with_context(|| {
            format!(
                "{}: line {}: column {column:?} is not a number",
                path.display(),
                line + 2
            )
        })?);
    }
    Ok(out)
}

fn plot_dir(dir: &Path, png: bool) -> Result<()> {
    let mut made = Vec::new();
    let results = dir.join("results.jsonl");
    if results.exists() {
        let loaded = gpomcp::experiment::results::load(&results)?;
        // A sweep's figures need no base config (whose field data, for a lake, lies
        // relative to the sweep file, not to the results).
        if loaded.episodes.iter().any(|e| e.params.is_some()) {
            made.extend(plot_sweep(dir, &loaded.episodes)?);
            return finish_plots(made, png);
        }
        let base_text = loaded
            .header
            .config
            .split_once("# base\n")
            .map(|(_, b)| b.to_string())
            .context("the results header holds no base configuration")?;
        let base = Config::from_toml(&base_text, &results)?;
        let steps = base.episode.steps;
        let total = base.episode.total_rollouts;
        let mut curves: Vec<(f64, f64)> = Vec::new();
        for e in &loaded.episodes {
            let curve = (e.alpha.unwrap_or(f64::NAN), e.beta.unwrap_or(f64::NAN));
            if !curves.contains(&curve) {
                curves.push(curve);
            }
        }
        let p = dir.join("fig2a-curves.svg");
        gpomcp::plot::allocation_curves(&p, &curves, steps, total, 5)?;
        made.push(p);
        let ranked = gpomcp::experiment::grid::rank_curves(&loaded.episodes);
        let p = dir.join("fig2b-grid.svg");
        gpomcp::plot::grid_results(&p, &ranked, 3, steps, total, 5)?;
        made.push(p);
    }
    // Experiment directories: one subdirectory per config with seed-N/steps.csv.
    let mut methods: Vec<(String, PathBuf)> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.join("seed-0").join("steps.csv").exists())
        .map(|p| {
            (
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned(),
                p,
            )
        })
        .collect();
    methods.sort();
    if !methods.is_empty() {
        let mut reward = Vec::new();
        let mut rollouts = Vec::new();
        for (name, p) in &methods {
            let mut rs = Vec::new();
            let mut ro = Vec::new();
            let mut seeds: Vec<PathBuf> = std::fs::read_dir(p)?
                .filter_map(|e| e.ok())
                .map(|e| e.path().join("steps.csv"))
                .filter(|p| p.exists())
                .collect();
            seeds.sort();
            for s in seeds {
                rs.push(csv_column(&s, "accumulated_reward")?);
                ro.push(csv_column(&s, "total_simulations")?);
            }
            reward.push((name.clone(), rs));
            rollouts.push((name.clone(), ro));
        }
        let p = dir.join("reward.svg");
        gpomcp::plot::band(
            &p,
            "Accumulated reward (mean ± std over seeds)",
            "accumulated reward",
            &reward,
        )?;
        made.push(p);
        let p = dir.join("rollouts.svg");
        gpomcp::plot::band(
            &p,
            "Rollouts used (mean ± std over seeds)",
            "rollouts",
            &rollouts,
        )?;
        made.push(p);
        // Trajectories of seed 0 over the field's maximum over time (the bump's track):
        // drawn for the dynamic function only, whose field is known without its data.
        let summary =
            std::fs::read_to_string(methods[0].1.join("seed-0/summary.json")).unwrap_or_default();
        let dynamic = summary.contains("\"environment\": \"dynamic\"");
        if dynamic {
            let env = gpomcp::env::dynamic::DynamicFunction::new();
            let g = gpomcp::env::Environment::grid(&env).clone();
            let field: Vec<Vec<f64>> = (0..g.dims[1])
                .map(|iy| {
                    (0..g.dims[0])
                        .map(|ix| {
                            (0..g.dims[2])
                                .map(|it| {
                                    gpomcp::env::Environment::truth(&env, g.cell([ix, iy, it]))
                                })
                                .fold(0.0, f64::max)
                        })
                        .collect()
                })
                .collect();
            let mut panels = Vec::new();
            for (name, p) in &methods {
                let xs = csv_column(&p.join("seed-0/steps.csv"), "ix")?;
                let ys = csv_column(&p.join("seed-0/steps.csv"), "iy")?;
                panels.push((
                    format!("{name}, seed 0"),
                    xs.iter()
                        .zip(&ys)
                        .map(|(&x, &y)| (x as u32, y as u32))
                        .collect(),
                ));
            }
            let p = dir.join("trajectories.svg");
            gpomcp::plot::trajectories(&p, &field, &panels)?;
            made.push(p);
        }
    }
    if made.is_empty() {
        bail!(
            "{}: neither a grid search (results.jsonl) nor an experiment (CONFIG/seed-0/steps.csv)",
            dir.display()
        );
    }
    finish_plots(made, png)
}

/// A per-episode figure of a results line.
type Metric = fn(&gpomcp::experiment::results::EpisodeLine) -> Option<f64>;

/// A sweep's figures: the final accumulated reward and the map RMSE against each swept
/// key with a numeric value (mean ± std over seeds and the other keys' values).
fn plot_sweep(
    dir: &Path,
    episodes: &[gpomcp::experiment::results::EpisodeLine],
) -> Result<Vec<PathBuf>> {
    use gpomcp::experiment::sweep::marginal;
    let keys: Vec<String> = episodes
        .iter()
        .find_map(|e| e.params.as_ref())
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    let mut made = Vec::new();
    for key in &keys {
        let slug: String = key
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        let metrics: [(&str, &str, Metric); 2] = [
            ("reward", "accumulated reward", |e| {
                Some(e.accumulated_reward)
            }),
            ("map-rmse", "map RMSE", |e| e.map_rmse),
        ];
        for (name, desc, metric) in metrics {
            let points = marginal(episodes, key, metric);
            if points.len() < 2 {
                continue; // non-numeric values, or nothing to draw a line through
            }
            let p = dir.join(format!("sweep-{slug}-{name}.svg"));
            gpomcp::plot::metric_vs_key(&p, key, desc, &points)?;
            made.push(p);
        }
    }
    if made.is_empty() {
        bail!(
            "{}: a sweep with no numeric key to plot against",
            dir.display()
        );
    }
    Ok(made)
}

fn finish_plots(made: Vec<PathBuf>, png: bool) -> Result<()> {
    for p in &made {
        println!("{}", p.display());
        if png {
            let out = p.with_extension("png");
            let status = std::process::Command::new("rsvg-convert")
                .arg("-o")
                .arg(&out)
                .arg(p)
                .status()
                .context("--png needs rsvg-convert (apt-get install librsvg2-bin)")?;
            if !status.success() {
                bail!("rsvg-convert failed on {}", p.display());
            }
            println!("{}", out.display());
        }
    }
    Ok(())
}

fn bench(
    backends: &[String],
    batches: &[usize],
    ns: &[usize],
    min_seconds: f64,
    wave: usize,
    (breakdown_episodes, breakdown_steps): (usize, u32),
) -> Result<()> {
    let max_n = ns.iter().copied().max().unwrap_or(200).max(100) as u32;
    println!("| backend | n | batch | s / batch | steps / s | first batch (s) |");
    println!("|---|---|---|---|---|---|");
    let mut waves = Vec::new();
    let mut breakdowns = Vec::new();
    // The benchmark beliefs' shape (well conditioned, so no f32 warning applies).
    let work = gpomcp::rollout::select::Workload {
        episodes: 1,
        simulations_per_episode: 1,
        planning_calls: 1,
        simulations_per_wave: 1,
        rollouts_per_leaf: 1,
        noise_ratio: 0.1,
    };
    for name in backends {
        let made = match name.as_str() {
            "cpu1" => make_backend(BackendKind::Cpu, 1, max_n, 24, Default::default(), &work)?,
            "cpu" => make_backend(BackendKind::Cpu, 0, max_n, 24, Default::default(), &work)?,
            "gpu" => make_backend(BackendKind::Gpu, 0, max_n, 24, Default::default(), &work)?,
            "gpu-f32" => make_backend(BackendKind::Gpu, 0, max_n, 24, PrecisionChoice::F32, &work)?,
            "gpu-f64" => make_backend(BackendKind::Gpu, 0, max_n, 24, PrecisionChoice::F64, &work)?,
            other => bail!(
                "--backends: unknown backend {other:?} (known: cpu1, cpu, gpu, gpu-f32, gpu-f64)"
            ),
        };
        let label = made.message.trim_start_matches("backend: ").to_string();
        let mut be = made.backend;
        for &n in ns {
            for &batch in batches {
                let t = gpomcp::bench::measure(be.as_mut(), batch, n, min_seconds)?;
                println!(
                    "| {label} | {n} | {batch} | {:.3e} | {:.3e} | {:.3e} |",
                    t.seconds_per_batch, t.steps_per_second, t.first_batch_seconds
                );
            }
        }
        if wave > 0 {
            waves.push((
                label.clone(),
                gpomcp::bench::lockstep_wave(be.as_mut(), wave, 100)?,
            ));
        }
        // Only a backend that times its waves (the GPU) has a breakdown to show.
        if breakdown_episodes > 0 && be.wave_timings().is_some() {
            let mut cfg = Config::from_toml(DEFAULT_CONFIG, Path::new("<built-in>"))?;
            cfg.episode.steps = breakdown_steps.max(2);
            cfg.episode.total_rollouts = 150 * cfg.episode.steps;
            breakdowns.push((
                label,
                gpomcp::bench::wave_breakdown(be.as_mut(), &cfg, breakdown_episodes)?,
            ));
        }
    }
    if !waves.is_empty() {
        println!();
        println!("| backend | one lockstep wave of {wave} episodes (n = 100), s |");
        println!("|---|---|");
        for (label, s) in waves {
            println!("| {label} | {s:.3e} |");
        }
    }
    if !breakdowns.is_empty() {
        println!();
        println!(
            "| backend | lockstep episodes × steps | waves | total s | upload µs/wave | device µs/wave | readback µs/wave | CPU tree µs/wave |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (label, b) in breakdowns {
            println!(
                "| {label} | {} × {breakdown_steps} | {} | {:.2} | {:.0} | {:.0} | {:.0} | {:.0} |",
                b.episodes,
                b.waves,
                b.total_seconds,
                b.upload * 1e6,
                b.dispatch * 1e6,
                b.readback * 1e6,
                b.tree * 1e6
            );
        }
    }
    Ok(())
}

fn print_gp(header: &str, r: &gpomcp::gp::fit::FitResult, per_dimension: bool) {
    let h = r.hyperparams;
    println!("{header}");
    println!(
        "# log marginal likelihood {:.4} on {} points",
        r.log_marginal_likelihood, r.points_used
    );
    println!("[gp]");
    println!("mean = {:.6e}", h.mean);
    println!("outputscale = {:.6e}", h.outputscale);
    if per_dimension {
        println!(
            "lengthscales = [{:.6e}, {:.6e}, {:.6e}]",
            h.lengthscales[0], h.lengthscales[1], h.lengthscales[2]
        );
    } else {
        println!("lengthscale = {:.6e}", h.lengthscales[0]);
    }
    println!("noise = {:.6e}", h.noise);
}

// One argument per `gpomcp fit` flag: a struct would only repeat the clap definition.
#[allow(clippy::too_many_arguments)]
fn fit_data(
    data: &Path,
    format: gpomcp::config::DataFormat,
    value_column: &str,
    mission_steps: Option<Vec<f64>>,
    raster_cell_size: f64,
    per_dimension: bool,
    max_points: usize,
    nodata: Option<f64>,
    npz_array: Option<String>,
    frame_interval: Option<f64>,
) -> Result<()> {
    if !(raster_cell_size.is_finite() && raster_cell_size > 0.0) {
        bail!("--raster-cell-size must be finite and > 0, got {raster_cell_size}");
    }
    let columns = gpomcp::env::loaders::CsvColumns {
        value: value_column.to_string(),
        ..Default::default()
    };
    let steps = match mission_steps.as_deref() {
        None => None,
        Some([a, b]) if a <= b => Some([*a, *b]),
        Some(v) => bail!("--mission-steps: expected A,B with A <= B, got {v:?}"),
    };
    if let Some(v) = nodata.filter(|v| !v.is_finite()) {
        bail!("--nodata must be finite (NaN is always no data), got {v}");
    }
    let load = gpomcp::config::LoadOptions {
        columns,
        mission_steps: steps,
        raster: gpomcp::env::loaders::RasterOptions {
            cell: raster_cell_size,
            nodata,
            npz_array,
        },
        variable: None,
    };
    let (s, detected) = match frame_interval {
        None => gpomcp::config::load_samples_with(data, format, &load)?,
        Some(dt) => {
            if !(dt.is_finite() && dt > 0.0) {
                bail!("--frame-interval must be finite and > 0, got {dt}");
            }
            let f = match format.file_format() {
                Some(f) => f,
                None => gpomcp::env::loaders::detect_format(data)?,
            };
            let frames = gpomcp::env::loaders::load_frames(data, f, &load.raster, dt)?;
            (frames.samples(), f)
        }
    };
    if format == gpomcp::config::DataFormat::Auto {
        eprintln!("{}: detected format {detected}", data.display());
    }
    let opts = FitOptions {
        per_dimension,
        max_points,
        ..FitOptions::default()
    };
    let r = fit(&s.points, &s.values, opts)?;
    print_gp(
        &format!(
            "# maximum marginal likelihood on {} ({} samples{}): `gpomcp fit --data ...`",
            data.display(),
            s.len(),
            if s.len() > opts.max_points {
                format!(", an evenly strided {} of them", opts.max_points)
            } else {
                String::new()
            }
        ),
        &r,
        per_dimension,
    );
    Ok(())
}

fn fit_oracle(env: &str, points: usize, per_dimension: bool, max_points: usize) -> Result<()> {
    if env != "dynamic" {
        bail!("--env {env:?}: unknown environment (known: dynamic)");
    }
    if points < 2 {
        bail!("--points {points}: need at least 2 points per axis");
    }
    let axis: Vec<f64> = (0..points)
        .map(|i| 30.0 * i as f64 / (points - 1) as f64)
        .collect();
    let mut x = Vec::new();
    let mut y = Vec::new();
    for &t in &axis {
        for &py in &axis {
            for &px in &axis {
                x.push([px, py, t]);
                y.push(DynamicFunction::value(px, py, t));
            }
        }
    }
    let opts = FitOptions {
        per_dimension,
        max_points,
        ..FitOptions::default()
    };
    let r = fit(&x, &y, opts)?;
    print_gp(
        &format!(
            "# maximum marginal likelihood on a {points}^3 oracle grid of the dynamic function over [0,30]^3\n# (`gpomcp fit --env dynamic --points {points}`)"
        ),
        &r,
        per_dimension,
    );
    Ok(())
}

/// How `sweep` and `grid-search` run their jobs (flags shared by both).
#[derive(clap::Args)]
struct SweepArgs {
    /// Output directory (default: runs/<config name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue an interrupted run in --out, skipping finished episodes.
    #[arg(long)]
    resume: bool,
    /// Run only part I of N of the jobs (0-based), e.g. 0/4.
    #[arg(long)]
    shard: Option<String>,
    #[arg(long, value_enum)]
    backend: Option<BackendKind>,
    /// CPU threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// `--gpu-precision` (the CLI's mirror of the config's `gpu_precision`, so the library
/// carries no clap types).
#[derive(Clone, Copy, clap::ValueEnum)]
enum GpuPrecisionArg {
    Auto,
    F64,
    F32,
}

impl From<GpuPrecisionArg> for PrecisionChoice {
    fn from(p: GpuPrecisionArg) -> Self {
        match p {
            GpuPrecisionArg::Auto => PrecisionChoice::Auto,
            GpuPrecisionArg::F64 => PrecisionChoice::F64,
            GpuPrecisionArg::F32 => PrecisionChoice::F32,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Run {
            config,
            seed,
            seeds,
            out,
            threads,
            backend,
            gpu_precision,
            resume,
            force,
        } => run(
            config,
            seed,
            seeds,
            out,
            threads,
            backend,
            gpu_precision,
            gpomcp::experiment::outdir::Existing::from_flags(resume, force),
        ),
        Command::GridSearch { config, run } => grid_search(&config, run, false),
        Command::Sweep { config, run } => grid_search(&config, run, true),
        Command::Merge {
            out,
            partial,
            inputs,
        } => merge(&out, &inputs, partial),
        Command::Experiment {
            suite,
            env,
            configs,
            seeds,
            out,
            threads,
        } => {
            let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/experiment-{suite}")));
            parse_seeds(&seeds).and_then(|seeds| {
                gpomcp::limits::threads(threads)?;
                let outcomes = gpomcp::experiment::suite::run_suite(
                    &suite, &env, &configs, &seeds, threads, &out,
                )?;
                print!(
                    "{}",
                    gpomcp::experiment::suite::table(&suite, &seeds, &outcomes)
                );
                println!("results in {}", out.display());
                Ok(())
            })
        }
        Command::Curves {
            alpha,
            beta,
            mode,
            steps,
            total,
            actions,
            plot,
        } => curves(alpha, beta, &mode, steps, total, actions, plot),
        Command::Plot { dir, png } => plot_dir(&dir, png),
        Command::Bench {
            backends,
            batches,
            n,
            min_seconds,
            wave,
            breakdown_episodes,
            breakdown_steps,
        } => bench(
            &backends,
            &batches,
            &n,
            min_seconds,
            wave,
            (breakdown_episodes, breakdown_steps),
        ),
        Command::Adapters => {
            let all = gpomcp::rollout::gpu::device::list_adapters();
            if all.is_empty() {
                println!("no Vulkan adapter (install a driver, e.g. apt-get install mesa-vulkan-drivers libvulkan1)");
            }
            for a in &all {
                println!(
                    "{}{} ({}, {}; driver {}) SHADER_F64: {}",
                    if a.chosen { "chosen: " } else { "adapter: " },
                    a.name,
                    a.device_type,
                    if a.hardware { "hardware" } else { "software" },
                    a.driver.trim(),
                    if a.f64 { "yes" } else { "no" }
                );
            }
            Ok(())
        }
        Command::Serve { config, seed, .. } => serve(config, seed),
        Command::SynthLake { out, seed, variant } => write_atomic(
            &out,
            gpomcp::env::synth::survey_log(variant, seed).as_bytes(),
        )
        .map_err(anyhow::Error::from)
        .map(|()| {
            println!(
                "synthetic survey (variant {variant}, seed {seed}) in {}",
                out.display()
            )
        }),
        Command::Fit {
            data: Some(data),
            format,
            value_column,
            mission_steps,
            raster_cell_size,
            per_dimension,
            max_points,
            nodata,
            npz_array,
            frame_interval,
            ..
        } => fit_data(
            &data,
            format,
            &value_column,
            mission_steps,
            raster_cell_size,
            per_dimension,
            max_points as usize,
            nodata,
            npz_array,
            frame_interval,
        ),
        Command::Fit {
            env,
            points,
            per_dimension,
            max_points,
            ..
        } => fit_oracle(&env, points, per_dimension, max_points as usize),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
