//! Issue 25's regression cases (serve): a refused request leaves no trace (the belief and
//! the next plan bit-identical), no answer carries a null where a number is due, the
//! budget bounds observations as it bounds plans, and a request line's size is capped.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use gpomcp::config::Config;
use gpomcp::limits::{MAX_OBSERVED_VALUE, MAX_SERVE_REQUEST_BYTES};
use gpomcp::live::planner::{OnlineError, Planner};
use gpomcp::live::serve;
use serde_json::{json, Value};

/// The dynamic function (a 50 × 50 × 200 grid over [0, 29.4]² × [0, 29.85]) with a
/// short, cheap episode.
fn config_text(steps: u32, gp: &str) -> String {
    format!(
        r#"
seed = 2
[environment]
kind = "dynamic"
[gp]
{gp}
[planner]
commitment = {{ kind = "fixed", k = 2 }}
[episode]
steps = {steps}
total_simulations = 200
"#
    )
}

const GP: &str = "mean = 0.0215\noutputscale = 0.02838\nlengthscale = 14.134\nnoise = 0.69325";

fn config(steps: u32) -> Config {
    Config::from_toml(&config_text(steps, GP), Path::new("<test>")).unwrap()
}

/// Positions spread over the grid (the start cell among them) where the belief is read.
fn probes() -> Value {
    json!([
        [15.0, 15.0, 0.0],
        [15.0, 15.6, 0.15],
        [0.0, 0.0, 0.0],
        [29.4, 29.4, 29.85],
        [3.0, 27.0, 1.5],
        [14.4, 15.0, 0.0]
    ])
}

fn ask(p: &mut Planner, line: &str) -> Value {
    let r = serve::handle(p, line);
    assert!(r["seconds"].as_f64().is_some_and(f64::is_finite), "{r}");
    r
}

fn observe(p: &mut Planner, position: &Value, value: f64) -> Value {
    ask(
        p,
        &json!({"observe": {"position": position, "value": value}}).to_string(),
    )
}

/// The belief at the probes as bits (mean then std); `None` for a null (the old code's
/// non-finite numbers, kept comparable so that a trace shows as a trace).
fn belief_bits(p: &mut Planner) -> Vec<Option<u64>> {
    let r = ask(p, &json!({"belief": {"positions": probes()}}).to_string());
    assert_eq!(r["ok"], true, "{r}");
    ["mean", "std"]
        .iter()
        .flat_map(|k| r["belief"][*k].as_array().unwrap().clone())
        .map(|v| v.as_f64().map(f64::to_bits))
        .collect()
}

/// Everything a refused request could have touched: the belief, the samples, the budget.
fn state(p: &mut Planner) -> (Vec<Option<u64>>, Value, Value) {
    let info = ask(p, r#"{"info": {}}"#);
    (
        belief_bits(p),
        info["info"]["samples"].clone(),
        info["info"]["budget"].clone(),
    )
}

/// A plan answer without its wall-clock numbers.
fn plan(p: &mut Planner) -> Value {
    let mut r = ask(p, r#"{"plan": {}}"#);
    assert_eq!(r["ok"], true, "{r}");
    r["plan"]["planning_seconds"] = json!(0);
    r["plan"].clone()
}

/// The first null (a non-finite number written by serde_json) in a reply.
fn null_in(v: &Value) -> bool {
    match v {
        Value::Null => true,
        Value::Array(a) => a.iter().any(null_in),
        Value::Object(o) => o.values().any(null_in),
        _ => false,
    }
}

#[test]
fn a_refused_observation_leaves_the_belief_and_the_next_plan_bit_identical() {
    // `p` gets the refused requests between the valid ones, `q` only the valid ones.
    let cfg = config(10);
    let mut p = Planner::new(&cfg, 4).unwrap();
    let mut q = Planner::new(&cfg, 4).unwrap();
    let start = json!([15.0, 15.0, 0.0]);
    for s in [&mut p, &mut q] {
        assert_eq!(observe(s, &start, 0.5)["ok"], true);
    }
    let first = plan(&mut p);
    assert_eq!(first, plan(&mut q));
    let target = first["position"].clone();
    // At the start cell and at the planned target (which would execute the plan): values
    // past the bound, the largest finite ones among them, in both forms of the request.
    let cell = first["cell"].clone();
    // (The old code took the first, then refused the second for its accumulated reward,
    // after the belief had taken it.)
    let refused = [
        json!({"observe": {"position": start, "value": 1.7e308}}),
        json!({"observe": {"position": target, "value": 1.7e308}}),
        json!({"observe": {"position": target, "value": -1.7976931348623157e308}}),
        json!({"observe": {"position": target, "value": 1e200}}),
        json!({"observe": {"cell": cell, "value": 1.0000000000000002e100}}),
        json!({"observe": {"position": start, "value": -1e101}}),
    ];
    let mut replies = Vec::new();
    for req in &refused {
        let before = state(&mut p);
        let r = ask(&mut p, &req.to_string());
        if r["ok"] == false {
            assert_eq!(before, state(&mut p), "{req} -> {r} left a trace");
        }
        replies.push(r);
    }
    for r in &replies {
        assert_eq!(r["ok"], false, "{r}");
        let e = r["error"].as_str().unwrap();
        assert!(e.contains("beyond ±1e100"), "{e}");
    }
    // Every number of the belief is one.
    assert!(belief_bits(&mut p).iter().all(Option::is_some));
    // The plan handed out before is still the one awaited, and after its sample the next
    // planning call is the same as without the refused requests (same belief, same seed
    // stream, same commitment).
    assert_eq!(plan(&mut p), first);
    for s in [&mut p, &mut q] {
        let o = observe(s, &target, 0.25);
        assert_eq!(o["observed"]["planned"], true, "{o}");
    }
    for _ in 0..3 {
        let (a, b) = (plan(&mut p), plan(&mut q));
        assert_eq!(a, b);
        for s in [&mut p, &mut q] {
            assert_eq!(observe(s, &a["position"], -0.125)["ok"], true);
        }
    }
    assert_eq!(state(&mut p), state(&mut q));
}

#[test]
fn huge_observations_never_turn_the_belief_into_nulls() {
    let mut p = Planner::new(&config(10), 0).unwrap();
    let start = json!([15.0, 15.0, 0.0]);
    // The start sample itself may be refused: then there is no belief but the prior.
    let r = observe(&mut p, &start, 1.7e308);
    assert_eq!(r["ok"], false, "{r}");
    assert!(p.records().is_empty());
    assert_eq!(observe(&mut p, &start, 0.5)["ok"], true);
    for v in [1.7e308, -1.7e308, 1e300, 1e154] {
        let r = observe(&mut p, &start, v);
        assert_eq!(r["ok"], false, "{v}: {r}");
        let b = ask(
            &mut p,
            &json!({"belief": {"positions": probes()}}).to_string(),
        );
        assert_eq!(b["ok"], true);
        assert!(!null_in(&b), "{v}: {b}");
    }
    // At the bound itself the sample is taken and every number stays finite: mean and std
    // at the probes, and the plan's statistics.
    for v in [MAX_OBSERVED_VALUE, -MAX_OBSERVED_VALUE] {
        let r = observe(&mut p, &json!([15.0, 15.6, 0.15]), v);
        assert_eq!(r["ok"], true, "{v}: {r}");
        let b = ask(
            &mut p,
            &json!({"belief": {"positions": probes()}}).to_string(),
        );
        assert!(!null_in(&b), "{b}");
        let means = b["belief"]["mean"].as_array().unwrap();
        assert!(means.iter().all(|m| m.as_f64().unwrap().is_finite()));
        let plan = ask(&mut p, r#"{"plan": {}}"#);
        assert_eq!(plan["ok"], true, "{plan}");
        assert!(!null_in(&plan), "{plan}");
        let cell = plan["plan"]["position"].clone();
        assert_eq!(observe(&mut p, &cell, 0.0)["ok"], true);
    }
}

#[test]
fn an_extreme_gp_either_fails_validation_or_never_answers_null() {
    // A prior mean near f64::MAX: any sample's innovation (value − μ) / σ overflows.
    // Whether `[gp]` validation bounds the mean (then the config names it) or not (then
    // the sample is refused and the belief answers numbers), no null comes out.
    let gp = "mean = 1.7e308\noutputscale = 0.02838\nlengthscale = 14.134\nnoise = 0.69325";
    let cfg = match Config::from_toml(&config_text(10, gp), Path::new("<test>")) {
        Err(e) => {
            assert!(e.to_string().contains("mean"), "{e}");
            return;
        }
        Ok(cfg) => cfg,
    };
    let mut p = Planner::new(&cfg, 0).unwrap();
    let r = observe(&mut p, &json!([15.0, 15.0, 0.0]), 0.5);
    assert_eq!(r["ok"], false, "{r}");
    assert!(
        r["error"].as_str().unwrap().contains("not a finite number"),
        "{r}"
    );
    assert!(p.records().is_empty());
    let b = ask(
        &mut p,
        &json!({"belief": {"positions": probes()}}).to_string(),
    );
    assert!(!null_in(&b), "{b}");
}

#[test]
fn observations_past_the_budget_are_refused_until_reset() {
    // 4 steps: the start sample and 3 more, as `gpomcp run` takes.
    let mut p = Planner::new(&config(4), 0).unwrap();
    let start = json!([15.0, 15.0, 0.0]);
    for i in 0..4 {
        let r = observe(&mut p, &start, 0.1 * i as f64);
        assert_eq!(r["ok"], true, "{r}");
        assert_eq!(
            r["observed"]["budget"],
            json!(if i == 0 { 4 } else { 4 - i })
        );
    }
    let before = state(&mut p);
    for req in [
        json!({"observe": {"position": start, "value": 0.5}}),
        json!({"observe": {"cell": [3, 3, 0], "value": 0.5}}),
        json!({"plan": {}}),
    ] {
        let r = ask(&mut p, &req.to_string());
        assert_eq!(r["ok"], false, "{r}");
        let e = r["error"].as_str().unwrap();
        assert!(
            e.contains("budget of 4 steps (episode.steps) is spent"),
            "{e}"
        );
        assert_eq!(state(&mut p), before);
    }
    assert_eq!(p.records().len(), 4);
    // The library says the same, with the limit in the error.
    let e = p.observe_cell(p.start_cell(), 0.0).unwrap_err();
    assert!(matches!(e, OnlineError::BudgetSpent(4)), "{e}");
    assert_eq!(ask(&mut p, r#"{"reset": {}}"#)["ok"], true);
    assert_eq!(observe(&mut p, &start, 0.5)["ok"], true);
    assert_eq!(p.records().len(), 1);
}

/// `{"info": {}}` padded with spaces to `len` bytes.
fn padded_info(len: usize) -> String {
    let s = r#"{"info": {}}"#;
    format!("{s}{}", " ".repeat(len - s.len()))
}

#[test]
fn a_request_line_over_one_mib_is_refused_and_the_next_lines_are_served() {
    assert_eq!(MAX_SERVE_REQUEST_BYTES, 1 << 20);
    let mut p = Planner::new(&config(10), 0).unwrap();
    let mut input = Vec::new();
    // Exactly at the cap: a request. One byte over: refused. 3 MiB of garbage, a CRLF
    // line, and a last line without a newline that is over the cap too.
    for line in [
        padded_info(MAX_SERVE_REQUEST_BYTES),
        padded_info(MAX_SERVE_REQUEST_BYTES + 1),
        "x".repeat(3 << 20),
        r#"{"observe": {"position": [15.0, 15.0, 0.0], "value": 0.5}}"#.to_string() + "\r",
    ] {
        input.extend_from_slice(line.as_bytes());
        input.push(b'\n');
    }
    input.extend_from_slice(padded_info(MAX_SERVE_REQUEST_BYTES + 7).as_bytes());
    let mut out = Vec::new();
    serve::serve(&mut p, std::io::Cursor::new(input), &mut out).unwrap();
    let replies: Vec<Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let ok: Vec<bool> = replies.iter().map(|r| r["ok"] == true).collect();
    assert_eq!(ok, [true, false, false, true, false], "{replies:?}");
    for (i, n) in [
        (1, MAX_SERVE_REQUEST_BYTES + 1),
        (2, 3 << 20),
        (4, MAX_SERVE_REQUEST_BYTES + 7),
    ] {
        let e = replies[i]["error"].as_str().unwrap();
        assert!(
            e.contains(&format!("has {n} bytes")) && e.contains("limit of 1048576"),
            "{e}"
        );
        assert!(replies[i]["seconds"].as_f64().is_some(), "{}", replies[i]);
    }
    assert_eq!(p.records().len(), 1);
}

/// Peak resident memory of a process, KiB (Linux).
#[cfg(target_os = "linux")]
fn peak_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[cfg(target_os = "linux")]
#[test]
fn a_long_line_costs_the_server_no_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    std::fs::write(&path, config_text(10, GP)).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(["serve", "--stdio", "--config"])
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut reply = || {
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        serde_json::from_str::<Value>(&line).unwrap()
    };
    let stdin = child.stdin.as_mut().unwrap();
    writeln!(stdin, r#"{{"info": {{}}}}"#).unwrap();
    stdin.flush().unwrap();
    assert_eq!(reply()["ok"], true);
    let base = peak_kib(pid);
    // 96 MiB on one line, written in 1 MiB pieces; the old loop held all of it.
    let piece = vec![b'x'; 1 << 20];
    for _ in 0..96 {
        stdin.write_all(&piece).unwrap();
    }
    writeln!(stdin).unwrap();
    writeln!(stdin, r#"{{"info": {{}}}}"#).unwrap();
    stdin.flush().unwrap();
    let (r, next) = (reply(), reply());
    let peak = peak_kib(pid);
    // At most the 1 MiB cap (and some slack) above what the server held before.
    assert!(peak < base + 8 * 1024, "peak {peak} KiB, {base} KiB before");
    assert_eq!(r["ok"], false, "{r}");
    assert!(
        r["error"].as_str().unwrap().contains("100663296 bytes"),
        "{r}"
    );
    assert_eq!(next["ok"], true, "{next}");
    drop(child.stdin.take());
    assert!(child.wait().unwrap().success());
}
