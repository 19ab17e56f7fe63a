//! `gpomcp serve --stdio` end to end: a scripted session piped through the binary, a live
//! session that samples the ground truth and retraces `run`'s trajectory, and bad requests
//! that get error replies without ending the session.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use gpomcp::config::Config;
use gpomcp::env::dynamic::DynamicFunction;
use serde_json::{json, Value};

const CONFIG: &str = r#"
seed = 2
[environment]
kind = "dynamic"
[gp]
mean = 0.0215
outputscale = 0.02838
lengthscale = 14.134
noise = 0.69325
[planner]
commitment = { kind = "ttest", p = 0.1 }
[episode]
steps = 15
total_simulations = 900
"#;

/// A running `serve --stdio` with a line-by-line request/reply helper.
struct Session {
    child: std::process::Child,
    out: BufReader<std::process::ChildStdout>,
}

impl Session {
    fn start(config: &Path) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
            .args(["serve", "--stdio", "--config"])
            .arg(config)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let out = BufReader::new(child.stdout.take().unwrap());
        Self { child, out }
    }

    fn ask(&mut self, line: &str) -> Value {
        let stdin = self.child.stdin.as_mut().unwrap();
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
        let mut reply = String::new();
        self.out.read_line(&mut reply).unwrap();
        serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{reply:?}: {e}"))
    }

    fn finish(mut self) {
        drop(self.child.stdin.take());
        let status = self.child.wait().unwrap();
        assert!(status.success());
    }
}

fn write_config(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("live.toml");
    std::fs::write(&p, CONFIG).unwrap();
    p
}

fn truth(p: &Value) -> f64 {
    let x: Vec<f64> = serde_json::from_value(p.clone()).unwrap();
    DynamicFunction::value(x[0], x[1], x[2])
}

#[test]
fn a_live_session_on_the_ground_truth_retraces_the_episode() {
    retrace(CONFIG);
}

/// The config's `[reward]` drives a session's planner: each objective retraces `run`.
#[test]
fn a_live_session_plans_with_each_objective() {
    for kind in [
        "information_gain",
        "expected_improvement",
        "max_value_entropy",
    ] {
        retrace(&format!("{CONFIG}[reward]\nkind = \"{kind}\"\n"));
    }
}

/// A live session under `text` that samples the ground truth walks `run`'s cells.
fn retrace(text: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.toml");
    std::fs::write(&path, text).unwrap();
    let cfg = Config::from_path(&path).unwrap();
    let reference = gpomcp::runner::run_episode(&cfg.build().unwrap(), 2).unwrap();
    let mut s = Session::start(&path);
    let info = s.ask(r#"{"info": {}}"#);
    assert_eq!(info["ok"], true, "{info}");
    assert_eq!(info["info"]["dims"], json!([50, 50, 200]));
    let start = info["info"]["start_position"].clone();
    let r = s.ask(&json!({"observe": {"position": start, "value": truth(&start)}}).to_string());
    assert_eq!(r["observed"]["step"], 0, "{r}");
    let mut cells = vec![r["observed"]["cell"].clone()];
    let mut accumulated = 0.0;
    loop {
        let p = s.ask(r#"{"plan": {}}"#);
        if p["ok"] == false {
            assert!(p["error"].as_str().unwrap().contains("budget"), "{p}");
            break;
        }
        assert!(p["seconds"].as_f64().unwrap() >= 0.0);
        let plan = &p["plan"];
        let pos = plan["position"].clone();
        let o = s.ask(&json!({"observe": {"position": pos, "value": truth(&pos)}}).to_string());
        assert_eq!(o["observed"]["planned"], true, "{o}");
        assert_eq!(o["observed"]["cell"], plan["cell"]);
        cells.push(plan["cell"].clone());
        accumulated = o["observed"]["accumulated_reward"].as_f64().unwrap();
    }
    let expected: Vec<Value> = reference
        .records
        .iter()
        .map(|r| json!([r.ix, r.iy, r.iz]))
        .collect();
    assert_eq!(cells, expected);
    // Exact float round trip through JSON.
    assert_eq!(accumulated, reference.summary.accumulated_reward);
    s.finish();
}

#[test]
fn a_scripted_session_with_bad_requests_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_config(dir.path());
    let script = [
        r#"{"plan": {}}"#,
        "not json",
        "",
        r#"{"observe": {"position": [3.0, 3.0], "value": 0.1}}"#,
        r#"{"observe": {"position": [3.0, 3.0, 0.0], "value": null}}"#,
        r#"{"observe": {"position": [99.0, 3.0, 0.0], "value": 0.1}}"#,
        r#"{"observe": {"position": [3.0, 3.0, 0.0], "cell": [5, 5, 0], "value": 0.1}}"#,
        r#"{"observe": {"cell": [50, 5, 0], "value": 0.1}}"#,
        r#"{"fly": {}}"#,
        r#"{"plan": {"now": true}}"#,
        r#"{"observe": {"position": [3.1, 2.9, 0.05], "value": 0.1}}"#,
        r#"{"plan": {}}"#,
        r#"{"belief": {"positions": [[3.0, 3.0, 0.0], [29.4, 29.4, 29.85]]}}"#,
        r#"{"reset": {"seed": 9}}"#,
        r#"{"plan": {}}"#,
    ];
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(["serve", "--stdio", "--config"])
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut stdin = child.stdin.take().unwrap();
        for line in script {
            writeln!(stdin, "{line}").unwrap();
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let replies: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // One reply per non-blank line.
    assert_eq!(replies.len(), script.len() - 1);
    let ok: Vec<bool> = replies.iter().map(|r| r["ok"] == true).collect();
    assert_eq!(
        ok,
        [
            false, false, false, false, false, false, false, false, false, true, true, true, true,
            false
        ]
    );
    let err = |i: usize| replies[i]["error"].as_str().unwrap().to_string();
    assert!(err(0).contains("no observation yet"), "{}", err(0));
    assert!(err(1).starts_with("bad request"), "{}", err(1));
    assert!(err(2).contains("expected 3 coordinates"), "{}", err(2));
    assert!(err(3).starts_with("bad request"), "{}", err(3));
    assert!(err(4).contains("outside the workspace"), "{}", err(4));
    assert!(err(5).contains("exactly one of"), "{}", err(5));
    assert!(err(6).contains("outside the grid"), "{}", err(6));
    assert!(err(7).contains("unknown variant `fly`"), "{}", err(7));
    assert!(err(8).contains("unknown field `now`"), "{}", err(8));
    // The off-grid position snapped to cell (5, 5, 0).
    assert_eq!(replies[9]["observed"]["cell"], json!([5, 5, 0]));
    assert_eq!(replies[9]["observed"]["position"], json!([3.0, 3.0, 0.0]));
    let plan = &replies[10]["plan"];
    assert_eq!(plan["replanned"], true);
    assert_eq!(plan["root"].as_array().unwrap().len(), 5);
    let visits: u64 = plan["root"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["visits"].as_u64().unwrap())
        .sum();
    assert_eq!(visits, plan["simulations"].as_u64().unwrap());
    let belief = &replies[11]["belief"];
    assert_eq!(belief["mean"].as_array().unwrap().len(), 2);
    // Far from the one sample the belief is the prior: mean m, std sqrt(s + noise).
    let far_std = belief["std"][1].as_f64().unwrap();
    assert!(
        (far_std - (0.02838f64 + 0.69325).sqrt()).abs() < 1e-6,
        "{far_std}"
    );
    assert_eq!(replies[12]["reset"]["seed"], 9);
    assert!(err(13).contains("no observation yet"), "{}", err(13));
}
