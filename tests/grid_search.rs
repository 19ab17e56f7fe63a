//! Grid search: sharding, crash safety (kill + resume), cut-short lines, merging.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gpomcp::experiment::grid::{GridSearch, Shard};
use gpomcp::experiment::results::{load, EpisodeLine};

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
total_rollouts = ROLLOUTS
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
    p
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
                e.total_rollouts,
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
    let all: Vec<usize> = search.jobs().iter().map(|j| j.index).collect();
    assert_eq!(all.len(), 18);
    for n in [1usize, 2, 3, 5, 7, 18, 25] {
        let mut seen = vec![0u32; all.len()];
        for i in 0..n {
            let s = Shard::parse(&format!("{i}/{n}")).unwrap();
            for j in search.jobs() {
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
    let g = grid.to_str().unwrap();
    let full = dir.path().join("full");
    run(&[
        "grid-search",
        "--config",
        g,
        "--out",
        full.to_str().unwrap(),
        "--threads",
        "1",
    ]);
    let full_numbers = numbers(&full.join("results.jsonl"));
    assert_eq!(full_numbers.len(), 18);

    let cut = dir.path().join("cut");
    let results = cut.join("results.jsonl");
    let mut child = gpomcp()
        .args([
            "grid-search",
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
        .args(["grid-search", "--config", g, "--out", cut.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));

    let out = run(&[
        "grid-search",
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
    let g = grid.to_str().unwrap();
    let out = dir.path().join("r");
    run(&["grid-search", "--config", g, "--out", out.to_str().unwrap()]);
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
        "grid-search",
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
    let g = grid.to_str().unwrap();
    let full = dir.path().join("full");
    run(&[
        "grid-search",
        "--config",
        g,
        "--out",
        full.to_str().unwrap(),
    ]);
    let (s0, s1) = (dir.path().join("s0"), dir.path().join("s1"));
    run(&[
        "grid-search",
        "--config",
        g,
        "--out",
        s0.to_str().unwrap(),
        "--shard",
        "0/2",
    ]);
    run(&[
        "grid-search",
        "--config",
        g,
        "--out",
        s1.to_str().unwrap(),
        "--shard",
        "1/2",
    ]);
    let merged = dir.path().join("merged");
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
            dir.path().join("bad").to_str().unwrap(),
            s0.to_str().unwrap(),
            s0.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("overlap"));
    // A different configuration in the same directory: refused.
    let other = dir.path().join("grid2.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&grid)
            .unwrap()
            .replace("seeds = [0, 1]", "seeds = [0, 2]"),
    )
    .unwrap();
    let out = gpomcp()
        .args([
            "grid-search",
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
