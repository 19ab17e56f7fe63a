//! Issue 14's cases, in process: every hostile or careless input of the audit is a clear
//! error naming the key (or works), results files cannot tear or mix, and costs are
//! bounded before any work.

use std::path::{Path, PathBuf};

use gpomcp::config::{Config, ConfigError};
use gpomcp::experiment::jsonl::{EpisodeLine, Header};
use gpomcp::experiment::merge;
use gpomcp::experiment::outdir::{self, Existing, OutDirError};
use gpomcp::experiment::results_file::{self, ResultsError, ResultsWriter};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A field config over `data` with extra `[environment]` lines.
fn field_config(dir: &Path, data: &str, env_extra: &str, gp_extra: &str) -> String {
    let _ = dir;
    format!(
        r#"
[environment]
kind = "field"
data = "{data}"
{env_extra}
[gp]
mean = 0.0
outputscale = 1.0
noise = 0.01
{gp_extra}
[episode]
steps = 10
total_simulations = 50
"#
    )
}

fn build(dir: &Path, text: &str) -> Result<Config, ConfigError> {
    Config::from_toml(text, &dir.join("c.toml"))
}

fn key_of(e: &ConfigError) -> &str {
    match e {
        ConfigError::Value { key, .. } => key,
        other => panic!("expected a key error, got {other}"),
    }
}

const SAMPLES: &[u8] = b"x,y,value\n0,0,1\n10,0,2\n0,10,3\n10,10,4\n";

#[test]
fn tiny_cells_and_far_samples_are_errors_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "s.csv", SAMPLES);
    // 1e-8 m cells: 10^9 cells per axis, which used to wrap the cell count to 0.
    let e = build(
        dir.path(),
        &field_config(dir.path(), "s.csv", "cell_size = 1e-8", "lengthscale = 3.0"),
    )
    .unwrap_err();
    assert_eq!(key_of(&e), "environment.cell_size", "{e}");
    assert!(e.to_string().contains("16777216"), "{e}");
    // A sample at x = 1e300.
    write(dir.path(), "far.csv", b"x,y,value\n0,0,1\n1e300,0,2\n");
    let e = build(
        dir.path(),
        &field_config(dir.path(), "far.csv", "", "lengthscale = 3.0"),
    )
    .unwrap_err();
    assert_eq!(key_of(&e), "environment.cell_size", "{e}");
    // cell_size = 0 blames cell_size (not raster_cell_size, which is not set).
    let e = build(
        dir.path(),
        &field_config(dir.path(), "s.csv", "cell_size = 0.0", "lengthscale = 3.0"),
    )
    .unwrap_err();
    assert_eq!(key_of(&e), "environment.cell_size", "{e}");
    // The sane case still builds: floor(10 / 3) + 1 = 4 cells per axis.
    let cfg = build(
        dir.path(),
        &field_config(dir.path(), "s.csv", "", "lengthscale = 3.0"),
    )
    .unwrap();
    assert_eq!(cfg.environment().unwrap().grid().dims, [4, 4, 1]);
}

/// A .npy file of `header` (padded to a multiple of 64 bytes) and `data`.
fn npy(header: &str, data: &[u8]) -> Vec<u8> {
    let mut h = header.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b.extend(data);
    b
}

#[test]
fn huge_npy_shapes_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    for fortran in ["False", "True"] {
        let header = format!(
            "{{'descr': '<f8', 'fortran_order': {fortran}, 'shape': (2147483648, 2147483648), }}"
        );
        let p = write(dir.path(), "big.npy", &npy(&header, &[]));
        let e = gpomcp::env::loaders::load_npy(&p, 1.0).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("big.npy") && (msg.contains("bytes") || msg.contains("overflow")),
            "{msg}"
        );
        // The same through a config.
        let e = build(
            dir.path(),
            &field_config(dir.path(), "big.npy", "", "lengthscale = 3.0"),
        )
        .unwrap_err();
        assert_eq!(key_of(&e), "environment.data", "{e}");
    }
    // A shape whose element count times 8 bytes overflows usize.
    let p = write(
        dir.path(),
        "wrap.npy",
        &npy(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904, 4), }",
            &[],
        ),
    );
    assert!(gpomcp::env::loaders::load_npy(&p, 1.0).is_err());
}

#[test]
fn gp_ground_truth_cost_is_refused_before_any_work_unless_raised() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "s.csv", SAMPLES);
    // 4096 × 4096 cells × 4² samples = 2.7e8: within the default limit, so lower it to
    // see the refusal without building 16M cells (a refusal must come first, and fast).
    let env = "cells = [4096, 4096, 1]\ninterpolation = \"gp\"";
    let text = field_config(dir.path(), "s.csv", env, "lengthscale = 3.0")
        + "[limits]\nmax_truth_cost = 1e8\n";
    let e = build(dir.path(), &text).unwrap_err();
    assert_eq!(key_of(&e), "environment", "{e}");
    let msg = e.to_string();
    // 16,777,216 × 4² = 268,435,456.
    assert!(
        msg.contains("2.684e8") && msg.contains("max_truth_cost"),
        "{msg}"
    );
    // Small enough with the default limit: 4 × 4 cells, GP ground truth at the samples
    // within noise of their values.
    let cfg = build(
        dir.path(),
        &field_config(
            dir.path(),
            "s.csv",
            "cell_size = 10.0\ninterpolation = \"gp\"",
            "lengthscale = 3.0",
        ),
    )
    .unwrap();
    let env = cfg.environment().unwrap();
    assert_eq!(env.grid().dims, [2, 2, 1]);
    // Parallel cells give the sequential numbers: the GP mean at each cell centre.
    let samples =
        gpomcp::env::loaders::load_scattered_csv(&dir.path().join("s.csv"), &Default::default())
            .unwrap();
    let mut gp = gpomcp::gp::Gp::new(cfg.hyperparams()).unwrap();
    for (p, v) in samples.points.iter().zip(&samples.values) {
        gp.push(*p, *v).unwrap();
    }
    for c in 0..4u32 {
        assert_eq!(
            env.truth(c).to_bits(),
            gp.mean(&env.grid().point(c)).to_bits()
        );
    }
    // A limit that is not a positive number is refused, naming it.
    let text = field_config(dir.path(), "s.csv", "", "lengthscale = 3.0")
        + "[limits]\nmax_truth_cost = -1.0\n";
    assert_eq!(
        key_of(&build(dir.path(), &text).unwrap_err()),
        "limits.max_truth_cost"
    );
}

fn dynamic_config(episode: &str, extra: &str) -> String {
    format!(
        "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[episode]\n{episode}\n{extra}"
    )
}

#[test]
fn the_episode_budget_is_bounded_unless_a_key_raises_it() {
    let dir = tempfile::tempdir().unwrap();
    let text = dynamic_config("steps = 200\ntotal_simulations = 4294967295", "");
    let e = build(dir.path(), &text).unwrap_err();
    assert_eq!(key_of(&e), "episode.total_simulations");
    // 200 × 4,294,967,295 = 858,993,459,000.
    assert!(e.to_string().contains("858993459000"), "{e}");
    assert!(e.to_string().contains("max_episode_budget"), "{e}");
    let raised = text + "[limits]\nmax_episode_budget = 1000000000000\n";
    let cfg = build(dir.path(), &raised).unwrap();
    // The raised limit is part of the config (and of its fingerprint)...
    assert!(cfg.to_toml().contains("max_episode_budget"));
    // ...while a config without [limits] serialises as before.
    let plain = build(
        dir.path(),
        &dynamic_config("steps = 20\ntotal_simulations = 100", ""),
    )
    .unwrap();
    assert!(!plain.to_toml().contains("limits"));
}

#[test]
fn fixed_size_lists_of_another_length_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscales = [1.0, 2.0, 3.0, 4.0]\nnoise = 0.1\n";
    let e = build(dir.path(), text).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("lengthscales") && msg.contains("exactly 3"),
        "{msg}"
    );
    let two = text.replace("3.0, 4.0", "").replace("2.0, ", "2.0");
    assert!(build(dir.path(), &two).is_err());
    let three = text.replace(", 4.0", "");
    build(dir.path(), &three).unwrap();
    write(dir.path(), "s.csv", SAMPLES);
    let e = build(
        dir.path(),
        &field_config(dir.path(), "s.csv", "start = [0, 0]", "lengthscale = 3.0"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("exactly 3"), "{e}");
}

#[test]
fn a_tiny_lengthscale_names_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "s.csv", SAMPLES);
    let text = field_config(
        dir.path(),
        "s.csv",
        "interpolation = \"gp\"",
        "lengthscale = 1e-200",
    );
    match build(dir.path(), &text) {
        Ok(cfg) => {
            // Accepted: then an episode must run or fail with an error, never panic.
            let _ = gpomcp::runner::run_episode(&cfg.build().unwrap(), 0);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("c.toml"), "{msg}");
            assert!(matches!(e, ConfigError::Value { .. }), "{msg}");
        }
    }
}

#[test]
fn a_raster_csv_with_a_byte_order_mark_loads() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "r.csv", "\u{feff}1,2\n3,4\n".as_bytes());
    let s = gpomcp::env::loaders::load_raster_csv(&p, 2.0).unwrap();
    let mut v = s.values.clone();
    v.sort_by(f64::total_cmp);
    assert_eq!(v, vec![1.0, 2.0, 3.0, 4.0]);
}

#[test]
fn an_overflowing_reward_is_an_error_naming_the_step() {
    use gpomcp::env::field::{GridSize, Interpolation, StaticField};
    let dir = tempfile::tempdir().unwrap();
    // Every value 1e307: the accumulated reward passes f64::MAX (1.8e308) at the 18th
    // sample (step 17, counting the start sample as step 0). A data file holding such
    // values is refused when it is loaded (beyond ±1e100, `limits::MAX_OBSERVED_VALUE`):
    // the episode's own guard is reached through a field built in process (as a library
    // user or the Python binding can).
    let mut csv = String::from("x,y,value\n");
    let mut points = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            csv.push_str(&format!("{},{},1e307\n", i * 3, j * 3));
            points.push([f64::from(i * 3), f64::from(j * 3), 0.0]);
        }
    }
    write(dir.path(), "big.csv", csv.as_bytes());
    let text = field_config(dir.path(), "big.csv", "", "lengthscale = 3.0").replace(
        "steps = 10\ntotal_simulations = 50",
        "steps = 30\ntotal_simulations = 60",
    );
    let e = build(dir.path(), &text).unwrap_err();
    assert_eq!(key_of(&e), "environment.data", "{e}");
    assert!(e.to_string().contains("big.csv"), "{e}");
    // The same episode over a field of small values, its ground truth replaced.
    write(dir.path(), "big.csv", csv.replace("1e307", "1").as_bytes());
    let cfg = build(dir.path(), &text).unwrap();
    let mut scenario = cfg.build().unwrap();
    let samples = gpomcp::env::loaders::Samples {
        values: vec![1e307; points.len()],
        points,
        three_d: false,
    };
    let field = StaticField::new(
        "big",
        &samples,
        GridSize::CellSize(1.0),
        None,
        Interpolation::Knn { k: 10 },
    )
    .unwrap();
    scenario.env = std::sync::Arc::new(field);
    let e = gpomcp::runner::run_episode(&scenario, 0).unwrap_err();
    match e {
        gpomcp::episode::EpisodeError::NonFiniteReward { step, .. } => assert_eq!(step, 17),
        other => panic!("expected NonFiniteReward, got {other}"),
    }
}

fn header(hash: &str, shard: &str, backend: Option<&str>, jobs: Option<u64>) -> Header {
    Header {
        format: "gpomcp-results".into(),
        config_hash: hash.into(),
        config: "cfg".into(),
        shard: shard.into(),
        backend: backend.map(String::from),
        precision: backend.map(|_| "f64".into()),
        jobs,
    }
}

fn line(key: &str, seed: u64, reward: f64) -> EpisodeLine {
    EpisodeLine {
        key: key.into(),
        alpha: None,
        beta: None,
        params: None,
        seed,
        accumulated_reward: reward,
        total_simulations: 10,
        planning_calls: 2,
        steps: 3,
        wall_seconds: 0.5,
        map_rmse: Some(0.1),
        map_mae: Some(0.05),
        max_found: None,
        regret: None,
        reward_curve: vec![1.0, 2.0, reward],
        simulation_curve: vec![0, 5, 10],
    }
}

fn write_file(path: &Path, h: &Header, lines: &[EpisodeLine]) {
    let (mut w, _) = ResultsWriter::open(path, h, false).unwrap();
    for l in lines {
        w.append(l).unwrap();
    }
}

#[test]
fn a_torn_interior_line_is_repaired_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.jsonl");
    let h = header("abc", "all", Some("cpu"), Some(4));
    let lines: Vec<EpisodeLine> = (0..4)
        .map(|s| line(&format!("seed={s}"), s, s as f64))
        .collect();
    write_file(&path, &h, &lines[..3]);
    // Tear line 3 (seed=1) in the middle and glue the next append to it, as a full disk
    // followed by a later write used to leave it.
    let text = std::fs::read_to_string(&path).unwrap();
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    let torn = rows[2][..rows[2].len() / 2].to_string();
    let glued = format!("{torn}{}", rows[3]);
    rows.splice(2..4, [glued]);
    std::fs::write(&path, rows.join("\n") + "\n").unwrap();
    let loaded = results_file::load(&path).unwrap();
    assert_eq!(loaded.damaged_line, Some(3));
    // seed=2's complete line, glued after the torn one, is kept; seed=1 is dropped.
    let keys: Vec<&str> = loaded.episodes.iter().map(|e| e.key.as_str()).collect();
    assert_eq!(keys, ["seed=0", "seed=2"]);
    // merge refuses a damaged file; resume repairs it and the lost episode can be re-run.
    let e = merge::merge(
        std::slice::from_ref(&path),
        &dir.path().join("m.jsonl"),
        true,
    )
    .unwrap_err();
    assert!(e.to_string().contains("--resume"), "{e}");
    let (mut w, done) = ResultsWriter::open(&path, &h, true).unwrap();
    assert_eq!(done.len(), 2);
    w.append(&lines[1]).unwrap();
    w.append(&lines[3]).unwrap();
    drop(w);
    let loaded = results_file::load(&path).unwrap();
    assert_eq!(loaded.damaged_line, None);
    assert_eq!(loaded.episodes.len(), 4);
    // Two damaged lines are more than a torn write: refused.
    let text = std::fs::read_to_string(&path).unwrap();
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    rows[1].truncate(10);
    rows[3].truncate(10);
    std::fs::write(&path, rows.join("\n") + "\n").unwrap();
    assert!(matches!(
        results_file::load(&path),
        Err(ResultsError::Corrupt { line: 4, .. })
    ));
}

#[test]
fn non_finite_numbers_never_reach_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.jsonl");
    let (mut w, _) = ResultsWriter::open(&path, &header("h", "all", None, None), false).unwrap();
    let e = w.append(&line("seed=0", 0, f64::INFINITY)).unwrap_err();
    assert!(e.to_string().contains("accumulated_reward"), "{e}");
    drop(w);
    assert!(!std::fs::read_to_string(&path).unwrap().contains("null"));
}

#[test]
fn resume_and_merge_refuse_another_backend() {
    let dir = tempfile::tempdir().unwrap();
    let cpu = dir.path().join("cpu.jsonl");
    let gpu = dir.path().join("gpu.jsonl");
    write_file(
        &cpu,
        &header("h", "0/2", Some("cpu"), Some(2)),
        &[line("seed=0", 0, 4.173)],
    );
    write_file(
        &gpu,
        &header("h", "1/2", Some("gpu"), Some(2)),
        &[line("seed=1", 1, 7.8)],
    );
    let e = ResultsWriter::open(&cpu, &header("h", "0/2", Some("gpu"), Some(2)), true)
        .err()
        .unwrap();
    assert!(matches!(e, ResultsError::BackendMismatch { .. }), "{e}");
    assert!(e.to_string().contains("cpu (f64)"), "{e}");
    let e = merge::merge(&[cpu.clone(), gpu], &dir.path().join("m.jsonl"), false).unwrap_err();
    assert!(matches!(e, ResultsError::BackendMismatch { .. }), "{e}");
}

#[test]
fn merge_reports_missing_jobs_and_refuses_an_incomplete_union() {
    let dir = tempfile::tempdir().unwrap();
    // 8 jobs; shard 0/2 holds 0, 2, 4, 6; shard 1/4 holds 1, 5: jobs 3 and 7 are in none.
    let s0 = dir.path().join("s0.jsonl");
    let s1 = dir.path().join("s1.jsonl");
    let k = |i: u64| line(&format!("job={i}"), i, i as f64);
    write_file(
        &s0,
        &header("h", "0/2", Some("cpu"), Some(8)),
        &[k(0), k(2), k(4), k(6)],
    );
    write_file(
        &s1,
        &header("h", "1/4", Some("cpu"), Some(8)),
        &[k(1), k(5)],
    );
    let out = dir.path().join("m.jsonl");
    let e = merge::merge(std::slice::from_ref(&s0), &out, false).unwrap_err();
    assert!(
        e.to_string().contains("4 of 8 jobs present, 4 missing"),
        "{e}"
    );
    let e = merge::merge(&[s0.clone(), s1.clone()], &out, false).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("6 of 8") && msg.contains("job indices 3, 7"),
        "{msg}"
    );
    assert!(!out.exists());
    // --partial merges them and says so in the header.
    let merged = merge::merge(&[s0.clone(), s1.clone()], &out, true).unwrap();
    assert_eq!(merged.episodes.len(), 6);
    assert_eq!(results_file::load(&out).unwrap().header.shard, "partial");
    // The library returns the note the CLI prints (it prints nothing itself).
    assert_eq!(merged.notes.len(), 1, "{:?}", merged.notes);
    assert!(
        merged.notes[0].starts_with("merge: partial: 6 of 8 jobs present (")
            && merged.notes[0].contains("job indices 3, 7"),
        "{:?}",
        merged.notes
    );
    // A shard that is itself unfinished is named.
    let s2 = dir.path().join("s2.jsonl");
    write_file(
        &s2,
        &header("h", "1/2", Some("cpu"), Some(8)),
        &[k(1), k(3)],
    );
    let msg = merge::merge(&[s0.clone(), s2.clone()], &out, false)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("shard 1/2") && msg.contains("has 2 of its 4"),
        "{msg}"
    );
    // Complete: 0/2 + a full 1/2.
    write_file(
        &dir.path().join("s3.jsonl"),
        &header("h", "1/2", Some("cpu"), Some(8)),
        &[k(1), k(3), k(5), k(7)],
    );
    let merged = merge::merge(&[s0, dir.path().join("s3.jsonl")], &out, false).unwrap();
    assert_eq!(merged.episodes.len(), 8);
    assert_eq!(results_file::load(&out).unwrap().header.shard, "merged");
    assert!(merged.notes.is_empty(), "{:?}", merged.notes);
}

fn sweep_files(dir: &Path, grid: &str, seeds: &str) -> PathBuf {
    write(
        dir,
        "base.toml",
        dynamic_config("steps = 6\ntotal_simulations = 30", "").as_bytes(),
    );
    write(
        dir,
        "sweep.toml",
        format!("base = \"base.toml\"\nseeds = {seeds}\n[grid]\n{grid}\n").as_bytes(),
    )
}

#[test]
fn duplicate_grid_values_and_seeds_are_refused_when_the_file_is_read() {
    use gpomcp::experiment::{grid::GridSearch, sweep::Sweep};
    let dir = tempfile::tempdir().unwrap();
    // 1 and 1.0 would make the same job key.
    let p = sweep_files(dir.path(), "\"reward.c\" = [1, 1.0]", "[0]");
    let e = Sweep::from_path(&p).unwrap_err();
    assert_eq!(key_of(&e), "grid.\"reward.c\"", "{e}");
    let p = sweep_files(dir.path(), "\"reward.c\" = [1.0, 2.0]", "[0, 0]");
    assert_eq!(key_of(&Sweep::from_path(&p).unwrap_err()), "seeds");
    let g = write(
        dir.path(),
        "grid.toml",
        b"[grid_search]\nbase = \"base.toml\"\nalpha = [1.0, 1.0]\nbeta = [1.0]\nseeds = [0]\n",
    );
    assert_eq!(
        key_of(&GridSearch::from_path(&g).unwrap_err()),
        "grid_search.alpha"
    );
    let g = write(
        dir.path(),
        "grid.toml",
        b"[grid_search]\nbase = \"base.toml\"\nalpha = [1.0]\nbeta = [1.0]\nseeds = [3, 3]\n",
    );
    assert_eq!(
        key_of(&GridSearch::from_path(&g).unwrap_err()),
        "grid_search.seeds"
    );
    // Too many jobs: refused before the job list is built.
    let many: Vec<String> = (0..1000).map(|i| format!("{i}.5")).collect();
    let grid = format!(
        "\"reward.c\" = [{0}]\n\"planner.gamma\" = [{1}]",
        many.join(", "),
        (1..=9)
            .map(|i| format!("0.{i}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let seeds = format!(
        "[{}]",
        (0..200)
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let p = sweep_files(dir.path(), &grid, &seeds);
    let e = Sweep::from_path(&p).unwrap_err();
    assert!(
        e.to_string().contains("exceeds the limit of 1000000"),
        "{e}"
    );
}

#[test]
fn a_second_writer_of_a_directory_is_refused_naming_the_holder() {
    use gpomcp::experiment::{grid::Shard, run::run_sweep, sweep::Sweep};
    let dir = tempfile::tempdir().unwrap();
    let p = sweep_files(dir.path(), "\"reward.c\" = [1.0]", "[0]");
    let sweep = Sweep::from_path(&p).unwrap();
    let out = dir.path().join("out");
    let held = outdir::lock(&out).unwrap();
    let e = run_sweep(
        &sweep,
        Shard::ALL,
        &out,
        true,
        gpomcp::runner::Execution {
            backend: gpomcp::rollout::BackendKind::Cpu,
            threads: 1,
            precision: Default::default(),
        },
        || {},
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("pid {}", std::process::id())),
        "{msg}"
    );
    assert!(!out.join("results.jsonl").exists());
    drop(held);
    let done = run_sweep(
        &sweep,
        Shard::ALL,
        &out,
        false,
        gpomcp::runner::Execution {
            backend: gpomcp::rollout::BackendKind::Cpu,
            threads: 1,
            precision: Default::default(),
        },
        || {},
    )
    .unwrap();
    assert_eq!(done.ran, 1);
    let h = results_file::load(&out.join("results.jsonl"))
        .unwrap()
        .header;
    assert_eq!(
        (h.backend.as_deref(), h.precision.as_deref(), h.jobs),
        (Some("cpu"), Some("f64"), Some(1))
    );
    // --threads past the limit: an error, not a 100,000-thread pool.
    let e = run_sweep(
        &sweep,
        Shard::ALL,
        &out,
        true,
        gpomcp::runner::Execution {
            backend: gpomcp::rollout::BackendKind::Cpu,
            threads: 100_000,
            precision: Default::default(),
        },
        || {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("--threads"), "{e}");
}

#[test]
fn run_out_into_earlier_results_needs_resume_or_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // Empty or missing: fine.
    assert!(
        outdir::prepare_run(&out, Existing::Refuse, "cfg", &[0, 1], true)
            .unwrap()
            .is_empty()
    );
    let cfg = build(
        dir.path(),
        &dynamic_config("steps = 5\ntotal_simulations = 20", ""),
    )
    .unwrap();
    let r = gpomcp::runner::run_episode(&cfg.build().unwrap(), 1).unwrap();
    gpomcp::episode_files::write_episode(&out.join("seed-1"), &r).unwrap();
    let toml = cfg.to_toml();
    match outdir::prepare_run(&out, Existing::Refuse, &toml, &[0, 1], true) {
        Err(OutDirError::NotEmpty { found, .. }) => assert_eq!(found, "seed-1"),
        other => panic!("expected NotEmpty, got {other:?}"),
    }
    // --resume keeps seed 1 (same config and seed) and runs seed 0.
    let kept = outdir::prepare_run(&out, Existing::Resume, &toml, &[0, 1], true).unwrap();
    assert_eq!(kept.len(), 1);
    assert_eq!(kept[0], r.summary);
    // ...but not under another config.
    assert!(matches!(
        outdir::prepare_run(&out, Existing::Resume, "other", &[0, 1], true),
        Err(OutDirError::Mismatch { .. })
    ));
    // --force clears gpomcp's files, and refuses to touch anyone else's.
    write(&out, "notes.txt", b"mine");
    assert!(matches!(
        outdir::prepare_run(&out, Existing::Force, &toml, &[0, 1], true),
        Err(OutDirError::Foreign { .. })
    ));
    std::fs::remove_file(out.join("notes.txt")).unwrap();
    outdir::prepare_run(&out, Existing::Force, &toml, &[0, 1], true).unwrap();
    assert!(!out.join("seed-1").exists());
}

#[test]
fn atomic_writes_leave_no_temporary_file_behind() {
    let dir = tempfile::tempdir().unwrap();
    // The rename fails: the target is a non-empty directory.
    let target = dir.path().join("summary.json");
    std::fs::create_dir(&target).unwrap();
    write(&target, "x", b"x");
    assert!(gpomcp::episode_files::write_atomic(&target, b"{}").is_err());
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["summary.json"]);
    // A good write leaves only its file.
    let ok = dir.path().join("a.json");
    gpomcp::episode_files::write_atomic(&ok, b"{}").unwrap();
    assert_eq!(std::fs::read(&ok).unwrap(), b"{}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

/// Through the binary: the CLI's flags are checked before any work.
fn gpomcp(args: &[&str]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_seed_ranges_and_threads_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    for seeds in ["0..10000000000", "0..18446744073709551615"] {
        let (ok, err) = gpomcp(&["run", "--seeds", seeds, "--out", o]);
        assert!(!ok);
        assert!(
            err.contains("--seeds") && err.contains("limit of 100000"),
            "{err}"
        );
    }
    let (ok, err) = gpomcp(&["run", "--threads", "100000", "--out", o]);
    assert!(!ok);
    assert!(err.contains("--threads") && err.contains("1024"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn cli_run_into_earlier_results_needs_resume_or_force() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "short.toml",
        dynamic_config("steps = 6\ntotal_simulations = 30", "").as_bytes(),
    );
    let c = cfg.to_str().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    let (ok, err) = gpomcp(&["run", "--config", c, "--seeds", "0..2", "--out", o]);
    assert!(ok, "{err}");
    let first = std::fs::read_to_string(out.join("seed-1/summary.json")).unwrap();
    let (ok, err) = gpomcp(&["run", "--config", c, "--seeds", "0..3", "--out", o]);
    assert!(!ok);
    assert!(err.contains("--resume") && err.contains("--force"), "{err}");
    // --resume keeps seeds 0 and 1 (their files untouched) and runs seed 2.
    let (ok, err) = gpomcp(&[
        "run", "--config", c, "--seeds", "0..3", "--out", o, "--resume",
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("2 finished seed(s) kept, 1 to run"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("seed-1/summary.json")).unwrap(),
        first
    );
    let agg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(agg["seeds"], serde_json::json!([0, 1, 2]));
    // --force starts afresh: seed 2 is gone after a run of seeds 0..2.
    let (ok, err) = gpomcp(&[
        "run", "--config", c, "--seeds", "0..2", "--out", o, "--force",
    ]);
    assert!(ok, "{err}");
    assert!(!out.join("seed-2").exists());
    let (ok, _) = gpomcp(&["run", "--config", c, "--out", o, "--resume", "--force"]);
    assert!(!ok, "clap refuses both");
}

// Issue 25's cases, one file per theme.
mod bounds;
mod files;
mod messages;
mod serve;
mod sweep;
