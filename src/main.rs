//! The `gpomcp` command line. Thin by design: parsing, progress and messages live here;
//! everything else is in the library.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use gpomcp::config::Config;
use gpomcp::experiment::grid::{top_table, GridSearch, Shard};
use gpomcp::experiment::run::run_sweep;
use gpomcp::gp::fit::{fit, FitOptions};
use gpomcp::results::{write_atomic, write_episode, Aggregate};
use gpomcp::rollout::gpu::PrecisionChoice;
use gpomcp::rollout::BackendKind;
use gpomcp::runner::{run_episodes, Execution, Job, Overrides};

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
        backend: Option<BackendArg>,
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
    /// baselines (random walk, greedy and lawnmower beside the baseline and combined method),
    /// adaptive (adaptive rollout allocation beside fixed, beta curves and the combined method).
    Experiment {
        /// allocation | commitment | combined | wallclock | baselines | adaptive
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
        /// Rollout backend (overrides the configs' `backend`; the wallclock suite always
        /// runs on one CPU thread, as the paper timed it).
        #[arg(long, value_enum)]
        backend: Option<BackendArg>,
        #[arg(long, value_enum)]
        gpu_precision: Option<GpuPrecisionArg>,
        /// --out holds an earlier run of this suite: keep its finished seeds, run the rest.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// --out holds an earlier run: clear gpomcp's results from it first.
        #[arg(long)]
        force: bool,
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
        #[arg(long, default_value = "auto")]
        format: gpomcp::config::DataFormat,
        /// Rasters: a no-data value besides NaN (overrides the file's own).
        #[arg(long, allow_hyphen_values = true)]
        nodata: Option<f64>,
        /// .npz: the array to fit.
        #[arg(long)]
        npz_array: Option<String>,
        /// NetCDF: the variable to fit (default: the only data variable). A variable with a
        /// time axis is fitted on its (x, y, t) samples.
        #[arg(long)]
        variable: Option<String>,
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

/// A progress bar on a terminal (hidden otherwise) counting `unit`s.
fn progress(total: u64, unit: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}})"
        ))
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
    backend: Option<BackendArg>,
    gpu_precision: Option<GpuPrecisionArg>,
    existing: gpomcp::experiment::outdir::Existing,
) -> Result<()> {
    gpomcp::limits::threads(threads)?;
    let (mut cfg, stem) = match &config {
        Some(p) => (
            load_config(p)?,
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
        // Set on the config, not only the execution: the summary records it.
        cfg.gpu_precision = p.into();
    }
    let scenario = cfg.build()?;
    let exec = Execution::for_scenario(
        &scenario,
        Overrides {
            backend: backend.map(Into::into),
            precision: None,
            threads,
        },
    )?;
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
    let steps_per_episode = (cfg.episode.steps - 1) as u64;
    let pb = progress(steps_per_episode * seed_list.len() as u64, "steps");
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
    let jobs: Vec<Job> = seed_list
        .iter()
        .map(|&seed| Job {
            scenario: &scenario,
            seed,
        })
        .collect();
    let ran = run_episodes(
        &jobs,
        exec,
        |_, _| pb.inc(1),
        |_, r| {
            if let Err(e) = write_episode(&dir_of(r.summary.seed), r) {
                write_error
                    .lock()
                    .expect("no writer panicked")
                    .get_or_insert(e);
            }
        },
    )?;
    pb.finish_and_clear();
    eprintln!("{}; {} episode(s)", ran.backend, seed_list.len());
    if let Some(e) = write_error.into_inner().expect("no writer panicked") {
        return Err(e.into());
    }
    let done = ran.results;
    for r in &done {
        let s = &r.summary;
        println!(
            "seed {:>3}: accumulated reward {:.4}, {} steps, {} rollouts, {:.2} s, map RMSE {}",
            s.seed,
            s.accumulated_reward,
            s.steps,
            s.total_simulations,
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
            "{} runs: accumulated reward {:.4} ± {:.4} (std), mean simulations {:.0}",
            agg.runs,
            agg.mean_accumulated_reward,
            agg.std_accumulated_reward,
            agg.mean_total_simulations
        );
    }
    println!("results in {}", out.display());
    Ok(())
}

fn serve(config: Option<PathBuf>, seed: Option<u64>) -> Result<()> {
    let cfg = match &config {
        Some(p) => load_config(p)?,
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
        GridSearch::from_path(config)?.sweep()?
    };
    say_detected(&search.base);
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
    let pb = progress(total as u64, "episodes");
    let exec = Execution::resolve(
        search.base.backend,
        search.base.gpu_precision,
        Overrides {
            backend: backend.map(Into::into),
            precision: None,
            threads,
        },
    )?;
    let outcome = run_sweep(&search, shard, &out, resume, exec, || pb.inc(1))?;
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
    // Before the lock, which creates the directory and its lock file: an output that is
    // an input is refused with nothing written.
    gpomcp::experiment::results::check_out_not_input(&files, &out.join("results.jsonl"))?;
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
    use gpomcp::planner::allocation::{checked_schedule, AllocationMode};
    let mode = match mode {
        "carry_over" => AllocationMode::CarryOver,
        "slice" => AllocationMode::Slice,
        other => bail!("--mode {other:?}: expected carry_over or slice"),
    };
    // Every flag is checked against its limit before anything is allocated or printed.
    let schedule = checked_schedule(alpha, beta, mode, steps, total, actions)?;
    println!("step,allocated,cumulative");
    let mut used = 0u64;
    let mut cum = Vec::new();
    for (u, n) in schedule.into_iter().enumerate() {
        used += u64::from(n);
        println!("{u},{n},{used}");
        cum.push(used as f64);
    }
    eprintln!(
        "{} planning calls, {used} rollouts in all (budget {total})",
        steps - 1
    );
    if let Some(p) = plot {
        gpomcp::experiment::plot::band(
            &p,
            &format!("beta({alpha}, {beta}) allocation, {mode:?}: cumulative rollouts"),
            "rollouts used",
            &[("cumulative".to_string(), vec![cum])],
        )?;
        println!("plot in {}", p.display());
    }
    Ok(())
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
    // Every size is checked before the first measurement (each error names its flag).
    gpomcp::bench::check_sizes(&gpomcp::bench::BenchSizes {
        batches,
        ns,
        min_seconds,
        wave,
        breakdown_episodes,
        breakdown_steps,
    })?;
    let max_n = ns.iter().copied().max().unwrap_or(200).max(100) as u32;
    println!("| backend | n | batch | s / batch | steps / s | first batch (s) |");
    println!("|---|---|---|---|---|---|");
    let mut waves = Vec::new();
    let mut breakdowns = Vec::new();
    for name in backends {
        let made = gpomcp::bench::bench_backend(name, max_n).context("--backends")?;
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
            cfg.episode.steps = breakdown_steps;
            cfg.episode.total_simulations = 150 * cfg.episode.steps;
            breakdowns.push((
                label,
                gpomcp::bench::wave_breakdown(be.as_mut(), &cfg.build()?, breakdown_episodes)?,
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
    println!("{header}");
    println!(
        "# log marginal likelihood {:.4} on {} points",
        r.log_marginal_likelihood, r.points_used
    );
    print!(
        "{}",
        gpomcp::config::GpConfig::from_hyperparams(&r.hyperparams, per_dimension).to_toml_table()
    );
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
    variable: Option<String>,
    frame_interval: Option<f64>,
) -> Result<()> {
    let columns = gpomcp::env::loaders::CsvColumns {
        value: value_column.to_string(),
        ..Default::default()
    };
    let steps = match mission_steps.as_deref() {
        None => None,
        Some([a, b]) if a <= b => Some([*a, *b]),
        Some(v) => bail!("--mission-steps: expected A,B with A <= B, got {v:?}"),
    };
    let load = gpomcp::env::loaders::LoadOptions {
        columns,
        mission_steps: steps,
        raster: gpomcp::env::loaders::RasterOptions {
            cell: raster_cell_size,
            nodata,
            npz_array,
        },
        variable,
        frame_interval,
    };
    // The loaders' one check of these options, its keys spelled as the flags.
    if let Err(e) = load.validate() {
        bail!("--{} {}", e.key.replace('_', "-"), e.message);
    }
    let (s, detected) = gpomcp::env::loaders::load_fit_samples(data, format, &load)?;
    if format == gpomcp::config::DataFormat::Auto {
        eprintln!("{}: detected format {detected}", data.display());
    }
    let opts = FitOptions {
        per_dimension,
        max_points,
        ..FitOptions::default()
    };
    let r = fit(&s.points, &s.values, opts).with_context(|| format!("{}", data.display()))?;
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
    let Some((x, y)) = gpomcp::env::dynamic::oracle_grid(points) else {
        bail!("--points {points}: need at least 2 points per axis");
    };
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
    backend: Option<BackendArg>,
    /// CPU threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// `--backend` (the CLI's mirror of the config's `backend`, so the library carries no
/// clap types).
#[derive(Clone, Copy, clap::ValueEnum)]
enum BackendArg {
    /// A hardware GPU when a cost model says it is faster for the job, else the CPU.
    Auto,
    /// The f64 CPU backend.
    Cpu,
    /// The WGSL backend on any adapter, software ones (Mesa lavapipe) included.
    Gpu,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => BackendKind::Auto,
            BackendArg::Cpu => BackendKind::Cpu,
            BackendArg::Gpu => BackendKind::Gpu,
        }
    }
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
    // A bad GPOMCP_SIMD (the CPU kernels' instruction set) is refused before any work.
    if let Err(e) = gpomcp::simd::Simd::from_env() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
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
            backend,
            gpu_precision,
            resume,
            force,
        } => {
            let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/experiment-{suite}")));
            let existing = gpomcp::experiment::outdir::Existing::from_flags(resume, force);
            parse_seeds(&seeds).and_then(|seeds| {
                gpomcp::limits::threads(threads)?;
                let how = gpomcp::experiment::suite::SuiteExecution {
                    backend: backend.map(Into::into),
                    precision: gpu_precision.map(Into::into),
                    threads,
                };
                let outcomes = gpomcp::experiment::suite::run_suite(
                    &suite, &env, &configs, &seeds, how, &out, existing,
                )?;
                let kept: usize = outcomes.iter().map(|o| o.kept).sum();
                if kept > 0 {
                    eprintln!(
                        "{}: {kept} finished episode(s) kept, {} run",
                        out.display(),
                        outcomes.len() * seeds.len() - kept
                    );
                }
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
        Command::Plot { dir, png } => gpomcp::experiment::figures::plot_dir(&dir)
            .map_err(anyhow::Error::from)
            .and_then(|made| finish_plots(made, png)),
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
            variable,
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
            variable,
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
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// Says which format a config's data file was read as, when it was detected from the
/// file's content (the library reports it in the config; the binary prints it).
fn say_detected(cfg: &Config) {
    if let Some((file, format)) = &cfg.detected_format {
        eprintln!("{}: detected format {format}", file.display());
    }
}

/// A config file, read and validated, its detected data format said.
fn load_config(path: &Path) -> Result<Config> {
    let cfg = Config::from_path(path)?;
    say_detected(&cfg);
    Ok(cfg)
}

/// The error and its causes on one line, leaving out a cause whose text the line already
/// holds: many errors spell their source in their own message (thiserror's `{source}`,
/// `{0}` of a `#[from]`), and printing the chain as well said everything twice.
fn error_chain(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !line.contains(&c) {
            line.push_str(": ");
            line.push_str(&c);
        }
    }
    line
}
