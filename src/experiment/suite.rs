//! The paper's comparison suites: sets of configurations run over the same seeds, with a
//! markdown table of the outcome (Figs. 3 and 4 and the appendix's wall-clock table).

use std::path::{Path, PathBuf};
use std::time::Instant;

use std::sync::Mutex;

use super::outcome::paired;
pub use super::outcome::{ConfigOutcome, SuiteError};
use super::outdir::Existing;
use crate::config::Config;
use crate::episode::EpisodeSummary;
use crate::planner::baselines::PlannerKind;
use crate::results::{write_atomic, write_episode, Aggregate, WriteError};
use crate::runner::{run_episodes, Execution, Job};

/// The suites and the configurations (file stems, without the environment prefix) each runs.
pub const SUITES: &[(&str, &[&str])] = &[
    (
        "allocation",
        &["baseline", "beta-uct", "beta-ugapeb", "beta-sr"],
    ),
    (
        "commitment",
        &[
            "baseline",
            "ttest-0.05",
            "ttest-0.1",
            "ugapec-5",
            "ugapec-10",
        ],
    ),
    ("combined", &["baseline", "combined"]),
    ("wallclock", &["baseline", "combined"]),
    (
        "baselines",
        &["baseline", "combined", "random-walk", "greedy", "lawnmower"],
    ),
    // Adaptive allocation (issue 15) beside fixed, the environment's best searched curve,
    // beta(6, 1) and the combined method; see `super::adaptive`.
    (
        "adaptive",
        &[
            "baseline",
            "best-curve",
            "beta-6-1",
            "adaptive",
            "combined",
            "combined-adaptive",
        ],
    ),
];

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
    suite: &str,
    env: &str,
    configs: &Path,
) -> Result<Vec<(String, PathBuf, Option<PlannerKind>)>, SuiteError> {
    let (_, names) = SUITES
        .iter()
        .find(|(s, _)| *s == suite)
        .ok_or_else(|| SuiteError::Unknown(suite.to_string()))?;
    Ok(names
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
        .collect())
}

/// How a suite's episodes execute: each config's own `backend` and `gpu_precision` unless
/// these override them ([`Execution::resolve`]).
pub type SuiteExecution = crate::runner::Overrides;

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
    suite: &str,
    env: &str,
    configs: &Path,
    seeds: &[u64],
    how: SuiteExecution,
    out: &Path,
    existing: Existing,
) -> Result<Vec<ConfigOutcome>, SuiteError> {
    let files = suite_files(suite, env, configs)?;
    let loaded: Vec<(String, crate::scenario::Scenario)> = files
        .into_iter()
        .map(|(name, path, kind)| {
            let mut cfg = Config::from_path(&path)?;
            if let Some(kind) = kind {
                cfg.planner.kind = kind;
            }
            Ok((name, cfg.build()?))
        })
        .collect::<Result<_, SuiteError>>()?;
    let sequential = suite == "wallclock";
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
        let started = Instant::now();
        let todo: Vec<u64> = seeds
            .iter()
            .copied()
            .filter(|s| !kept.iter().any(|k| k.seed == *s))
            .collect();
        let jobs: Vec<Job> = todo.iter().map(|&seed| Job { scenario, seed }).collect();
        // Each episode's files are written the moment it ends.
        let write_error: Mutex<Option<WriteError>> = Mutex::new(None);
        let ran = run_episodes(
            &jobs,
            exec,
            |_, _| {},
            |i, r| {
                let dir = out.join(name).join(format!("seed-{}", todo[i]));
                if let Err(e) = write_episode(&dir, r) {
                    write_error
                        .lock()
                        .expect("no writer panicked")
                        .get_or_insert(e);
                }
            },
        )?;
        if let Some(e) = write_error.into_inner().expect("no writer panicked") {
            return Err(e.into());
        }
        let kept_count = kept.len();
        let mut summaries: Vec<EpisodeSummary> = kept;
        summaries.extend(ran.results.into_iter().map(|r| r.summary));
        summaries.sort_by_key(|s| s.seed);
        let elapsed = started.elapsed().as_secs_f64();
        let aggregate = Aggregate::of(&summaries);
        write_atomic(
            &out.join(name).join("summary.json"),
            &serde_json::to_vec_pretty(&aggregate).expect("aggregates serialise"),
        )?;
        outcomes.push(ConfigOutcome {
            name: name.clone(),
            mean_planning_calls: summaries
                .iter()
                .map(|s| s.planning_calls as f64)
                .sum::<f64>()
                / summaries.len() as f64,
            aggregate,
            summaries,
            sequential_seconds: sequential.then_some(elapsed),
            kept: kept_count,
        });
    }
    let mut text = table(suite, seeds, &outcomes);
    if suite == "adaptive" {
        text.push_str(&super::adaptive::comparisons(&outcomes));
        super::adaptive::allocation_figure(out, &outcomes)?;
    }
    write_atomic(&out.join("table.md"), text.as_bytes())?;
    Ok(outcomes)
}

/// The suite's markdown table.
pub fn table(suite: &str, seeds: &[u64], outcomes: &[ConfigOutcome]) -> String {
    let reference = outcomes.first();
    let mut s = format!(
        "Experiment `{suite}`, seeds {seeds:?}. Δ: mean difference in accumulated reward to `{}` over the same seeds, with its paired 95 % confidence interval (t distribution).\n\n| config | accumulated reward (mean ± std) | Δ reward (paired 95 % CI) | map RMSE (mean ± std) | total simulations (mean) | planning calls (mean) | wall time per episode (s) |{}\n|---|---|---|---|---|---|---|{}\n",
        reference.map_or("", |o| o.name.as_str()),
        if suite == "wallclock" { " all episodes, one thread (s) |" } else { "" },
        if suite == "wallclock" { "---|" } else { "" },
    );
    for o in outcomes {
        let a = &o.aggregate;
        let delta = match reference {
            Some(r) if !std::ptr::eq(r, o) => paired(o, r).map_or("—".into(), |p| p.display()),
            _ => "(reference)".into(),
        };
        s.push_str(&format!(
            "| `{}` | {:.2} ± {:.2} | {delta} | {} | {:.0} | {:.0} | {:.2} |",
            o.name,
            a.mean_accumulated_reward,
            a.std_accumulated_reward,
            match (a.mean_map_rmse, a.std_map_rmse) {
                (Some(m), Some(s)) => format!("{m:.4} ± {s:.4}"),
                _ => "—".into(),
            },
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
