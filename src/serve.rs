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

use std::io::{BufRead, Write};
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use crate::online::Planner;

#[derive(Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum Request {
    Observe(ObserveRequest),
    Plan(Empty),
    Belief(BeliefRequest),
    Info(Empty),
    Reset(ResetRequest),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObserveRequest {
    #[serde(default)]
    position: Option<Vec<f64>>,
    #[serde(default)]
    cell: Option<[u32; 3]>,
    value: f64,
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
    let mut reply = match answer(planner, line) {
        Ok(mut v) => {
            v["ok"] = json!(true);
            v
        }
        Err(message) => json!({ "ok": false, "error": message }),
    };
    reply["seconds"] = json!(started.elapsed().as_secs_f64());
    reply
}

fn answer(planner: &mut Planner, line: &str) -> Result<Value, String> {
    let req: Request = serde_json::from_str(line).map_err(|e| {
        format!(
            "bad request: {e} (expected one of {{\"observe\": {{...}}}}, {{\"plan\": {{}}}}, \
             {{\"belief\": {{...}}}}, {{\"info\": {{}}}}, {{\"reset\": {{...}}}})"
        )
    })?;
    let err = |e: crate::online::OnlineError| e.to_string();
    match req {
        Request::Observe(o) => {
            let observed = match (o.position, o.cell) {
                (Some(p), None) => planner.observe(&p, o.value).map_err(err)?,
                (None, Some(c)) => {
                    let cell = planner.cell_of(c).map_err(err)?;
                    planner.observe_cell(cell, o.value).map_err(err)?
                }
                _ => return Err("observe: give exactly one of `position` and `cell`".into()),
            };
            Ok(json!({ "observed": observed }))
        }
        Request::Plan(Empty {}) => Ok(json!({ "plan": planner.plan().map_err(err)? })),
        Request::Belief(b) => {
            let (mean, std) = planner.belief(&b.positions).map_err(err)?;
            Ok(json!({ "belief": { "mean": mean, "std": std } }))
        }
        Request::Info(Empty {}) => {
            let g = planner.grid();
            let start = planner.start_cell();
            Ok(json!({ "info": {
                "dims": g.dims,
                "origin": g.origin,
                "step": g.step,
                "actions": g.actions,
                "start_cell": g.coords(start),
                "start_position": g.point(start),
                "seed": planner.seed(),
                "samples": planner.records().len(),
                "budget": planner.budget(),
            }}))
        }
        Request::Reset(r) => {
            let seed = r.seed.unwrap_or(planner.seed());
            planner.reset(seed).map_err(err)?;
            Ok(json!({ "reset": { "seed": seed } }))
        }
    }
}

/// Serves requests from `input` until it ends, one reply line each on `output`.
pub fn serve(
    planner: &mut Planner,
    mut input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    let mut buf = Vec::new();
    loop {
        buf.clear();
        if input.read_until(b'\n', &mut buf)? == 0 {
            return Ok(());
        }
        let reply = match std::str::from_utf8(&buf) {
            Ok(line) if line.trim().is_empty() => continue,
            Ok(line) => handle(planner, line.trim()),
            Err(e) => json!({ "ok": false, "error": format!("bad request: not UTF-8 ({e})") }),
        };
        serde_json::to_writer(&mut output, &reply)?;
        output.write_all(b"\n")?;
        output.flush()?;
    }
}
