//! Fleets (`[fleet]`): no two robots end a step in one cell and none enters a blocked
//! cell, on every planner and both coordinations; every move is one the grid allows from
//! the robot's previous cell; a batch of fleet episodes equals each alone; the CPU and
//! (f64) GPU backends give the same fleet trajectories; one robot is the old episode; bad
//! `[fleet]` values are errors naming the key.

use std::collections::HashSet;

use gpomcp::config::Config;
use gpomcp::episode::EpisodeResult;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::BackendKind;
use gpomcp::runner::lockstep::run_lockstep;
use gpomcp::runner::{run_episode, run_episode_with, run_episodes, Execution, Job};
use gpomcp::scenario::Scenario;

use super::common::{self, small_with};

/// The small config (the dynamic function) shortened to `steps` steps, with `[fleet]` and
/// planner lines given as dotted keys.
fn fleet(steps: u32, lines: &str) -> Config {
    small_with(&format!(
        "\"episode.steps\" = {steps}\n\"episode.total_simulations\" = {}\n{lines}",
        steps * 12
    ))
}

/// Adjacent starts around the dynamic function's start (25, 25): the robots aim at each
/// other's cells often, so the yield rule is exercised.
const TIGHT: &str = "[[25, 25, 0], [26, 25, 0], [25, 26, 0], [26, 26, 0]]";

/// Checks one fleet episode's records: `robots` rows per step in robot order, distinct
/// cells at every step, every move the grid's transition of the recorded action from the
/// robot's previous cell (a yield is action 0, "stay"), and no blocked cell.
fn check_fleet(s: &Scenario, r: &EpisodeResult, robots: usize, what: &str) -> u32 {
    let grid = s.env.grid();
    assert_eq!(r.records.len(), robots * s.steps as usize, "{what}");
    let mut last = vec![None; robots];
    for (step, rows) in r.records.chunks(robots).enumerate() {
        let mut cells = HashSet::new();
        for (k, rec) in rows.iter().enumerate() {
            assert_eq!(
                (rec.step as usize, rec.robot),
                (step, Some(k as u32)),
                "{what}"
            );
            let cell = grid.cell([rec.ix, rec.iy, rec.iz]);
            assert!(
                cells.insert(cell),
                "{what}: two robots end step {step} in ({}, {}, {})",
                rec.ix,
                rec.iy,
                rec.iz
            );
            assert!(
                !grid.is_blocked(cell),
                "{what}: step {step} in a blocked cell"
            );
            if let Some(prev) = last[k] {
                let a = rec
                    .action
                    .expect("every step after the first has an action");
                assert_eq!(grid.transition(prev, a as usize), cell, "{what}: robot {k}");
            }
            last[k] = Some(cell);
        }
    }
    let f = r.summary.fleet.as_ref().expect("a fleet's summary");
    assert_eq!(f.per_robot.len(), robots, "{what}");
    let sum: f64 = f.per_robot.iter().map(|p| p.accumulated_reward).sum();
    assert!((sum - r.summary.accumulated_reward).abs() < 1e-9, "{what}");
    f.per_robot.iter().map(|p| p.yielded_moves).sum()
}

#[test]
fn no_two_robots_end_a_step_in_one_cell_over_100_episodes() {
    let mut scenarios = Vec::new();
    for kind in ["pomcp", "greedy", "random_walk", "lawnmower"] {
        for coordination in ["sequential", "independent"] {
            for robots in [2usize, 4] {
                let starts: Vec<&str> = TIGHT.trim_matches(['[', ']']).split("], [").collect();
                let starts = format!("[[{}]]", starts[..robots].join("], ["));
                let cfg = fleet(
                    10,
                    &format!(
                        "\"planner.kind\" = \"{kind}\"\n\"fleet.robots\" = {robots}\n\"fleet.coordination\" = \"{coordination}\"\n\"fleet.starts\" = {starts}"
                    ),
                );
                let what = format!("{kind}/{coordination}/{robots}");
                scenarios.push((what, robots, cfg.build().unwrap()));
            }
        }
    }
    // 16 configurations × 7 seeds = 112 episodes.
    let jobs: Vec<Job> = scenarios
        .iter()
        .flat_map(|(_, _, s)| (0..7).map(move |seed| Job { scenario: s, seed }))
        .collect();
    let exec = Execution {
        backend: BackendKind::Cpu,
        threads: 0,
        ..Execution::default()
    };
    let ran = run_episodes(&jobs, exec, |_, _| {}, |_, _| {}).unwrap();
    let mut yields = 0;
    for (i, r) in ran.results.iter().enumerate() {
        let (what, robots, s) = &scenarios[i / 7];
        yields += check_fleet(s, r, *robots, &format!("{what}, seed {}", i % 7));
    }
    assert!(yields > 0, "the tight starts make some robot yield");
}

#[test]
fn no_robot_of_a_fleet_enters_a_blocked_cell() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ["pomcp", "greedy", "random_walk", "lawnmower"] {
        for coordination in ["sequential", "independent"] {
            let extra = format!(
                "[planner]\nkind = \"{kind}\"\n[fleet]\nrobots = 3\ncoordination = \"{coordination}\""
            );
            let cfg = super::obstacles::lake_field(dir.path(), &extra);
            let s = cfg.build().unwrap();
            for seed in 0..4 {
                let r = run_episode(&s, seed).unwrap();
                check_fleet(
                    &s,
                    &r,
                    3,
                    &format!("lake {kind}/{coordination}, seed {seed}"),
                );
            }
        }
    }
}

/// The lawnmower's strips: the 16-row lake split in 3 bands (rows 0..5, 5..10, 10..16);
/// each robot, once in its band, never leaves it.
#[test]
fn the_lawnmower_robots_sweep_their_own_strips() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "[planner]\nkind = \"lawnmower\"\n[fleet]\nrobots = 3";
    let s = super::obstacles::lake_field(dir.path(), extra)
        .build()
        .unwrap();
    let r = run_episode(&s, 0).unwrap();
    for (robot, (lo, hi)) in [(0u32, (0, 5)), (1, (5, 10)), (2, (10, 16))] {
        let ys: Vec<u32> = r
            .records
            .iter()
            .filter(|x| x.robot == Some(robot))
            .map(|x| x.iy)
            .collect();
        let entered = ys.iter().position(|y| (lo..hi).contains(y));
        let entered = entered.unwrap_or_else(|| panic!("robot {robot} reaches its strip"));
        assert!(
            ys[entered..].iter().all(|y| (lo..hi).contains(y)),
            "robot {robot}: {ys:?}"
        );
    }
}

/// One row of a fingerprint: robot, cell, the value's bits, simulations so far, tests.
type Row = (Option<u32>, u32, u32, u32, u64, u64, String);

/// The trajectory and numbers of a fleet episode, without wall-clock fields.
fn fingerprint(r: &EpisodeResult) -> Vec<Row> {
    r.records
        .iter()
        .map(|s| {
            let c = (s.robot, s.ix, s.iy, s.iz, s.value.to_bits());
            (
                c.0,
                c.1,
                c.2,
                c.3,
                c.4,
                s.total_simulations,
                s.commit_tests.clone(),
            )
        })
        .collect()
}

fn mixed_scenarios() -> Vec<Scenario> {
    let commit = "\"planner.commitment\" = { kind = \"ttest\", p = 0.05 }";
    [
        "\"fleet.robots\" = 3".to_string(),
        format!("\"fleet.robots\" = 3\n{commit}"),
        "\"fleet.robots\" = 2\n\"fleet.coordination\" = \"independent\"".to_string(),
        "\"fleet.robots\" = 4\n\"planner.kind\" = \"greedy\"".to_string(),
        String::new(),
    ]
    .iter()
    .map(|l| fleet(12, l).build().unwrap())
    .collect()
}

#[test]
fn a_batch_of_fleet_episodes_equals_each_alone() {
    let scenarios = mixed_scenarios();
    let jobs: Vec<Job> = (0..10u64)
        .map(|i| Job {
            scenario: &scenarios[i as usize % scenarios.len()],
            seed: i / 3,
        })
        .collect();
    let batch = run_lockstep(&jobs, &mut CpuBackend::new(1), |_, _| {}).unwrap();
    let mut be = CpuBackend::new(1);
    for (i, job) in jobs.iter().enumerate() {
        let alone = run_episode_with(job.scenario, job.seed, &mut be, |_| {}).unwrap();
        assert_eq!(fingerprint(&batch[i]), fingerprint(&alone), "job {i}");
        assert_eq!(batch[i].summary.fleet, alone.summary.fleet, "job {i}");
    }
}

#[test]
fn fleets_commit_per_robot() {
    let s = &mixed_scenarios()[1];
    let r = run_episode(s, 1).unwrap();
    let f = r.summary.fleet.as_ref().unwrap();
    // Each robot's calls are its own: the distinct calls its rows name, numbered from 0.
    for p in &f.per_robot {
        let calls: HashSet<u32> = r
            .records
            .iter()
            .filter(|x| x.robot == Some(p.robot))
            .filter_map(|x| x.planning_call)
            .collect();
        assert_eq!(calls, (0..p.planning_calls).collect(), "robot {}", p.robot);
    }
    let counted: u32 = r.summary.commitment_counts.values().sum();
    assert_eq!(counted, r.summary.planning_calls);
    check_fleet(s, &r, 3, "ttest fleet");
}

#[test]
fn cpu_and_gpu_give_the_same_fleet_trajectories() {
    let scenarios = mixed_scenarios();
    let max = scenarios
        .iter()
        .map(|s| s.max_belief_samples())
        .max()
        .unwrap();
    let Some(mut gpu) = common::gpu_or_skip(max, 24) else {
        return;
    };
    if gpu.precision() != gpomcp::rollout::gpu::Precision::F64 {
        eprintln!("SKIPPED: the adapter has no f64");
        return;
    }
    for (k, s) in scenarios.iter().enumerate().take(4) {
        let cpu = run_episode(s, 2).unwrap();
        let g = run_episode_with(s, 2, &mut gpu, |_| {}).unwrap();
        assert_eq!(fingerprint(&cpu), fingerprint(&g), "scenario {k}");
    }
}

#[test]
fn one_robot_is_the_single_robot_episode() {
    let plain = small_with("");
    let one = small_with("\"fleet.robots\" = 1");
    let alone = small_with("\"fleet.robots\" = 1\n\"fleet.coordination\" = \"independent\"");
    let at = small_with("\"fleet.robots\" = 1\n\"fleet.starts\" = [[25, 25, 0]]");
    let base = run_episode(&plain.build().unwrap(), 3).unwrap();
    let cases = [
        ("robots = 1", &one),
        ("independent", &alone),
        ("start named", &at),
    ];
    for (what, cfg) in cases {
        let r = run_episode(&cfg.build().unwrap(), 3).unwrap();
        assert_eq!(fingerprint(&r), fingerprint(&base), "{what}");
        assert!(r.records.iter().all(|x| x.robot.is_none()), "{what}");
        assert_eq!(r.summary.fleet, None, "{what}");
    }
    // The default section is not written back: the summary's config is the old one.
    assert_eq!(one.to_toml(), plain.to_toml());
    let csv = gpomcp::episode_files::steps_csv(&base);
    let header = String::from_utf8(csv).unwrap();
    assert!(!header.lines().next().unwrap().contains("robot"));
}

#[test]
fn sequential_robots_plan_against_their_teammates_choices() {
    // Robot 0 plans first on the shared belief under either coordination, so its first
    // step is the same; the later robots see robot 0's choice only under `sequential`,
    // which must change some robot's trajectory over these seeds.
    let seq = fleet(12, "\"fleet.robots\" = 3").build().unwrap();
    let ind = fleet(
        12,
        "\"fleet.robots\" = 3\n\"fleet.coordination\" = \"independent\"",
    )
    .build()
    .unwrap();
    let mut differ = 0;
    for seed in 0..6 {
        let (a, b) = (
            run_episode(&seq, seed).unwrap(),
            run_episode(&ind, seed).unwrap(),
        );
        assert_eq!(fingerprint(&a)[..4], fingerprint(&b)[..4], "seed {seed}");
        differ += usize::from(fingerprint(&a) != fingerprint(&b));
    }
    assert!(differ > 0);
}

fn config_err(fleet_lines: &str) -> String {
    let text = format!(
        "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[episode]\nsteps = 10\ntotal_simulations = 100\n[fleet]\n{fleet_lines}\n"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.toml");
    std::fs::write(&path, text).unwrap();
    match Config::from_path(&path).and_then(|c| c.build().map(|_| ())) {
        Ok(()) => panic!("{fleet_lines}: accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_fleet_values_are_errors_naming_the_key() {
    for (lines, key, words) in [
        ("robots = 0", "fleet.robots", "between 1 and 64"),
        ("robots = 65", "fleet.robots", "between 1 and 64"),
        (
            "robots = 2\nstarts = [[1, 1, 0]]",
            "fleet.starts",
            "one [ix, iy, iz] per robot",
        ),
        (
            "robots = 2\nstarts = [[1, 1, 0], [2, 2]]",
            "fleet.starts[1]",
            "got 2 numbers",
        ),
        (
            "robots = 2\nstarts = [[1, 1, 0], [50, 2, 0]]",
            "fleet.starts[1]",
            "off the grid",
        ),
        (
            "robots = 2\nstarts = [[1, 1, 0], [1, 1, 0]]",
            "fleet.starts[1]",
            "robot 0's start",
        ),
        (
            "robots = 2\nstarts = [[1, 1, 0], [2, 2, 3]]",
            "fleet.starts[1]",
            "time slice",
        ),
        (
            "robots = 2\ncoordination = \"greedy\"",
            "coordination",
            "unknown variant",
        ),
        ("robots = 2\nrobot = 3", "robot", "unknown field"),
        ("robots = -1", "robots", "invalid value"),
        // One robot's 10 × 100 = 1,000 is within a limit of 50,000; 64 robots' 64,000 are not.
        (
            "robots = 64\n[limits]\nmax_episode_budget = 50000",
            "fleet.robots",
            "64 × 1000 = 64000",
        ),
    ] {
        let e = config_err(lines);
        assert!(e.contains(key) && e.contains(words), "{lines}: {e}");
        assert!(e.contains("f.toml"), "{lines}: {e}");
    }
}

#[test]
fn a_fleet_run_writes_a_robot_column_and_fleet_totals() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("f.toml");
    let text = std::fs::read_to_string(common::repo("configs/test-small.toml")).unwrap();
    std::fs::write(&cfg, format!("{text}\n[fleet]\nrobots = 2\n")).unwrap();
    let out = dir.path().join("out");
    let st = common::gpomcp()
        .args(["run", "--config", cfg.to_str().unwrap(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let steps = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    let mut lines = steps.lines();
    assert!(lines.next().unwrap().ends_with(",truth,robot"));
    assert_eq!(lines.count(), 2 * 25);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["fleet"]["robots"], 2);
    assert_eq!(
        summary["fleet"]["per_robot"][1]["start"],
        serde_json::json!([27, 25, 0])
    );
}

/// A record without its wall-clock field and its ground truth (a live caller gives only
/// its measurement; without sensor noise the episode's truth is its value).
fn strip(r: &gpomcp::episode::StepRecord) -> gpomcp::episode::StepRecord {
    assert!(r.truth.is_none() || r.truth == Some(r.value), "{r:?}");
    gpomcp::episode::StepRecord {
        planning_seconds: 0.0,
        truth: None,
        ..r.clone()
    }
}

/// A fleet played through the live planner in a fleet episode's order — every robot's
/// start sample, then each step every robot's `plan` in robot order and every robot's
/// `observe` in robot order — sampling the ground truth.
fn live_fleet(cfg: &Config, seed: u64) -> gpomcp::live::planner::Planner {
    use gpomcp::live::planner::{OnlineError, Planner};
    let mut p = Planner::new(cfg, seed).unwrap();
    let n = p.robots();
    let starts = p.start_cells().to_vec();
    for (r, &c) in starts.iter().enumerate() {
        p.observe_robot_cell(Some(r as u32), c, p.truth(c)).unwrap();
    }
    loop {
        let mut plans = Vec::new();
        for r in 0..n {
            match p.plan_robot(Some(r), None) {
                Ok(plan) => plans.push(plan),
                Err(OnlineError::BudgetSpent(_)) => return p,
                Err(e) => panic!("robot {r}: {e}"),
            }
        }
        for (r, plan) in plans.iter().enumerate() {
            let cell = p.cell_at(&plan.position).unwrap();
            let o = p
                .observe_robot_cell(Some(r as u32), cell, p.truth(cell))
                .unwrap();
            assert!(o.planned);
        }
    }
}

#[test]
fn a_live_fleet_on_the_ground_truth_is_the_fleet_episode_bit_for_bit() {
    let commit = "\"planner.commitment\" = { kind = \"ttest\", p = 0.1 }";
    let fixed = "\"planner.commitment\" = { kind = \"fixed\", k = 3 }";
    let tight = "[[25, 25, 0], [26, 25, 0], [25, 26, 0]]";
    let (mut yields, mut multi) = (0, false);
    for (lines, seed) in [
        (format!("\"fleet.robots\" = 3\n{commit}"), 0),
        (format!("\"fleet.robots\" = 3\n\"fleet.starts\" = {tight}\n{fixed}"), 1),
        (format!("\"fleet.robots\" = 3\n\"fleet.starts\" = {tight}\n\"fleet.coordination\" = \"independent\""), 2),
        ("\"fleet.robots\" = 2\n\"planner.kind\" = \"greedy\"".to_string(), 3),
        ("\"fleet.robots\" = 2\n\"planner.kind\" = \"lawnmower\"".to_string(), 3),
    ] {
        let cfg = fleet(15, &lines);
        let reference = run_episode(&cfg.build().unwrap(), seed).unwrap();
        let live = live_fleet(&cfg, seed);
        let a: Vec<_> = reference.records.iter().map(strip).collect();
        let b: Vec<_> = live.records().iter().map(strip).collect();
        assert_eq!(a.len(), b.len(), "{lines}");
        assert_eq!(a, b, "{lines}");
        let f = reference.summary.fleet.as_ref().unwrap();
        yields += f.per_robot.iter().map(|p| p.yielded_moves).sum::<u32>();
        multi |= reference.summary.commitment_counts.keys().any(|&k| k > 1);
    }
    // The cases exercise the yield rule and multi-step commitments.
    assert!(
        yields > 0 && multi,
        "yields {yields}, multi-step commitment {multi}"
    );
}

#[test]
fn a_live_fleet_needs_the_robot_and_a_single_robot_is_robot_0() {
    use gpomcp::live::planner::Planner;
    let mut p = Planner::new(&fleet(10, "\"fleet.robots\" = 2"), 0).unwrap();
    let c = p.start_cells()[0];
    let e = p.observe_cell(c, 0.1).unwrap_err().to_string();
    assert!(
        e.contains("fleet of 2 robots") && e.contains("robot"),
        "{e}"
    );
    let e = p
        .observe_robot_cell(Some(2), c, 0.1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("robots 0 to 1"), "{e}");
    let e = p.plan_robot(Some(1), None).unwrap_err().to_string();
    assert!(e.contains("no observation"), "{e}");
    let mut one = Planner::new(&fleet(10, ""), 0).unwrap();
    let e = one.plan_robot(Some(1), None).unwrap_err().to_string();
    assert!(e.contains("drives one robot"), "{e}");
    let c = one.start_cell();
    one.observe_robot_cell(Some(0), c, 0.1).unwrap();
    assert!(one.plan_robot(Some(0), None).is_ok());
}

#[test]
fn a_served_fleet_on_the_ground_truth_retraces_the_episode() {
    use std::io::{BufRead, BufReader, Write};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fleet.toml");
    let text = std::fs::read_to_string(common::repo("configs/test-small.toml")).unwrap();
    let text = text.replace(
        "steps = 25\ntotal_simulations = 500",
        "steps = 12\ntotal_simulations = 144",
    );
    std::fs::write(&path, format!("{text}\n[fleet]\nrobots = 3\n")).unwrap();
    let cfg = Config::from_path(&path).unwrap();
    let reference = run_episode(&cfg.build().unwrap(), 4).unwrap();
    let mut child = common::gpomcp()
        .args(["serve", "--stdio", "--seed", "4", "--config"])
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut stdin = child.stdin.take().unwrap();
    let mut ask = |line: serde_json::Value| -> serde_json::Value {
        writeln!(stdin, "{line}").unwrap();
        let mut reply = String::new();
        out.read_line(&mut reply).unwrap();
        serde_json::from_str(&reply).unwrap()
    };
    let truth = |c: &serde_json::Value| {
        let c: [u32; 3] = serde_json::from_value(c.clone()).unwrap();
        cfg.build()
            .unwrap()
            .env
            .truth(cfg.build().unwrap().env.grid().cell(c))
    };
    let info = ask(serde_json::json!({"info": {}}));
    assert_eq!(info["info"]["robots"], 3, "{info}");
    let starts = info["info"]["start_cells"].as_array().unwrap().clone();
    let r = ask(serde_json::json!({"plan": {}}));
    assert!(r["error"].as_str().unwrap().contains("robot"), "{r}");
    let mut cells = Vec::new();
    for (k, c) in starts.iter().enumerate() {
        let o = ask(serde_json::json!({"observe": {"cell": c, "value": truth(c), "robot": k}}));
        assert_eq!(o["ok"], true, "{o}");
        cells.push(c.clone());
    }
    'episode: loop {
        let mut targets = Vec::new();
        for k in 0..3 {
            let p = ask(serde_json::json!({"plan": {"robot": k}}));
            if p["ok"] == false {
                assert!(p["error"].as_str().unwrap().contains("budget"), "{p}");
                break 'episode;
            }
            targets.push(p["plan"]["cell"].clone());
        }
        for (k, c) in targets.iter().enumerate() {
            let o = ask(serde_json::json!({"observe": {"cell": c, "value": truth(c), "robot": k}}));
            assert_eq!(o["observed"]["planned"], true, "{o}");
            cells.push(c.clone());
        }
    }
    let expected: Vec<serde_json::Value> = reference
        .records
        .iter()
        .map(|r| serde_json::json!([r.ix, r.iy, r.iz]))
        .collect();
    assert_eq!(cells, expected);
    drop(stdin);
    assert!(child.wait().unwrap().success());
}
