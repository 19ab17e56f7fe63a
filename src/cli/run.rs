//! `gpomcp run` (a config over one seed or several, with a progress bar and a line per
//! seed) and `gpomcp serve` (live planning over stdin/stdout).

use std::path::PathBuf;

use anyhow::{Context, Result};
use gpomcp::episode::EpisodeSummary;
use gpomcp::experiment::outdir::{self, Existing};
use gpomcp::experiment::seeds::{run_seeds, to_run, Layout, SeedEvent};
use gpomcp::runner::{Execution, Overrides};

use super::args::RunArgs;
use super::print::progress;
use super::{default_config, load_config, parse_seeds};

pub fn run(args: RunArgs) -> Result<()> {
    let RunArgs {
        config,
        seed,
        seeds,
        out,
        threads,
        backend,
        gpu_precision,
        resume,
        force,
    } = args;
    gpomcp::limits::threads(threads)?;
    let (mut cfg, stem) = match &config {
        Some(p) => (load_config(p)?, p.file_stem().and_then(|s| s.to_str())),
        None => (default_config()?, Some("dynamic-baseline")),
    };
    let seed_list = match &seeds {
        Some(s) => parse_seeds(s)?,
        None => vec![seed.unwrap_or(cfg.seed)],
    };
    let out = out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from(format!("runs/{}-{secs}", stem.unwrap_or("run")))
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
    let _lock = outdir::lock(&out)?;
    let existing = Existing::from_flags(resume, force);
    let kept = outdir::prepare_run(&out, existing, &cfg.to_toml(), &seed_list, multi)?;
    if !kept.is_empty() {
        eprintln!(
            "{}: {} finished seed(s) kept, {} to run",
            out.display(),
            kept.len(),
            seed_list.len() - kept.len()
        );
    }
    let steps_per_episode = (cfg.episode.steps - 1) as u64;
    let pb = progress(
        steps_per_episode * to_run(&seed_list, &kept).len() as u64,
        "steps",
    );
    let layout = if multi {
        Layout::PerSeed(&out)
    } else {
        Layout::Single(&out)
    };
    let ran = run_seeds(
        &scenario,
        &seed_list,
        kept,
        exec,
        layout,
        |event| match event {
            SeedEvent::Step { .. } => pb.inc(1),
            SeedEvent::Ran { backend, episodes } => {
                pb.finish_and_clear();
                eprintln!("{backend}; {episodes} episode(s)");
            }
            SeedEvent::Written { results } => results.iter().for_each(|r| say_seed(&r.summary)),
        },
    )?;
    if multi {
        let agg = &ran.aggregate;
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

/// One seed's line.
fn say_seed(s: &EpisodeSummary) {
    println!(
        "seed {:>3}: accumulated reward {:.4}, {} steps, {} simulations, {:.2} s, map RMSE {}",
        s.seed,
        s.accumulated_reward,
        s.steps,
        s.total_simulations,
        s.wall_seconds,
        s.map_rmse.map_or("—".into(), |m| format!("{m:.4}"))
    );
}

pub fn serve(config: Option<PathBuf>, seed: Option<u64>) -> Result<()> {
    let cfg = match &config {
        Some(p) => load_config(p)?,
        None => default_config()?,
    };
    let mut planner = gpomcp::live::planner::Planner::new(&cfg, seed.unwrap_or(cfg.seed))?;
    let stdin = std::io::stdin();
    gpomcp::live::serve::serve(&mut planner, stdin.lock(), std::io::stdout().lock())
        .context("serve: stdin/stdout")
}
