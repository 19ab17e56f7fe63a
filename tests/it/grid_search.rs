//! Grid search: sharding, crash safety (kill + resume), cut-short lines, merging.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gpomcp::experiment::grid::{GridSearch, Shard};
use gpomcp::experiment::jsonl::EpisodeLine;
use gpomcp::experiment::results_file::load;

fn gpomcp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A small search: alpha, beta ∈ {1, 2, 3} × seeds {0, 1} = 18 short episodes.
fn small_search(dir: &Path) -> PathBuf {
    search_of(dir, 40, 1200)
}

/// The same grid with episodes of `steps` steps and `rollouts` simulations.
fn search_of(dir: &Path, steps: u32, rollouts: u32) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        r#"
backend = "cpu"
[environment]
kind = "dynamic"
[gp]
mean = 0.02
outputscale = 0.03
lengthscale = 4.0
noise = 0.003
[episode]
steps = STEPS
total_simulations = ROLLOUTS
"#
        .replace("STEPS", &steps.to_string())
        .replace("ROLLOUTS", &rollouts.to_string()),
    )
    .unwrap();
    let p = dir.join("grid.toml");
    std::fs::write(
        &p,
        "[grid_search]\nbase = \"base.toml\"\nalpha = [1.0, 2.0, 3.0]\nbeta = [1.0, 2.0, 3.0]\nseeds = [0, 1]\n",
    )
    .unwrap();
    // The same number of jobs as a sweep over two other keys (3 x 3 x 2 seeds).
    std::fs::write(
        dir.join("sweep.toml"),
        "base = \"base.toml\"\nseeds = [0, 1]\n[grid]\n\"reward.c\" = [1.0, 3.0, 10.0]\n\"planner.gamma\" = [0.6, 0.7, 0.8]\n",
    )
    .unwrap();
    p
}

/// Both commands behind one implementation: (command, its file) for the grid search and
/// for a sweep, which every crash-safety test runs alike.
fn both(grid: &Path) -> [(&'static str, PathBuf); 2] {
    [
        ("grid-search", grid.to_path_buf()),
        ("sweep", grid.with_file_name("sweep.toml")),
    ]
}

fn run(args: &[&str]) -> std::process::Output {
    let out = gpomcp().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "gpomcp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Episodes without their wall time, by key.
fn numbers(path: &Path) -> Vec<(String, u64, u64, Vec<u64>)> {
    let mut v: Vec<_> = load(path)
        .unwrap()
        .episodes
        .into_iter()
        .map(|e: EpisodeLine| {
            (
                e.key,
                e.accumulated_reward.to_bits(),
                e.total_simulations,
                e.reward_curve.iter().map(|r| r.to_bits()).collect(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn shards_partition_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let search = GridSearch::from_path(&small_search(dir.path())).unwrap();
    let all: Vec<usize> = search.jobs().unwrap().iter().map(|j| j.index).collect();
    assert_eq!(all.len(), 18);
    for n in [1usize, 2, 3, 5, 7, 18, 25] {
        let mut seen = vec![0u32; all.len()];
        for i in 0..n {
            let s = Shard::parse(&format!("{i}/{n}")).unwrap();
            for j in search.jobs().unwrap() {
                if s.contains(j.index) {
                    seen[j.index] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "N = {n}: {seen:?}");
    }
    assert!(Shard::parse("3/3").is_err());
    assert!(Shard::parse("1/0").is_err());
    assert!(Shard::parse("x").is_err());
}

#[test]
fn a_killed_search_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    // Episodes long enough (120 steps × 50 simulations) that the search is still running
    // when the fourth line appears, on any machine.
    let grid = search_of(dir.path(), 120, 6000);
    for (cmd, file) in both(&grid) {
        killed_and_resumed(cmd, &file, &dir.path().join(cmd));
    }
}

fn killed_and_resumed(cmd: &str, file: &Path, dir: &Path) {
    let g = file.to_str().unwrap();
    let full = dir.join("full");
    run(&[
        cmd,
        "--config",
        g,
        "--out",
        full.to_str().unwrap(),
        "--threads",
        "1",
    ]);
    let full_numbers = numbers(&full.join("results.jsonl"));
    assert_eq!(full_numbers.len(), 18);

    let cut = dir.join("cut");
    let results = cut.join("results.jsonl");
    let mut child = gpomcp()
        .args([
            cmd,
            "--config",
            g,
            "--out",
            cut.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once a few episodes are on disk.
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read_to_string(&results)
            .map(|s| s.lines().count())
            .unwrap_or(0);
        if lines >= 4 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the search never wrote results"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the search finished before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = load(&results).unwrap().episodes.len();
    assert!(
        (3..18).contains(&partial),
        "killed after {partial} episodes"
    );

    // Without --resume an existing results file is refused, not overwritten.
    let out = gpomcp()
        .args([cmd, "--config", g, "--out", cut.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));

    let out = run(&[
        cmd,
        "--config",
        g,
        "--out",
        cut.to_str().unwrap(),
        "--resume",
        "--threads",
        "1",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!("({} run now", 18 - partial)),
        "{stdout}"
    );
    assert_eq!(
        numbers(&results),
        full_numbers,
        "resumed results differ from the uninterrupted run"
    );
}

#[test]
fn a_cut_short_last_line_is_rerun_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    let grid = small_search(dir.path());
    for (cmd, file) in both(&grid) {
        cut_short_and_resumed(cmd, &file, &dir.path().join(cmd));
    }
}

fn cut_short_and_resumed(cmd: &str, file: &Path, dir: &Path) {
    let g = file.to_str().unwrap();
    let out = dir.join("r");
    run(&[cmd, "--config", g, "--out", out.to_str().unwrap()]);
    let path = out.join("results.jsonl");
    let full = numbers(&path);
    // Power loss: the last line is half written.
    let text = std::fs::read_to_string(&path).unwrap();
    let body = text.trim_end_matches('\n');
    let last_start = body.rfind('\n').unwrap() + 1;
    let cut = &text[..last_start + (body.len() - last_start) / 2];
    std::fs::write(&path, cut).unwrap();
    let loaded = load(&path).unwrap();
    assert!(loaded.truncated_tail);
    assert_eq!(loaded.episodes.len(), 17);
    let o = run(&[
        cmd,
        "--config",
        g,
        "--out",
        out.to_str().unwrap(),
        "--resume",
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("(1 run now"));
    assert_eq!(numbers(&path), full);
    assert!(!load(&path).unwrap().truncated_tail);
}

#[test]
fn resume_refuses_another_configuration_and_merge_joins_shards() {
    let dir = tempfile::tempdir().unwrap();
    let grid = small_search(dir.path());
    for (cmd, file) in both(&grid) {
        sharded_merged_and_refused(cmd, &file, &dir.path().join(cmd));
    }
}

fn sharded_merged_and_refused(cmd: &str, grid: &Path, dir: &Path) {
    let g = grid.to_str().unwrap();
    let full = dir.join("full");
    run(&[cmd, "--config", g, "--out", full.to_str().unwrap()]);
    let (s0, s1) = (dir.join("s0"), dir.join("s1"));
    run(&[
        cmd,
        "--config",
        g,
        "--out",
        s0.to_str().unwrap(),
        "--shard",
        "0/2",
    ]);
    run(&[
        cmd,
        "--config",
        g,
        "--out",
        s1.to_str().unwrap(),
        "--shard",
        "1/2",
    ]);
    let merged = dir.join("merged");
    run(&[
        "merge",
        "--out",
        merged.to_str().unwrap(),
        s0.to_str().unwrap(),
        s1.to_str().unwrap(),
    ]);
    assert_eq!(
        numbers(&merged.join("results.jsonl")),
        numbers(&full.join("results.jsonl"))
    );
    // The same shard twice overlaps: refused.
    let out = gpomcp()
        .args([
            "merge",
            "--out",
            dir.join("bad").to_str().unwrap(),
            s0.to_str().unwrap(),
            s0.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("overlap"));
    // A different configuration in the same directory: refused.
    let other = grid.with_file_name(format!("{cmd}-2.toml"));
    std::fs::write(
        &other,
        std::fs::read_to_string(grid)
            .unwrap()
            .replace("seeds = [0, 1]", "seeds = [0, 2]"),
    )
    .unwrap();
    let out = gpomcp()
        .args([
            cmd,
            "--config",
            other.to_str().unwrap(),
            "--out",
            full.to_str().unwrap(),
            "--resume",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("different configuration"));
}

#[test]
fn a_sweep_over_the_allocation_equals_the_grid_search() {
    let dir = tempfile::tempdir().unwrap();
    let grid = small_search(dir.path());
    let mut values = String::new();
    for a in [1.0, 2.0, 3.0] {
        for b in [1.0, 2.0, 3.0] {
            values.push_str(&format!(
                "{{ kind = \"beta\", alpha = {a:?}, beta = {b:?}, mode = \"carry_over\" }}, "
            ));
        }
    }
    let sweep = dir.path().join("alloc-sweep.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = \"base.toml\"\nseeds = [0, 1]\n[grid]\n\"episode.allocation\" = [{values}]\n"
        ),
    )
    .unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(&[
        "grid-search",
        "--config",
        grid.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ]);
    run(&[
        "sweep",
        "--config",
        sweep.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    let grid_lines = load(&a.join("results.jsonl")).unwrap().episodes;
    let sweep_lines = load(&b.join("results.jsonl")).unwrap().episodes;
    assert_eq!(grid_lines.len(), 18);
    // Same jobs in the same order, the same numbers bit for bit; the grid search's lines
    // keep alpha/beta, the sweep's carry the swept value under "params".
    let mut sorted_grid = grid_lines.clone();
    sorted_grid.sort_by_key(|e| {
        (
            e.alpha.unwrap().to_bits(),
            e.beta.unwrap().to_bits(),
            e.seed,
        )
    });
    let mut sorted_sweep = sweep_lines.clone();
    let ab = |e: &EpisodeLine| {
        let p = &e.params.as_ref().unwrap()["episode.allocation"];
        (
            p["alpha"].as_f64().unwrap().to_bits(),
            p["beta"].as_f64().unwrap().to_bits(),
        )
    };
    sorted_sweep.sort_by_key(|e| (ab(e).0, ab(e).1, e.seed));
    for (g, s) in sorted_grid.iter().zip(&sorted_sweep) {
        assert!(g.params.is_none() && s.alpha.is_none());
        assert_eq!(g.seed, s.seed);
        assert_eq!(
            g.accumulated_reward.to_bits(),
            s.accumulated_reward.to_bits()
        );
        assert_eq!(g.reward_curve, s.reward_curve);
        assert_eq!(g.map_rmse, s.map_rmse);
        assert!(g.map_rmse.is_some());
    }
}

#[test]
fn a_wrong_sweep_key_or_type_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    small_search(dir.path());
    for (grid, needle) in [
        ("\"reward.cc\" = [1.0]", "reward.cc"),
        ("\"planner.gamma\" = [\"high\"]", "planner.gamma"),
        ("\"planner.gamma\" = [0.5, 1.5]", "planner.gamma"),
        ("\"planner.kind\" = [\"pomcp\", \"sarsa\"]", "planner.kind"),
        ("\"reward.c\" = []", "reward.c"),
        ("\"reward.c\" = 3.0", "reward.c"),
    ] {
        let p = dir.path().join("bad.toml");
        std::fs::write(
            &p,
            format!("base = \"base.toml\"\nseeds = [0]\n[grid]\n{grid}\n"),
        )
        .unwrap();
        let out_dir = dir.path().join("never");
        let out = gpomcp()
            .args([
                "sweep",
                "--config",
                p.to_str().unwrap(),
                "--out",
                out_dir.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{grid}: accepted");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.contains(needle) && stderr.contains("bad.toml"),
            "{grid}: {stderr}"
        );
        assert!(!out_dir.exists(), "{grid}: something ran");
    }
}
