//! `gpomcp fit` (GP hyperparameters of survey data or of an oracle grid, printed as a
//! `[gp]` block) and `gpomcp synth-lake` (a synthetic survey log to fit or plan on).

use std::path::Path;

use anyhow::{bail, Context, Result};
use gpomcp::config::DataFormat;
use gpomcp::gp::fit::{fit, FitOptions, FitResult};

use super::args::FitArgs;

pub fn fit_command(args: FitArgs) -> Result<()> {
    match &args.data {
        Some(data) => fit_data(data, &args),
        None => fit_oracle(
            &args.env,
            args.points,
            args.per_dimension,
            args.max_points as usize,
        ),
    }
}

fn print_gp(header: &str, r: &FitResult, per_dimension: bool) {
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

fn fit_data(data: &Path, args: &FitArgs) -> Result<()> {
    let columns = gpomcp::env::loaders::CsvColumns {
        value: args.value_column.clone(),
        ..Default::default()
    };
    // Flag parsing: two numbers in order. Their meaning is the loaders' to check.
    let steps = match args.mission_steps.as_deref() {
        None => None,
        Some([a, b]) if a <= b => Some([*a, *b]),
        Some(v) => bail!("--mission-steps: expected A,B with A <= B, got {v:?}"),
    };
    let load = gpomcp::env::loaders::LoadOptions {
        columns,
        mission_steps: steps,
        raster: gpomcp::env::loaders::RasterOptions {
            cell: args.raster_cell_size,
            nodata: args.nodata,
            npz_array: args.npz_array.clone(),
        },
        variable: args.variable.clone(),
        frame_interval: args.frame_interval,
    };
    // The loaders' one check of these options (the config's too), keys spelled as flags.
    if let Err(e) = load.validate() {
        bail!("--{} {}", e.key.replace('_', "-"), e.message);
    }
    let format = args.format;
    let (s, detected) = gpomcp::env::loaders::load_fit_samples(data, format, &load)?;
    if format == DataFormat::Auto {
        eprintln!("{}: detected format {detected}", data.display());
    }
    let opts = FitOptions {
        per_dimension: args.per_dimension,
        max_points: args.max_points as usize,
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
        args.per_dimension,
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

pub fn synth_lake(out: &Path, seed: u64, variant: u32) -> Result<()> {
    gpomcp::episode_files::write_atomic(
        out,
        gpomcp::env::synth::survey_log(variant, seed).as_bytes(),
    )?;
    println!(
        "synthetic survey (variant {variant}, seed {seed}) in {}",
        out.display()
    );
    Ok(())
}
