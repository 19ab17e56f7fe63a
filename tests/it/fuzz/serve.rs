//! Fuzz generators for issue 25 (serve): sequences of `serve` requests — valid and
//! refused observations (ordinary, huge, at the bound, non-finite, off the grid, in both
//! forms), plans and samples at their targets, belief queries, resets, garbage lines —
//! answered in process by `serve::handle`. A shadow planner gets only the requests the
//! first one accepted; after every request both must hold the same belief, samples and
//! budget (bit for bit), so a refused request leaves no trace, and every later answer is
//! the same as the shadow's. No reply may hold a null (a non-finite number) or lack `ok`
//! and `seconds`; a panic fails the case.

use std::path::Path;

use gpomcp::config::Config;
use gpomcp::episode::StepRecord;
use gpomcp::live::planner::Planner;
use gpomcp::live::serve::handle;
use proptest::prelude::*;
use serde_json::{json, Value};

use super::runner;

/// The dynamic function with a tiny episode: 4 steps (so that sessions spend it) of 40
/// simulations.
fn config() -> Config {
    let text = r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.02
outputscale = 0.03
lengthscale = 4.0
noise = 0.003
[planner]
commitment = { kind = "ttest", p = 0.2 }
[episode]
steps = 4
total_simulations = 40
"#;
    Config::from_toml(text, Path::new("<fuzz>")).unwrap()
}

/// An observed value as JSON text: ordinary, tiny, at and past the bound of 1e100, the
/// largest finite ones, and texts that are no finite JSON number at all.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-2.0f64..2.0).prop_map(|v| format!("{v:?}")),
        1 => Just("0".to_string()),
        1 => Just("-0.0".to_string()),
        1 => Just("5e-324".to_string()),
        1 => Just("1e100".to_string()),
        1 => Just("-1e100".to_string()),
        1 => Just("1.0000000000000002e100".to_string()),
        1 => Just("1e154".to_string()),
        1 => Just("-1e200".to_string()),
        1 => Just("1.7e308".to_string()),
        1 => Just("-1.7976931348623157e308".to_string()),
        1 => Just("1e400".to_string()),
        1 => Just("NaN".to_string()),
        1 => Just("\"0.5\"".to_string()),
        1 => Just("null".to_string()),
    ]
}

/// A coordinate of the 50 × 50 × 200 grid over [0, 29.4]² × [0, 29.85]: inside, at the
/// half-cell edge, outside, huge.
fn coord() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (0.0f64..29.4).prop_map(|v| format!("{v:?}")),
        1 => Just("-0.3".to_string()),
        1 => Just("29.7".to_string()),
        1 => Just("-0.31".to_string()),
        1 => Just("1e308".to_string()),
        1 => Just("-1.7e308".to_string()),
    ]
}

fn position() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => prop::collection::vec(coord(), 3..=3),
        1 => prop::collection::vec(coord(), 0..5),
    ]
    .prop_map(|v| format!("[{}]", v.join(", ")))
}

fn cell() -> impl Strategy<Value = String> {
    let index = prop_oneof![
        4 => (0u64..50).prop_map(|v| v.to_string()),
        1 => Just("199".to_string()),
        1 => Just("200".to_string()),
        1 => Just("4294967296".to_string()),
        1 => Just("-1".to_string()),
    ];
    prop::collection::vec(index, 2..=4).prop_map(|v| format!("[{}]", v.join(", ")))
}

/// One step of a session: a request line, or a sample at the last plan's target (the
/// line is made when it is sent).
#[derive(Debug, Clone)]
enum Step {
    Line(String),
    AtTarget(String),
}

fn step() -> impl Strategy<Value = Step> {
    let line = prop_oneof![
        4 => (position(), value())
            .prop_map(|(p, v)| format!(r#"{{"observe": {{"position": {p}, "value": {v}}}}}"#)),
        2 => (cell(), value())
            .prop_map(|(c, v)| format!(r#"{{"observe": {{"cell": {c}, "value": {v}}}}}"#)),
        1 => (position(), cell()).prop_map(|(p, c)| {
            format!(r#"{{"observe": {{"position": {p}, "cell": {c}, "value": 0.1}}}}"#)
        }),
        4 => Just(r#"{"plan": {}}"#.to_string()),
        2 => prop::collection::vec(position(), 0..4)
            .prop_map(|v| format!(r#"{{"belief": {{"positions": [{}]}}}}"#, v.join(", "))),
        1 => Just(r#"{"info": {}}"#.to_string()),
        1 => prop_oneof![
            Just(r#"{"reset": {}}"#.to_string()),
            (0u64..4).prop_map(|s| format!(r#"{{"reset": {{"seed": {s}}}}}"#)),
            Just(r#"{"reset": {"seed": -1}}"#.to_string()),
        ],
        2 => prop_oneof![
            Just("not json".to_string()),
            Just("{}".to_string()),
            Just(r#"{"observe": 3}"#.to_string()),
            Just("[1, 2, 3]".to_string()),
            Just(r#"{"plan": {}, "info": {}}"#.to_string()),
            Just("\u{feff}{\"info\": {}}".to_string()),
            Just(r#"{"plan": {"now": true}}"#.to_string()),
            Just(r#"{"observe": {"position": [1.0, 1.0, 0.0], "value": 0.1"#.to_string()),
            "[ -~]{0,40}",
        ],
    ];
    prop_oneof![
        5 => line.prop_map(Step::Line),
        2 => value().prop_map(Step::AtTarget),
    ]
}

/// A session: half of them begin with a valid start sample so that plans are reached.
fn session() -> impl Strategy<Value = Vec<Step>> {
    (any::<bool>(), prop::collection::vec(step(), 1..24)).prop_map(|(start, mut steps)| {
        if start {
            steps.insert(
                0,
                Step::Line(r#"{"observe": {"position": [15.0, 15.0, 0.0], "value": 0.1}}"#.into()),
            );
        }
        steps
    })
}

/// What a refused request could have changed: the belief at probe cells (bits), the
/// samples (without their wall time), the budget, the seed.
type Snapshot = (Vec<u64>, Vec<StepRecord>, u32, u64);

fn snapshot(p: &Planner) -> Snapshot {
    let g = p.grid();
    let cells: Vec<_> = [
        [25, 25, 0],
        [25, 26, 1],
        [0, 0, 0],
        [49, 49, 199],
        [24, 25, 0],
    ]
    .iter()
    .map(|&c| g.cell(c))
    .chain([p.start_cell()])
    .collect();
    let (mean, std) = p.belief_cells(&cells);
    let bits = mean.iter().chain(&std).map(|v| v.to_bits()).collect();
    let records = p
        .records()
        .iter()
        .map(|r| StepRecord {
            planning_seconds: 0.0,
            ..r.clone()
        })
        .collect();
    (bits, records, p.budget(), p.seed())
}

/// The first null in `v`, by path.
fn null_at(v: &Value, path: &str) -> Option<String> {
    match v {
        Value::Null => Some(path.to_string()),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, x)| null_at(x, &format!("{path}[{i}]"))),
        Value::Object(o) => o
            .iter()
            .find_map(|(k, x)| null_at(x, &format!("{path}.{k}"))),
        _ => None,
    }
}

/// A reply without its wall-clock numbers.
fn timeless(mut r: Value) -> Value {
    r["seconds"] = json!(0);
    if r.get("plan").is_some() {
        r["plan"]["planning_seconds"] = json!(0);
    }
    r
}

fn check_reply(line: &str, r: &Value) -> Result<(), TestCaseError> {
    prop_assert!(r["ok"].is_boolean(), "{line} -> {r}");
    prop_assert!(
        r["seconds"]
            .as_f64()
            .is_some_and(|s| s.is_finite() && s >= 0.0),
        "{line} -> {r}"
    );
    prop_assert_eq!(null_at(r, ""), None, "{} -> {}", line, r);
    if r["ok"] == false {
        prop_assert!(r["error"].as_str().is_some_and(|e| !e.is_empty()), "{r}");
    }
    if let Some(tests) = r["plan"]["commit_tests"].as_array() {
        for t in tests {
            prop_assert!(
                t.is_f64() || t == "NaN" || t == "Infinity",
                "commit test {t} in {r}"
            );
        }
    }
    Ok(())
}

#[test]
fn refused_requests_leave_no_trace_and_no_answer_holds_a_null() {
    let cfg = config();
    // What the cases reached, to be sure the generator is not degenerate.
    let seen = std::cell::RefCell::new(std::collections::BTreeMap::<&str, u32>::new());
    let count = |what| *seen.borrow_mut().entry(what).or_insert(0) += 1;
    runner(40)
        .run(&session(), |steps| {
            let mut main = Planner::new(&cfg, 1).unwrap();
            let mut shadow = Planner::new(&cfg, 1).unwrap();
            let mut target: Option<Value> = None;
            for step in &steps {
                let line = match step {
                    Step::Line(l) => l.clone(),
                    Step::AtTarget(v) => {
                        let p = target.clone().unwrap_or(json!([15.0, 15.0, 0.0]));
                        format!(r#"{{"observe": {{"position": {p}, "value": {v}}}}}"#)
                    }
                };
                let before = snapshot(&main);
                let r = handle(&mut main, &line);
                check_reply(&line, &r)?;
                let e = r["error"].as_str().unwrap_or("");
                count(match () {
                    _ if r.get("observed").is_some() => "observed",
                    _ if r.get("plan").is_some() => "planned",
                    _ if e.contains("beyond ±1e100") => "past the bound",
                    _ if e.contains("episode.steps") => "budget spent",
                    _ if e.starts_with("bad request") => "bad request",
                    _ if r["ok"] == false => "other refusal",
                    _ => "other answer",
                });
                if r["ok"] == true {
                    // The shadow, in the same state, answers the same.
                    let s = handle(&mut shadow, &line);
                    prop_assert_eq!(timeless(r.clone()), timeless(s), "{}", line);
                    if let Some(p) = r.get("plan") {
                        target = Some(p["position"].clone());
                    }
                } else {
                    prop_assert_eq!(&snapshot(&main), &before, "{} -> {}", line, r);
                }
                prop_assert_eq!(snapshot(&main), snapshot(&shadow), "after {}", line);
            }
            // And the next plan is the same too.
            let (a, b) = (
                handle(&mut main, r#"{"plan": {}}"#),
                handle(&mut shadow, r#"{"plan": {}}"#),
            );
            prop_assert_eq!(timeless(a), timeless(b));
            Ok(())
        })
        .unwrap();
    let seen = seen.into_inner();
    for what in [
        "observed",
        "planned",
        "past the bound",
        "budget spent",
        "bad request",
        "other refusal",
    ] {
        assert!(seen.get(what).is_some_and(|&n| n >= 3), "{seen:?}");
    }
}
