//! `gpomcp sweep` and `gpomcp grid-search` (a progress bar over the episodes, the top
//! combinations), and `gpomcp merge` of their shards.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use gpomcp::episode_files::write_atomic;
use gpomcp::experiment::grid::{top_table, GridSearch, Shard};
use gpomcp::experiment::metric::Metric;
use gpomcp::experiment::run::run_sweep;
use gpomcp::runner::{Execution, Overrides};

use super::args::SweepArgs;
use super::print::{progress, say_detected};

/// `grid-search` (`sweep_file` false: a `[grid_search]` file) or `sweep` (a sweep file).
pub fn grid_search(config: &Path, run: SweepArgs, sweep_file: bool) -> Result<()> {
    let SweepArgs {
        out,
        resume,
        shard,
        backend,
        threads,
        metric,
    } = run;
    let metric: Metric = metric.parse().map_err(anyhow::Error::msg)?;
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
    let table = top_table(&outcome.episodes, 5, metric);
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

pub fn merge(out: &Path, inputs: &[PathBuf], partial: bool, metric: &str) -> Result<()> {
    let metric: Metric = metric.parse().map_err(anyhow::Error::msg)?;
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
    gpomcp::experiment::merge::check_out_not_input(&files, &out.join("results.jsonl"))?;
    let _lock = gpomcp::experiment::outdir::lock(out)?;
    let merged = gpomcp::experiment::merge::merge(&files, &out.join("results.jsonl"), partial)?;
    for note in &merged.notes {
        eprintln!("{note}");
    }
    let episodes = merged.episodes;
    let table = top_table(&episodes, 5, metric);
    write_atomic(&out.join("top.md"), table.as_bytes())?;
    println!(
        "{} episodes merged into {}",
        episodes.len(),
        out.join("results.jsonl").display()
    );
    print!("{table}");
    Ok(())
}
