//! The paper's comparison suites: sets of configurations run over the same seeds, with a
//! markdown table of the outcome (Figs. 3 and 4 and the appendix's wall-clock table).

use std::path::{Path, PathBuf};

use super::metric::Metric;
use super::outcome::paired;
pub use super::outcome::{ConfigOutcome, SuiteError};
use super::outdir::Existing;
use super::seeds::{run_seeds, Layout, SeedsError};
use crate::config::Config;
use crate::episode_files::write_atomic;
use crate::planner::baselines::PlannerKind;
use crate::runner::Execution;

/// The paper's comparison suites (`gpomcp experiment SUITE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suite {
    /// Fig. 3a: rollout allocation.
    Allocation,
    /// Figs. 3d-e: plan commitment.
    Commitment,
    /// Fig. 4: the combined method.
    Combined,
    /// The appendix's wall-clock table (one episode after another on one CPU thread).
    Wallclock,
    /// Random walk, greedy and lawnmower beside the baseline and the combined method.
    Baselines,
    /// Adaptive allocation (issue 15) beside fixed, the environment's best searched curve,
    /// beta(6, 1) and the combined method; see `super::adaptive`.
    Adaptive,
}

impl Suite {
    /// Every suite, in the order the CLI's help lists them.
    pub const ALL: [Suite; 6] = [
        Suite::Allocation,
        Suite::Commitment,
        Suite::Combined,
        Suite::Wallclock,
        Suite::Baselines,
        Suite::Adaptive,
    ];

    /// The suite's name on the command line and in its table.
    pub fn name(self) -> &'static str {
        match self {
            Suite::Allocation => "allocation",
            Suite::Commitment => "commitment",
            Suite::Combined => "combined",
            Suite::Wallclock => "wallclock",
            Suite::Baselines => "baselines",
            Suite::Adaptive => "adaptive",
        }
    }

    /// The configurations (file stems, without the environment prefix) the suite runs.
    pub fn configs(self) -> &'static [&'static str] {
        match self {
            Suite::Allocation => &["baseline", "beta-uct", "beta-ugapeb", "beta-sr"],
            Suite::Commitment => &[
                "baseline",
                "ttest-0.05",
                "ttest-0.1",
                "ugapec-5",
                "ugapec-10",
            ],
            Suite::Combined | Suite::Wallclock => &["baseline", "combined"],
            Suite::Baselines => &["baseline", "combined", "random-walk", "greedy", "lawnmower"],
            Suite::Adaptive => &[
                "baseline",
                "best-curve",
                "beta-6-1",
                "adaptive",
                "combined",
                "combined-adaptive",
            ],
        }
    }
}

impl std::fmt::Display for Suite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Suite {
    type Err = SuiteError;

    /// A suite by its name; [`SuiteError::Unknown`] lists the known ones.
    fn from_str(s: &str) -> Result<Self, SuiteError> {
        Suite::ALL
            .into_iter()
            .find(|suite| suite.name() == s)
            .ok_or_else(|| SuiteError::Unknown(s.to_string()))
    }
}

/// Suite entries that are not files of their own: the environment's baseline config with
/// `[planner] kind` replaced by a baseline planner.
const DERIVED: &[(&str, PlannerKind)] = &[
    ("random-walk", PlannerKind::RandomWalk),
    ("greedy", PlannerKind::Greedy),
    ("lawnmower", PlannerKind::Lawnmower),
];

/// The config files of `suite` for environment `env` in `configs`, each with the planner
/// that replaces the file's own (baseline planners run on `{env}-baseline.toml`).
pub fn suite_files(
    suite: Suite,
    env: &str,
    configs: &Path,
) -> Vec<(String, PathBuf, Option<PlannerKind>)> {
    suite
        .configs()
        .iter()
        .map(|n| {
            let stem = format!("{env}-{n}");
            match DERIVED.iter().find(|(d, _)| d == n) {
                Some(&(_, kind)) => (
                    stem,
                    configs.join(format!("{env}-baseline.toml")),
                    Some(kind),
                ),
                None => (stem.clone(), configs.join(format!("{stem}.toml")), None),
            }
        })
        .collect()
}

/// How a suite's episodes execute: each config's own `backend` and `gpu_precision` unless
/// these override them ([`Execution::resolve`]).
pub type SuiteExecution = crate::runner::Overrides;

impl From<SeedsError> for SuiteError {
    fn from(e: SeedsError) -> Self {
        match e {
            SeedsError::Runner(e) => SuiteError::Runner(e),
            SeedsError::Write(e) => SuiteError::Write(e),
        }
    }
}

/// Where a suite's results go and what its table compares.
#[derive(Debug, Clone, Copy)]
pub struct SuiteOutput<'a> {
    pub dir: &'a Path,
    /// What to do with an earlier run's results in `dir`.
    pub existing: Existing,
    /// The metric of the table's paired differences.
    pub metric: Metric,
}

/// Runs `suite` over `seeds` (episodes in parallel on the CPU, lockstep on the GPU —
/// except the wallclock suite, which runs one episode after another on one CPU thread, as
/// the paper timed them), writes `out/<config>/seed-N/`, `out/<config>/summary.json` and
/// `out/table.md`.
///
/// `out` has one writer at a time (its lock is held to the end), and an earlier run's
/// results in it are refused unless `existing` says how to treat them, as for `run`:
/// [`Existing::Resume`] keeps the seeds finished under the same config and runs the rest
/// (the tables cover them all), [`Existing::Force`] clears gpomcp's own results first.
pub fn run_suite(
    suite: Suite,
    env: &str,
    configs: &Path,
    seeds: &[u64],
    how: SuiteExecution,
    written: SuiteOutput<'_>,
) -> Result<Vec<ConfigOutcome>, SuiteError> {
    let SuiteOutput {
        dir: out,
        existing,
        metric,
    } = written;
    let loaded: Vec<(String, crate::scenario::Scenario)> = suite_files(suite, env, configs)
        .into_iter()
        .map(|(name, path, kind)| {
            let mut cfg = Config::from_path(&path)?;
            if let Some(kind) = kind {
                cfg.planner.kind = kind;
            }
            Ok((name, cfg.build()?))
        })
        .collect::<Result<_, SuiteError>>()?;
    let sequential = suite == Suite::Wallclock;
    // Every config is read and built before the directory is touched; then one writer,
    // and never into an earlier run's results unless told how.
    let _lock = super::outdir::lock(out)?;
    let identities: Vec<(String, String)> = loaded
        .iter()
        .map(|(name, s)| (name.clone(), s.config_toml.to_string()))
        .collect();
    let kept_all = super::outdir::prepare_suite(out, existing, &identities, seeds)?;
    if sequential && kept_all.iter().any(|k| !k.is_empty()) {
        return Err(super::outdir::OutDirError::WallclockResume {
            dir: out.to_path_buf(),
        }
        .into());
    }
    let mut outcomes = Vec::new();
    for ((name, scenario), kept) in loaded.iter().zip(kept_all) {
        let exec = if sequential {
            Execution::SEQUENTIAL_CPU
        } else {
            Execution::for_scenario(scenario, how)?
        };
        let kept_count = kept.len();
        let dir = out.join(name);
        let ran = run_seeds(scenario, seeds, kept, exec, Layout::PerSeed(&dir), |_| {})?;
        let summaries = ran.summaries;
        outcomes.push(ConfigOutcome {
            name: name.clone(),
            mean_planning_calls: summaries
                .iter()
                .map(|s| s.planning_calls as f64)
                .sum::<f64>()
                / summaries.len() as f64,
            aggregate: ran.aggregate,
            summaries,
            sequential_seconds: sequential.then_some(ran.seconds),
            kept: kept_count,
        });
    }
    let mut text = table(suite, seeds, &outcomes, metric);
    if suite == Suite::Adaptive {
        text.push_str(&super::adaptive::comparisons(&outcomes));
        super::adaptive::allocation_figure(out, &outcomes)?;
    }
    write_atomic(&out.join("table.md"), text.as_bytes())?;
    Ok(outcomes)
}

/// The suite's markdown table, its Δ column the paired difference in `metric`.
pub fn table(suite: Suite, seeds: &[u64], outcomes: &[ConfigOutcome], metric: Metric) -> String {
    let wallclock = suite == Suite::Wallclock;
    let reference = outcomes.first();
    let mut s = format!(
        "Experiment `{suite}`, seeds {seeds:?}. Δ: mean difference in {} to `{}` over the same seeds, with its paired 95 % confidence interval (t distribution){}.\n\n| config | accumulated reward (mean ± std) | Δ {} (paired 95 % CI) | map RMSE (mean ± std) | max found (mean ± std) | regret (mean ± std) | total simulations (mean) | planning calls (mean) | wall time per episode (s) |{}\n|---|---|---|---|---|---|---|---|---|{}\n",
        metric.label(),
        reference.map_or("", |o| o.name.as_str()),
        if metric.lower_is_better() { "; lower is better" } else { "" },
        metric.label(),
        if wallclock { " all episodes, one thread (s) |" } else { "" },
        if wallclock { "---|" } else { "" },
    );
    let spread = |m: Option<f64>, s: Option<f64>, digits: usize| match (m, s) {
        (Some(m), Some(s)) => format!("{m:.digits$} ± {s:.digits$}"),
        _ => "—".into(),
    };
    for o in outcomes {
        let a = &o.aggregate;
        let delta = match reference {
            Some(r) if !std::ptr::eq(r, o) => {
                paired(o, r, metric).map_or("—".into(), |p| p.display())
            }
            _ => "(reference)".into(),
        };
        s.push_str(&format!(
            "| `{}` | {:.2} ± {:.2} | {delta} | {} | {} | {} | {:.0} | {:.0} | {:.2} |",
            o.name,
            a.mean_accumulated_reward,
            a.std_accumulated_reward,
            spread(a.mean_map_rmse, a.std_map_rmse, 4),
            spread(a.mean_max_found, a.std_max_found, 4),
            spread(a.mean_regret, a.std_regret, 4),
            a.mean_total_simulations,
            o.mean_planning_calls,
            a.mean_wall_seconds
        ));
        if let Some(t) = o.sequential_seconds {
            s.push_str(&format!(" {t:.2} |"));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_suite_parses_from_its_name_and_an_unknown_name_lists_the_known() {
        for suite in Suite::ALL {
            assert_eq!(suite.name().parse::<Suite>().unwrap(), suite);
        }
        let e = "bogus".parse::<Suite>().unwrap_err().to_string();
        let known: Vec<&str> = Suite::ALL.iter().map(|s| s.name()).collect();
        assert!(e.contains(&format!("(known: {})", known.join(", "))), "{e}");
    }
}
