//! `gpomcp experiment SUITE`: runs one of the paper's suites and prints its table.

use std::path::PathBuf;

use anyhow::Result;
use gpomcp::experiment::metric::Metric;
use gpomcp::experiment::outdir::Existing;
use gpomcp::experiment::suite::{run_suite, table, Suite, SuiteExecution, SuiteOutput};

use super::args::ExperimentArgs;
use super::parse_seeds;

pub fn experiment(args: ExperimentArgs) -> Result<()> {
    let ExperimentArgs {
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
        metric,
    } = args;
    let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/experiment-{suite}")));
    let existing = Existing::from_flags(resume, force);
    let seeds = parse_seeds(&seeds)?;
    gpomcp::limits::threads(threads)?;
    // Parsed here, after the seeds and threads as it always was, and not by clap (a
    // `ValueEnum`), whose usage error (exit code 2) would replace the library's message.
    let suite: Suite = suite.parse()?;
    let metric: Metric = metric.parse().map_err(anyhow::Error::msg)?;
    let how = SuiteExecution {
        backend: backend.map(Into::into),
        precision: gpu_precision.map(Into::into),
        threads,
    };
    let written = SuiteOutput {
        dir: &out,
        existing,
        metric,
    };
    let outcomes = run_suite(suite, &env, &configs, &seeds, how, written)?;
    let kept: usize = outcomes.iter().map(|o| o.kept).sum();
    if kept > 0 {
        eprintln!(
            "{}: {kept} finished episode(s) kept, {} run",
            out.display(),
            outcomes.len() * seeds.len() - kept
        );
    }
    print!("{}", table(suite, &seeds, &outcomes, metric));
    println!("results in {}", out.display());
    Ok(())
}
