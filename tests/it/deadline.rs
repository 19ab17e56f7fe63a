//! `planner.time_budget_ms`: a planning call stops at its deadline between waves, never
//! below the allocation's floor (A + 2) and never beyond its allocation; a deadline that
//! is never reached changes nothing; serve takes a per-call deadline and refuses a bad one
//! without a trace.

use std::io::Cursor;

use gpomcp::live::planner::Planner;
use gpomcp::runner::run_episode;

use super::common::{small, small_with};

/// A record without its wall time, which is the one thing a deadline may not repeat.
fn untimed(r: &gpomcp::episode::StepRecord) -> String {
    let mut r = r.clone();
    r.planning_seconds = 0.0;
    format!("{r:?}")
}

#[test]
fn a_deadline_never_reached_changes_nothing() {
    // An hour per call: every call runs its whole allocation, so the trajectory is the
    // undeadlined one bit for bit.
    let plain = run_episode(&small().build().unwrap(), 3).unwrap();
    let timed = run_episode(
        &small_with("\"planner.time_budget_ms\" = 3600000.0")
            .build()
            .unwrap(),
        3,
    )
    .unwrap();
    let a: Vec<String> = plain.records.iter().map(untimed).collect();
    let b: Vec<String> = timed.records.iter().map(untimed).collect();
    assert_eq!(a, b);
    assert_eq!(
        plain.summary.accumulated_reward.to_bits(),
        timed.summary.accumulated_reward.to_bits()
    );
    assert_eq!(plain.summary.time_budget_ms, None);
    assert_eq!(timed.summary.time_budget_ms, Some(3_600_000.0));
}

#[test]
fn a_passed_deadline_stops_each_call_at_the_floor() {
    // 10^6 simulations per call and a deadline of one microsecond: the first wave already
    // passes it, so each call stops as soon as it holds the floor, A + 2 = 7 simulations
    // of one per wave — never fewer, and far below the allocation.
    let cfg =
        small_with("\"planner.time_budget_ms\" = 0.001\n\"episode.total_simulations\" = 24000000");
    let r = run_episode(&cfg.build().unwrap(), 0).unwrap();
    let calls: Vec<u32> = r
        .records
        .iter()
        .filter(|s| s.planning_call.is_some() && s.committed_steps.is_some())
        .map(|s| s.simulations)
        .collect();
    assert!(!calls.is_empty());
    assert!(calls.iter().all(|&n| n == 7), "{calls:?}");
    assert_eq!(
        r.summary.total_simulations,
        7 * u64::from(r.summary.planning_calls)
    );
}

#[test]
fn a_deadline_out_of_range_names_its_key() {
    for v in ["0.0", "-5.0", "nan", "inf", "3600001.0"] {
        let text = std::fs::read_to_string(super::common::repo("configs/test-small.toml")).unwrap()
            + &format!("\n[planner]\ntime_budget_ms = {v}\n");
        let e = gpomcp::config::Config::from_toml(&text, "t.toml".as_ref()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("planner.time_budget_ms") && msg.contains("milliseconds"),
            "{v}: {msg}"
        );
    }
}

#[test]
fn serve_plans_within_a_requested_deadline_and_refuses_a_bad_one() {
    let cfg = small_with("\"episode.total_simulations\" = 24000000");
    let mut p = Planner::new(&cfg, 0).unwrap();
    let start = p.grid().point(p.start_cell());
    let first = format!(
        "{{\"observe\": {{\"position\": [{}, {}, {}], \"value\": 0.01}}}}\n",
        start[0], start[1], start[2]
    );
    let requests = [
        first.as_str(),
        "{\"plan\": {\"time_budget_ms\": -1}}\n",
        "{\"plan\": {\"deadline\": 5}}\n",
        "{\"plan\": {\"time_budget_ms\": 0.001}}\n",
    ]
    .concat();
    let mut out = Vec::new();
    gpomcp::live::serve::serve(&mut p, Cursor::new(requests), &mut out).unwrap();
    let replies: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 4);
    let err = replies[1]["error"].as_str().unwrap();
    assert!(
        err.contains("time_budget_ms") && err.contains("-1"),
        "{err}"
    );
    assert!(replies[2]["error"].as_str().unwrap().contains("deadline"));
    // The refused requests left no call behind: the next one is call 0, cut at the floor.
    let plan = &replies[3]["plan"];
    assert_eq!(plan["planning_call"], 0, "{}", replies[3]);
    assert_eq!(plan["simulations"], 7);
}
