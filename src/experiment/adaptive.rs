//! The `adaptive` suite's extras (issue 15): paired comparisons of the adaptive configs
//! against every other config of the suite (not only the first), and a figure of the
//! per-step allocation each config chose.

use std::path::Path;

use super::metric::Metric;
use super::outcome::{paired, ConfigOutcome, SuiteError};
use super::plot::PlotError;
use super::seeds::seed_dir;

/// Steps of the moving average in the per-step allocation figure: a single call's
/// simulations jump with its stopping rule, so the raw series hides the trend.
pub const SMOOTHING: usize = 10;

/// A markdown table: for each config whose name contains "adaptive", its mean difference
/// in accumulated reward and in total simulations to every non-adaptive config, with paired
/// 95 % confidence intervals over the common seeds.
pub fn comparisons(outcomes: &[ConfigOutcome]) -> String {
    let mut s = String::from(
        "\nAdaptive vs each other config (method − other, paired 95 % CI over the same seeds):\n\n| adaptive config | vs | Δ reward | Δ total simulations |\n|---|---|---|---|\n",
    );
    for a in outcomes.iter().filter(|o| o.name.contains("adaptive")) {
        for o in outcomes.iter().filter(|o| !std::ptr::eq(*o, a)) {
            let reward =
                paired(a, o, Metric::AccumulatedReward).map_or("—".into(), |p| p.display());
            let rollouts = paired_rollouts(a, o).map_or("—".into(), |p| p.display());
            s.push_str(&format!(
                "| `{}` | `{}` | {reward} | {rollouts} |\n",
                a.name, o.name
            ));
        }
    }
    s
}

fn paired_rollouts(o: &ConfigOutcome, r: &ConfigOutcome) -> Option<crate::stats::PairedDiff> {
    let pairs: Vec<(f64, f64)> = o
        .summaries
        .iter()
        .filter_map(|s| {
            r.summaries
                .iter()
                .find(|x| x.seed == s.seed)
                .map(|x| (s.total_simulations as f64, x.total_simulations as f64))
        })
        .collect();
    crate::stats::PairedDiff::of(&pairs)
}

/// One column of a steps.csv as numbers (empty cells as 0).
fn column(path: &Path, name: &str) -> Result<Vec<f64>, PlotError> {
    let bad = |m: String| PlotError {
        path: path.display().to_string(),
        message: m,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let idx = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| bad(format!("no column {name}")))?;
    r.records()
        .map(|rec| {
            let rec = rec.map_err(|e| bad(e.to_string()))?;
            let cell = rec.get(idx).unwrap_or("");
            if cell.is_empty() {
                Ok(0.0)
            } else {
                cell.parse::<f64>()
                    .map_err(|e| bad(format!("column {name}: {cell:?}: {e}")))
            }
        })
        .collect()
}

/// Trailing moving average over `w` steps (shorter at the start).
pub fn moving_average(xs: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut sum = 0.0;
    xs.iter()
        .enumerate()
        .map(|(i, &x)| {
            sum += x;
            if i >= w {
                sum -= xs[i - w];
            }
            sum / (i + 1).min(w) as f64
        })
        .collect()
}

/// `allocation-per-step.svg` (simulations per step, moving average over [`SMOOTHING`]
/// steps, mean ± std over seeds) and `allocation-cumulative.svg` (simulations so far) of
/// every config of the suite, read back from `out/<config>/seed-N/steps.csv`.
pub fn allocation_figure(out: &Path, outcomes: &[ConfigOutcome]) -> Result<(), SuiteError> {
    let mut per_step = Vec::new();
    let mut cumulative = Vec::new();
    for o in outcomes {
        let mut ps = Vec::new();
        let mut cu = Vec::new();
        for s in &o.summaries {
            let f = seed_dir(&out.join(&o.name), s.seed).join("steps.csv");
            ps.push(moving_average(&column(&f, "simulations")?, SMOOTHING));
            cu.push(column(&f, "total_simulations")?);
        }
        per_step.push((o.name.clone(), ps));
        cumulative.push((o.name.clone(), cu));
    }
    super::plot::band(
        &out.join("allocation-per-step.svg"),
        &format!("Simulations per step ({SMOOTHING}-step moving average, mean ± std over seeds)"),
        "simulations",
        &per_step,
    )?;
    super::plot::band(
        &out.join("allocation-cumulative.svg"),
        "Simulations so far (mean ± std over seeds)",
        "simulations",
        &cumulative,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_is_the_trailing_mean() {
        let m = moving_average(&[1.0, 2.0, 3.0, 4.0, 10.0], 3);
        assert_eq!(m, vec![1.0, 1.5, 2.0, 3.0, 17.0 / 3.0]);
    }
}
