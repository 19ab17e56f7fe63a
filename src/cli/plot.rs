//! `gpomcp curves` (a beta allocation curve as CSV, optionally drawn) and `gpomcp plot`
//! (a results directory's figures, optionally converted to PNG).

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use gpomcp::planner::allocation::{checked_schedule, AllocationMode};

use super::args::CurvesArgs;

pub fn curves(args: CurvesArgs) -> Result<()> {
    let CurvesArgs {
        alpha,
        beta,
        mode,
        steps,
        total,
        actions,
        plot,
    } = args;
    let mode = match mode.as_str() {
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
        "{} planning calls, {used} simulations in all (budget {total})",
        steps - 1
    );
    if let Some(p) = plot {
        gpomcp::experiment::plot::band(
            &p,
            &format!("beta({alpha}, {beta}) allocation, {mode:?}: cumulative simulations"),
            "simulations used",
            &[("cumulative".to_string(), vec![cum])],
        )?;
        println!("plot in {}", p.display());
    }
    Ok(())
}

/// `plot DIR`: the figures of a grid search's or experiment's directory, each named as it
/// is made (and its PNG beside it with `--png`).
pub fn plot(dir: &Path, png: bool) -> Result<()> {
    let made: Vec<PathBuf> = gpomcp::experiment::figures::plot_dir(dir)?;
    for p in &made {
        println!("{}", p.display());
        if png {
            let out = gpomcp::experiment::png::svg_file_to_png(p)?;
            println!("{}", out.display());
        }
    }
    Ok(())
}
