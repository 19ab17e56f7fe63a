//! `gpomcp serve --stdio`: the live [`Planner`] over JSON lines, for robot stacks in any
//! language. One request per line, one reply per line (flushed at once); blank lines are
//! skipped. A bad request gets `{"ok": false, "error": "..."}` and the session goes on.
//!
//! Requests (exactly one key each):
//!
//! - `{"observe": {"position": [x, y, z], "value": v}}` (or `"cell": [ix, iy, iz]` instead
//!   of `position`) → `{"ok": true, "observed": {cell, position, step, planned,
//!   accumulated_reward, budget}, "seconds": s}`
//! - `{"plan": {}}` → `{"ok": true, "plan": {action, offset, cell, position,
//!   committed_steps, replanned, planning_call, simulations, planning_seconds, root,
//!   commit_tests, step}, "seconds": s}`
//! - `{"belief": {"positions": [[x, y, z], ...]}}` → `{"ok": true, "belief": {"mean": [...],
//!   "std": [...]}, "seconds": s}`
//! - `{"info": {}}` → the grid (dims, origin, step, actions), the start cell and its
//!   position, the seed and the budget left
//! - `{"reset": {"seed": s}}` (seed optional: keep the current one) → an empty belief
//!
//! A request line is at most [`MAX_SERVE_REQUEST_BYTES`] (1 MiB, its newline excluded); a
//! longer one is answered with an error and skipped without being held in memory. A
//! refused request changes nothing (see [`super::planner`]). No answer carries a null or a
//! non-finite number where a number is due: such an answer is an error instead. The one
//! exception is a plan's `commit_tests`, where NaN ("no second arm to test against") and
//! +∞ (UGapE's bound while an arm is unpulled) are meaningful: they are written as the
//! strings `"NaN"` and `"Infinity"` (the convention of Protocol Buffers' JSON mapping).

use std::io::{BufRead, Write};
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use super::planner::{OnlineError, Planner};
use crate::limits::MAX_SERVE_REQUEST_BYTES;

#[derive(Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum Request {
    Observe(ObserveRequest),
    Plan(PlanRequest),
    Belief(BeliefRequest),
    Info(Empty),
    Reset(ResetRequest),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

/// `{"plan": {}}`, or `{"plan": {"time_budget_ms": 80}}` for a call with a deadline.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanRequest {
    #[serde(default)]
    time_budget_ms: Option<f64>,
    /// A fleet's robot (required there; 0 or absent for a single robot).
    #[serde(default)]
    robot: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObserveRequest {
    #[serde(default)]
    position: Option<Vec<f64>>,
    #[serde(default)]
    cell: Option<[u32; 3]>,
    value: f64,
    /// A fleet's robot (required there; 0 or absent for a single robot).
    #[serde(default)]
    robot: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BeliefRequest {
    positions: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ResetRequest {
    #[serde(default)]
    seed: Option<u64>,
}

/// Answers one request line.
pub fn handle(planner: &mut Planner, line: &str) -> Value {
    let started = Instant::now();
    let answered = answer(planner, line).and_then(|v| match null_at(&v, "") {
        // serde_json writes a non-finite f64 as null: an answer holding one is refused
        // (the planner's own checks should have caught it before anything changed).
        Some(path) => Err(format!(
            "the answer's `{path}` is not a finite number; it is not sent"
        )),
        None => Ok(v),
    });
    let reply = match answered {
        Ok(mut v) => {
            v["ok"] = json!(true);
            v
        }
        Err(message) => json!({ "ok": false, "error": message }),
    };
    stamp(reply, started)
}

fn stamp(mut reply: Value, started: Instant) -> Value {
    reply["seconds"] = json!(started.elapsed().as_secs_f64());
    reply
}

/// The path of the first null in `v` (no answer has a legitimate one).
fn null_at(v: &Value, path: &str) -> Option<String> {
    match v {
        Value::Null => Some(path.trim_start_matches('.').to_string()),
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

/// A commitment test as JSON: a number, or `"NaN"` / `"Infinity"` / `"-Infinity"`.
fn test_value(t: f64) -> Value {
    if t.is_nan() {
        json!("NaN")
    } else if t.is_infinite() {
        json!(if t > 0.0 { "Infinity" } else { "-Infinity" })
    } else {
        json!(t)
    }
}

/// The requests a line may hold, for the message refusing one that holds none of them.
const EXPECTED: &str =
    r#"{"observe": {...}}, {"plan": {}}, {"belief": {...}}, {"info": {}}, {"reset": {...}}"#;

fn answer(planner: &mut Planner, line: &str) -> Result<Value, String> {
    let req: Request = serde_json::from_str(line)
        .map_err(|e| format!("bad request: {e} (expected one of {EXPECTED})"))?;
    let err = |e: OnlineError| e.to_string();
    match req {
        Request::Observe(o) => observe(planner, o),
        Request::Plan(p) => plan(planner, p.robot, p.time_budget_ms),
        Request::Belief(b) => {
            let (mean, std) = planner.belief(&b.positions).map_err(err)?;
            Ok(json!({ "belief": { "mean": mean, "std": std } }))
        }
        Request::Info(Empty {}) => Ok(json!({ "info": info(planner) })),
        Request::Reset(r) => {
            let seed = r.seed.unwrap_or(planner.seed());
            planner.reset(seed).map_err(err)?;
            Ok(json!({ "reset": { "seed": seed } }))
        }
    }
}

/// `observe`: a sample at a position or at a cell (exactly one of them).
fn observe(planner: &mut Planner, o: ObserveRequest) -> Result<Value, String> {
    let err = |e: OnlineError| e.to_string();
    let observed = match (o.position, o.cell) {
        (Some(p), None) => planner.observe_robot(o.robot, &p, o.value).map_err(err)?,
        (None, Some(c)) => {
            let cell = planner.cell_of(c).map_err(err)?;
            (planner.observe_robot_cell(o.robot, cell, o.value)).map_err(err)?
        }
        _ => return Err("observe: give exactly one of `position` and `cell`".into()),
    };
    Ok(json!({ "observed": observed }))
}

/// `plan`: the plan, its commitment tests written as [`test_value`]s.
fn plan(
    planner: &mut Planner,
    robot: Option<u32>,
    time_budget_ms: Option<f64>,
) -> Result<Value, String> {
    let plan = planner
        .plan_robot(robot, time_budget_ms)
        .map_err(|e| e.to_string())?;
    let tests: Vec<Value> = plan.commit_tests.iter().map(|&t| test_value(t)).collect();
    let mut v = json!(plan);
    v["commit_tests"] = json!(tests);
    Ok(json!({ "plan": v }))
}

/// `info`: the grid (its own serialisation: dims, origin, step, actions), the start cell
/// and its position, the seed, the samples taken and the budget left.
fn info(planner: &Planner) -> Value {
    let g = planner.grid();
    let start = planner.start_cell();
    let mut info = json!(g);
    info["start_cell"] = json!(g.coords(start));
    info["start_position"] = json!(g.point(start));
    info["seed"] = json!(planner.seed());
    info["samples"] = json!(planner.records().len());
    info["budget"] = json!(planner.budget());
    if planner.robots() > 1 {
        // A fleet: its robots, where each starts and each one's budget left.
        let starts: Vec<[u32; 3]> = planner.start_cells().iter().map(|&c| g.coords(c)).collect();
        let budgets: Vec<u32> = (0..planner.robots())
            .map(|r| planner.robot_budget(Some(r)).unwrap_or(0))
            .collect();
        info["robots"] = json!(planner.robots());
        info["start_cells"] = json!(starts);
        info["budgets"] = json!(budgets);
    }
    info
}

/// Serves requests from `input` until it ends, one reply line each on `output`.
pub fn serve(
    planner: &mut Planner,
    mut input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    let mut buf = Vec::new();
    loop {
        let started = Instant::now();
        let reply = match read_line(&mut input, &mut buf, MAX_SERVE_REQUEST_BYTES)? {
            Line::End => return Ok(()),
            Line::TooLong(n) => stamp(
                json!({ "ok": false, "error": format!(
                    "bad request: the line has {n} bytes, more than the limit of \
                     {MAX_SERVE_REQUEST_BYTES} (1 MiB) per request; skipped"
                ) }),
                started,
            ),
            Line::Read => match std::str::from_utf8(&buf) {
                Ok(line) if line.trim().is_empty() => continue,
                Ok(line) => handle(planner, line.trim()),
                Err(e) => stamp(
                    json!({ "ok": false, "error": format!("bad request: not UTF-8 ({e})") }),
                    started,
                ),
            },
        };
        serde_json::to_writer(&mut output, &reply)?;
        output.write_all(b"\n")?;
        output.flush()?;
    }
}

/// What [`read_line`] found.
#[derive(Debug, PartialEq)]
enum Line {
    /// A line (without its newline) is in the buffer.
    Read,
    /// A line of this many bytes (without its newline) was longer than the cap and has
    /// been skipped.
    TooLong(u64),
    /// The input has ended.
    End,
}

/// Reads one line into `buf` (cleared first), keeping at most `cap` bytes of it: the rest
/// of a longer line is consumed from `input`'s buffer and dropped, never stored, so a
/// line's length costs time but no memory.
fn read_line(input: &mut impl BufRead, buf: &mut Vec<u8>, cap: usize) -> std::io::Result<Line> {
    buf.clear();
    let mut len: u64 = 0;
    let mut any = false;
    loop {
        let chunk = match input.fill_buf() {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            // The input ends; a last line without a newline still counts.
            return Ok(match (any, len > cap as u64) {
                (false, _) => Line::End,
                (true, true) => Line::TooLong(len),
                (true, false) => Line::Read,
            });
        }
        any = true;
        let (part, used, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (&chunk[..i], i + 1, true),
            None => (chunk, chunk.len(), false),
        };
        len += part.len() as u64;
        if len <= cap as u64 {
            buf.extend_from_slice(part);
        } else if !buf.is_empty() {
            // Too long: what was kept goes too (the capacity stays, at most `cap`).
            buf.clear();
        }
        input.consume(used);
        if done {
            return Ok(if len > cap as u64 {
                Line::TooLong(len)
            } else {
                Line::Read
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that hands out at most `chunk` bytes per `fill_buf`, to cross line ends
    /// and the cap at every offset.
    fn lines(text: &[u8], cap: usize, chunk: usize) -> Vec<Result<String, u64>> {
        let mut input = std::io::BufReader::with_capacity(chunk, text);
        let mut buf = Vec::new();
        let mut out = Vec::new();
        loop {
            match read_line(&mut input, &mut buf, cap).unwrap() {
                Line::End => return out,
                Line::TooLong(n) => out.push(Err(n)),
                Line::Read => {
                    assert!(buf.len() <= cap);
                    out.push(Ok(String::from_utf8(buf.clone()).unwrap()))
                }
            }
        }
    }

    #[test]
    fn long_lines_are_skipped_and_the_next_ones_read() {
        let text = b"abcd\n0123456789\n\nabcde\nlast";
        for chunk in 1..=text.len() {
            assert_eq!(
                lines(text, 5, chunk),
                [
                    Ok("abcd".to_string()),
                    Err(10),
                    Ok(String::new()),
                    Ok("abcde".to_string()),
                    Ok("last".to_string())
                ],
                "chunk {chunk}"
            );
        }
        assert_eq!(lines(b"0123456789", 5, 3), [Err(10)]);
        assert_eq!(lines(b"", 5, 3), []);
        assert_eq!(lines(b"\n", 5, 3), [Ok(String::new())]);
    }

    #[test]
    fn commitment_tests_keep_their_non_finite_meanings_as_strings() {
        assert_eq!(test_value(0.25), json!(0.25));
        assert_eq!(test_value(f64::NAN), json!("NaN"));
        assert_eq!(test_value(f64::INFINITY), json!("Infinity"));
        assert_eq!(test_value(f64::NEG_INFINITY), json!("-Infinity"));
    }

    #[test]
    fn a_null_anywhere_in_an_answer_is_found_by_its_path() {
        // serde_json writes a non-finite f64 as null.
        let v = json!({ "belief": { "mean": [1.0, f64::INFINITY], "std": [1.0, 1.0] } });
        assert_eq!(null_at(&v, "").as_deref(), Some("belief.mean[1]"));
        assert_eq!(null_at(&json!({ "a": [1, "x", { "b": true }] }), ""), None);
    }
}
