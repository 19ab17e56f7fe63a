//! The `gpomcp` command line. Thin by design: this file parses, dispatches and turns the
//! outcome into an exit code; each subcommand's printing and progress is in `cli/`, and
//! everything else is in the library.

mod cli;

use std::process::ExitCode;

use clap::Parser;

use cli::args::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A bad GPOMCP_SIMD (the CPU kernels' instruction set) is refused before any work.
    if let Err(e) = gpomcp::simd::Simd::from_env() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let r = match cli.command {
        Command::Run(args) => cli::run::run(args),
        Command::GridSearch { config, run } => cli::sweep::grid_search(&config, run, false),
        Command::Sweep { config, run } => cli::sweep::grid_search(&config, run, true),
        Command::Merge {
            out,
            partial,
            metric,
            inputs,
        } => cli::sweep::merge(&out, &inputs, partial, &metric),
        Command::Experiment(args) => cli::experiment::experiment(args),
        Command::Curves(args) => cli::plot::curves(args),
        Command::Plot { dir, png } => cli::plot::plot(&dir, png),
        Command::Bench(args) => cli::bench::bench(args),
        Command::Adapters => cli::bench::adapters(),
        Command::Serve { config, seed, .. } => cli::run::serve(config, seed),
        Command::SynthLake { out, seed, variant } => cli::fit::synth_lake(&out, seed, variant),
        Command::Fit(args) => cli::fit::fit_command(args),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", cli::print::error_chain(&e));
            ExitCode::FAILURE
        }
    }
}
