//! The live planner: fed the environment's ground truth at the cells it plans, a
//! plan/observe loop is `gpomcp run`'s episode bit for bit; its rules for unplanned
//! samples, commitment, the budget and bad input.

use std::path::Path;

use gpomcp::config::Config;
use gpomcp::episode::StepRecord;
use gpomcp::live::planner::{OnlineError, Planner};

fn config(planner: &str, steps: u32, total: u32) -> Config {
    let text = format!(
        r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.0215
outputscale = 0.02838
lengthscale = 14.134
noise = 0.69325
[planner]
{planner}
[episode]
steps = {steps}
total_simulations = {total}
"#
    );
    Config::from_toml(&text, Path::new("<test>")).unwrap()
}

/// A record without its wall-clock field and its ground truth (a live caller gives only
/// its measurement; without sensor noise the episode's truth is its value).
fn strip(r: &StepRecord) -> StepRecord {
    assert!(r.truth.is_none() || r.truth == Some(r.value), "{r:?}");
    StepRecord {
        planning_seconds: 0.0,
        truth: None,
        ..r.clone()
    }
}

/// Plays a whole episode through the planner, sampling the environment's ground truth.
fn live_episode(cfg: &Config, seed: u64) -> (Planner, Vec<u32>) {
    let mut p = Planner::new(cfg, seed).unwrap();
    let start = p.start_cell();
    let pos = p.grid().point(start);
    let v = p.truth(start);
    p.observe(&pos, v).unwrap();
    let mut committed = Vec::new();
    loop {
        let plan = match p.plan() {
            Ok(plan) => plan,
            Err(OnlineError::BudgetSpent(_)) => break,
            Err(e) => panic!("{e}"),
        };
        committed.push(plan.committed_steps);
        let cell = p.cell_at(&plan.position).unwrap();
        let v = p.truth(cell);
        let o = p.observe(&plan.position, v).unwrap();
        assert!(o.planned);
    }
    (p, committed)
}

#[test]
fn a_live_loop_on_the_ground_truth_is_the_episode_bit_for_bit() {
    for (planner, seed) in [
        ("", 3),
        (r#"commitment = { kind = "ttest", p = 0.1 }"#, 0),
        (
            r#"root_algorithm = { algorithm = "ugapeb", epsilon = 10.0 }
commitment = { kind = "ugapec", epsilon = 5.0 }"#,
            1,
        ),
    ] {
        let cfg = config(planner, 40, 2000);
        let reference = gpomcp::runner::run_episode(&cfg.build().unwrap(), seed).unwrap();
        let (live, committed) = live_episode(&cfg, seed);
        let a: Vec<_> = reference.records.iter().map(strip).collect();
        let b: Vec<_> = live.records().iter().map(strip).collect();
        assert_eq!(a.len(), 40, "{planner}");
        assert_eq!(a, b, "{planner}");
        // A committed plan hands out its actions without replanning: the planner ran one
        // call per planning call of the episode, and counted its steps down.
        let calls = b.iter().filter(|r| r.committed_steps.is_some()).count();
        assert_eq!(calls as u32, reference.summary.planning_calls);
        let mut i = 0;
        while i < committed.len() {
            let k = committed[i];
            let run: Vec<u32> = (1..=k).rev().collect();
            assert_eq!(&committed[i..i + k as usize], &run[..], "{planner}");
            i += k as usize;
        }
        if planner.contains("ttest") || planner.contains("ugapec") {
            assert!(
                committed.iter().any(|&k| k > 1),
                "{planner}: expected some multi-step commitment"
            );
        }
    }
}

#[test]
fn an_unplanned_sample_cancels_the_commitment_and_spends_a_step() {
    let cfg = config(r#"commitment = { kind = "fixed", k = 3 }"#, 10, 3000);
    let mut p = Planner::new(&cfg, 0).unwrap();
    let start = p.start_cell();
    p.observe_cell(start, 0.1).unwrap();
    let first = p.plan().unwrap();
    assert_eq!(first.committed_steps, 3);
    assert!(first.replanned);
    // Asking again before the sample arrives gives the same plan.
    assert_eq!(p.plan().unwrap(), first);
    let target = p.cell_at(&first.position).unwrap();
    assert!(p.observe_cell(target, 0.2).unwrap().planned);
    let second = p.plan().unwrap();
    assert!(!second.replanned);
    assert_eq!(second.committed_steps, 2);
    assert_eq!(second.planning_call, first.planning_call);
    // The robot measures somewhere else: recorded without an action, commitment dropped.
    let elsewhere = if second.cell[0] > 0 {
        [second.cell[0] - 1, second.cell[1], second.cell[2]]
    } else {
        [second.cell[0] + 1, second.cell[1], second.cell[2]]
    };
    let o = p.observe_cell(p.cell_of(elsewhere).unwrap(), 0.3).unwrap();
    assert!(!o.planned);
    assert_eq!(o.step, 2);
    assert_eq!(o.budget, 8);
    assert!((o.accumulated_reward - 0.6).abs() < 1e-15);
    let third = p.plan().unwrap();
    assert!(third.replanned);
    assert_eq!(third.planning_call, first.planning_call + 1);
    let last = &p.records()[2];
    assert_eq!(last.action, None);
    assert_eq!(last.planning_call, None);
    assert_eq!([last.ix, last.iy, last.iz], elsewhere);
}

#[test]
fn the_budget_ends_planning_until_reset() {
    let cfg = config("", 3, 20);
    let mut p = Planner::new(&cfg, 0).unwrap();
    assert!(matches!(p.plan(), Err(OnlineError::NoObservation)));
    let start = p.start_cell();
    p.observe_cell(start, 0.0).unwrap();
    for _ in 0..2 {
        let plan = p.plan().unwrap();
        p.observe(&plan.position, 0.0).unwrap();
    }
    let e = p.plan().unwrap_err();
    assert!(matches!(e, OnlineError::BudgetSpent(3)), "{e}");
    assert!(e.to_string().contains("episode.steps"), "{e}");
    // Samples past the budget are refused as plans are (an episode of `episode.steps`
    // samples; an unbounded one would cost O(n²) per sample).
    let e = p.observe_cell(start, 0.0).unwrap_err();
    assert!(matches!(e, OnlineError::BudgetSpent(3)), "{e}");
    assert_eq!(p.records().len(), 3);
    assert_eq!(p.budget(), 1);
    p.reset(7).unwrap();
    assert!(p.records().is_empty());
    assert_eq!(p.seed(), 7);
    p.observe_cell(start, 0.0).unwrap();
    assert!(p.plan().is_ok());
}

#[test]
fn bad_observations_are_errors_that_change_nothing() {
    let cfg = config("", 10, 100);
    let mut p = Planner::new(&cfg, 0).unwrap();
    let start = p.grid().point(p.start_cell());
    for (pos, v) in [
        (vec![start[0], start[1], start[2]], f64::NAN),
        (vec![start[0], start[1], start[2]], f64::INFINITY),
        (vec![-1.0, start[1], start[2]], 0.0),
        (vec![start[0], 31.0, start[2]], 0.0),
        (vec![start[0], f64::NAN, start[2]], 0.0),
        (vec![start[0], start[1]], 0.0),
    ] {
        assert!(p.observe(&pos, v).is_err(), "{pos:?} {v}");
    }
    assert!(p.records().is_empty());
    assert!(matches!(p.plan(), Err(OnlineError::NoObservation)));
    assert!(p.cell_of([50, 0, 0]).is_err());
    // An off-grid position snaps to its cell: the dynamic grid's steps are 0.6, 0.6, 0.15.
    let o = p.observe(&[1.31, 0.29, 0.08], 0.5).unwrap();
    assert_eq!(o.cell, [2, 0, 1]);
    assert_eq!(o.position, [1.2, 0.0, 0.15]);
}

#[test]
fn the_belief_is_the_gp_posterior_of_the_samples() {
    // One sample at x0: μ(x) = m + k(x, x0) (y − m) / (s + σ²), var(x) = s − k² / (s + σ²).
    let cfg = config("", 10, 100);
    let mut p = Planner::new(&cfg, 0).unwrap();
    let (m, s, l, n) = (0.0215, 0.02838, 14.134, 0.69325);
    // Positions are snapped to cell centres: the formula uses the centres.
    let at = |p: &Planner, x: [f64; 3]| p.grid().point(p.cell_at(&x).unwrap());
    let x0 = at(&p, [3.1, 6.2, 1.49]);
    p.observe(&x0, 1.0).unwrap();
    let x = at(&p, [9.0, 3.0, 0.0]);
    let (mean, std) = p.belief(&[x.to_vec(), x0.to_vec()]).unwrap();
    let d2: f64 = (0..3).map(|i| (x[i] - x0[i]).powi(2)).sum();
    let k = s * (-0.5 * d2 / (l * l)).exp();
    let mu = m + k * (1.0 - m) / (s + n);
    let var = s - k * k / (s + n) + n;
    assert!((mean[0] - mu).abs() < 1e-12, "{} vs {mu}", mean[0]);
    assert!((std[0] - var.sqrt()).abs() < 1e-12);
    let mu0 = m + s * (1.0 - m) / (s + n);
    assert!((mean[1] - mu0).abs() < 1e-12);
    assert!(p.belief(&[vec![100.0, 0.0, 0.0]]).is_err());
}
