//! Adaptive rollout allocation (issue 15) across the episode, the lockstep batch and the
//! binary: the budget rule holds on real episodes, calls stop early, and the same seed
//! gives the same allocation.

use std::path::Path;
use std::process::Command;

use gpomcp::config::Config;
use gpomcp::episode::{EpisodeError, EpisodeResult};
use gpomcp::planner::adaptive::AdaptiveAllocation;
use gpomcp::planner::allocation::RolloutAllocation;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::RolloutBackend;
use gpomcp::runner::Job;

fn run_episode(cfg: &Config, seed: u64) -> Result<EpisodeResult, EpisodeError> {
    gpomcp::runner::run_episode(&cfg.build().unwrap(), seed)
}

fn run_episode_with(
    cfg: &Config,
    seed: u64,
    backend: &mut dyn RolloutBackend,
    on_step: impl FnMut(&gpomcp::episode::StepRecord),
) -> Result<EpisodeResult, EpisodeError> {
    gpomcp::runner::run_episode_with(&cfg.build().unwrap(), seed, backend, on_step)
}

fn run_lockstep(
    jobs: &[(&Config, u64)],
    backend: &mut dyn RolloutBackend,
    on_step: impl FnMut(usize, &gpomcp::episode::StepRecord),
) -> Result<Vec<EpisodeResult>, EpisodeError> {
    let scenarios: Vec<_> = jobs.iter().map(|(c, _)| c.build().unwrap()).collect();
    let jobs: Vec<Job> = scenarios
        .iter()
        .zip(jobs)
        .map(|(scenario, &(_, seed))| Job { scenario, seed })
        .collect();
    gpomcp::runner::lockstep::run_lockstep(&jobs, backend, on_step)
}

const STEPS: u32 = 30;
const TOTAL: u32 = 3000;

fn config_text(extra_planner: &str, rule: &str) -> String {
    format!(
        r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.02
outputscale = 0.03
lengthscale = 4.0
noise = 0.003
[planner]
{extra_planner}
[episode]
steps = {STEPS}
total_simulations = {TOTAL}
allocation = {{ kind = "adaptive", {rule} }}
"#
    )
}

fn config(extra_planner: &str, rule: &str) -> Config {
    Config::from_toml(&config_text(extra_planner, rule), Path::new("<test>")).unwrap()
}

fn adaptive_of(cfg: &Config) -> AdaptiveAllocation {
    match cfg.rollout_allocation() {
        RolloutAllocation::Adaptive(a) => a,
        other => panic!("not adaptive: {other:?}"),
    }
}

/// Each planning call's (simulations, total before it, actions left before it).
fn calls(r: &EpisodeResult) -> Vec<(u32, u64, u32)> {
    let mut out = Vec::new();
    let mut before = 0u64;
    for rec in &r.records {
        if rec.committed_steps.is_some() {
            // The record's step is the first executed by the call: STEPS − step actions
            // were left when it planned.
            out.push((rec.simulations, before, STEPS - rec.step));
            before = rec.total_simulations;
        }
    }
    out
}

/// On real episodes of every rule: the episode spends ≤ R, every call runs between the
/// floor and the cap the budget rule gives it, and some calls stop before their cap.
#[test]
fn episodes_keep_the_budget_rule_and_stop_early() {
    for rule in [
        r#"rule = "ttest", p = 0.2"#,
        r#"rule = "voi", threshold = 0.01"#,
        r#"rule = "ugapec", epsilon = 1.0, delta = 0.1"#,
    ] {
        let cfg = config("", rule);
        let a = adaptive_of(&cfg);
        let r = run_episode(&cfg, 3).unwrap();
        assert!(r.summary.total_simulations <= u64::from(TOTAL), "{rule}");
        let cs = calls(&r);
        assert_eq!(cs.len() as u32, STEPS - 1, "{rule}: one call per action");
        let mut early = 0;
        for &(sims, used, left) in &cs {
            let b = a.call_budget(left, STEPS, TOTAL, used, 5);
            assert!(
                sims >= b.floor && sims <= b.cap,
                "{rule}: {sims} outside [{}, {}]",
                b.floor,
                b.cap
            );
            early += usize::from(sims < b.cap);
        }
        assert!(early > 0, "{rule}: no call stopped before its cap");
    }
}

/// With W simulations per wave the rule is checked between waves: the budget still holds
/// and a call overshoots a check point by less than W.
#[test]
fn waves_check_between_waves() {
    let cfg = config("simulations_per_wave = 4", r#"rule = "ttest", p = 0.2"#);
    let a = adaptive_of(&cfg);
    let r = run_episode(&cfg, 1).unwrap();
    assert!(r.summary.total_simulations <= u64::from(TOTAL));
    for (sims, used, left) in calls(&r) {
        let b = a.call_budget(left, STEPS, TOTAL, used, 5);
        assert!(sims >= b.floor && sims <= b.cap);
    }
}

/// Same seed and config ⇒ the same allocation and trajectory; alone and inside a
/// lockstep batch (with the combined method's UGapEb root and t-test commitment too).
#[test]
fn same_seed_same_allocation_alone_and_in_a_batch() {
    let plain = config("", r#"rule = "voi""#);
    let combined = config(
        r#"root_algorithm = { algorithm = "ugapeb", epsilon = 10.0 }
commitment = { kind = "ttest", p = 0.05 }"#,
        r#"rule = "ttest""#,
    );
    let print = |r: &EpisodeResult| {
        r.records
            .iter()
            .map(|s| {
                (
                    s.step,
                    s.action,
                    s.simulations,
                    s.total_simulations,
                    s.value.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    for cfg in [&plain, &combined] {
        let a = run_episode(cfg, 7).unwrap();
        let b = run_episode(cfg, 7).unwrap();
        assert_eq!(print(&a), print(&b));
        assert_eq!(a.summary.accumulated_reward, b.summary.accumulated_reward);
        let mut be = CpuBackend::new(2);
        let batch = run_lockstep(&[(cfg, 7), (cfg, 8)], &mut be, |_, _| {}).unwrap();
        assert_eq!(print(&batch[0]), print(&a));
        let mut be = CpuBackend::new(1);
        let alone8 = run_episode_with(cfg, 8, &mut be, |_| {}).unwrap();
        assert_eq!(print(&batch[1]), print(&alone8));
    }
}

/// Through the binary: two runs of one seed write the same steps.csv result columns, and
/// a bad key is a clear error with a non-zero exit.
#[test]
fn binary_same_seed_same_steps_and_bad_keys_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("adaptive.toml");
    std::fs::write(&cfg, config_text("", r#"rule = "ttest""#)).unwrap();
    let run = |out: &str| {
        let st = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
            .args(["run", "--config"])
            .arg(&cfg)
            .args(["--seed", "2", "--backend", "cpu", "--out"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let text = std::fs::read_to_string(dir.path().join(out).join("steps.csv")).unwrap();
        let mut rows = csv::Reader::from_reader(text.as_bytes());
        let h = rows.headers().unwrap().clone();
        let keep: Vec<usize> = h
            .iter()
            .enumerate()
            .filter(|(_, n)| *n != "planning_seconds")
            .map(|(i, _)| i)
            .collect();
        rows.records()
            .map(|r| {
                let r = r.unwrap();
                keep.iter().map(|&i| r[i].to_string()).collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    let a = run("a");
    assert_eq!(a, run("b"));
    assert_eq!(a.len() as u32, STEPS);

    std::fs::write(&cfg, config_text("", r#"rule = "ttest", threshold = 0.1"#)).unwrap();
    let st = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(["run", "--config"])
        .arg(&cfg)
        .args(["--seed", "2", "--backend", "cpu", "--out"])
        .arg(dir.path().join("c"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("episode.allocation.threshold"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
