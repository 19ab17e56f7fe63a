//! Issue 25's regression cases (sweep): overlapping sweep keys, values the config takes
//! as equal, results lines of another search, and a merge that would overwrite its input.

use std::path::{Path, PathBuf};

use gpomcp::config::{overlapping_keys, ConfigError};
use gpomcp::experiment::grid::{GridSearch, Shard};
use gpomcp::experiment::merge;
use gpomcp::experiment::results_file::{self, ResultsError};
use gpomcp::experiment::run::run_sweep;
use gpomcp::experiment::sweep::Sweep;

use super::{dynamic_config, key_of, write};

/// A sweep file `sweep.toml` over a tiny dynamic base (`base.toml`: 6 steps of 30
/// simulations), with `grid` as the `[grid]` table's lines and seed 0.
fn sweep_file(dir: &Path, grid: &str) -> PathBuf {
    super::sweep_files(dir, grid, "[0]")
}

fn message(e: &ConfigError) -> String {
    e.to_string()
}

#[test]
fn overlapping_sweep_keys_are_refused_naming_the_file_and_both_keys() {
    let dir = tempfile::tempdir().unwrap();
    // The case: the dotted key used to override the table in both combinations.
    // Written in either order: the keys are sorted, the table always applied first.
    for grid in [
        "\"reward\" = [{ c = 2.0 }, { c = 50.0 }]\n\"reward.c\" = [3.0]",
        "\"reward.c\" = [3.0]\n\"reward\" = [{ c = 2.0 }, { c = 50.0 }]",
    ] {
        let p = sweep_file(dir.path(), grid);
        let e = Sweep::from_path(&p).unwrap_err();
        let msg = message(&e);
        assert_eq!(key_of(&e), "grid.\"reward.c\"", "{msg}");
        assert!(
            msg.contains("sweep.toml")
                && msg.contains("grid.\"reward\"")
                && msg.contains("overlaps"),
            "{msg}"
        );
    }
    // Deeper: a table and a key two levels inside it.
    let p = sweep_file(
        dir.path(),
        "\"episode.allocation\" = [{ kind = \"beta\", alpha = 2.0, beta = 2.0 }]\n\"episode.allocation.alpha\" = [3.0, 4.0]",
    );
    let e = Sweep::from_path(&p).unwrap_err();
    assert_eq!(key_of(&e), "grid.\"episode.allocation.alpha\"", "{e}");
    assert!(message(&e).contains("grid.\"episode.allocation\""), "{e}");
    // One key spelled twice (other quotes, an escape): TOML's duplicate-key error, which
    // names the file and the key.
    for grid in [
        "\"reward.c\" = [1.0]\n'reward.c' = [2.0]",
        "\"reward.c\" = [1.0]\n\"reward\\u002ec\" = [2.0]",
    ] {
        let p = sweep_file(dir.path(), grid);
        let msg = message(&Sweep::from_path(&p).unwrap_err());
        assert!(
            msg.contains("sweep.toml") && msg.contains("reward.c"),
            "{grid}: {msg}"
        );
    }
    // Unquoted, `reward.c = [...]` under [grid] is a table `reward`: said so.
    let p = sweep_file(dir.path(), "reward.c = [1.0]");
    let msg = message(&Sweep::from_path(&p).unwrap_err());
    assert!(
        msg.contains("is a table") && msg.contains("sweep.toml"),
        "{msg}"
    );
    // The same from the command line: refused before anything runs.
    let p = sweep_file(
        dir.path(),
        "\"reward\" = [{ c = 2.0 }, { c = 50.0 }]\n\"reward.c\" = [3.0]",
    );
    let out_dir = dir.path().join("never");
    let out = crate::common::gpomcp()
        .args(["sweep", "--config", p.to_str().unwrap(), "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("grid.\"reward\""),
        "{stderr}"
    );
    assert!(!out_dir.exists(), "something ran");
    // Keys that only share letters do not overlap; a dot boundary, either order, or the
    // same key twice do (the check behind the sweep and `Config::with_overrides`).
    assert_eq!(overlapping_keys(["reward.c", "reward.cx", "rewardc"]), None);
    assert_eq!(overlapping_keys(["a.b.c", "x", "a"]), Some(("a.b.c", "a")));
    assert_eq!(overlapping_keys(["a", "x", "a.b"]), Some(("a", "a.b")));
    assert_eq!(overlapping_keys(["x.y", "x.y"]), Some(("x.y", "x.y")));
    let base = crate::common::small();
    let e = base
        .with_overrides(&[
            ("reward.c".into(), toml::Value::Float(3.0)),
            ("reward".into(), toml::from_str("c = 2.0").unwrap()),
        ])
        .unwrap_err();
    assert_eq!(key_of(&e), "reward", "{e}");
    assert!(e.to_string().contains("`reward.c`"), "{e}");
}

#[test]
fn values_the_config_takes_as_equal_are_duplicates() {
    let dir = tempfile::tempdir().unwrap();
    // -0.0 and 0.0 are one configuration: equal as configs (f64 == f64).
    let base = crate::common::small();
    let with_c = |c: f64| {
        base.with_overrides(&[("reward.c".into(), toml::Value::Float(c))])
            .unwrap()
    };
    assert_eq!(with_c(-0.0), with_c(0.0));
    for (grid, values) in [
        ("\"reward.c\" = [0.0, -0.0]", ["0.0", "-0.0"]),
        ("\"reward.c\" = [1.0, 2, 0, -0.0]", ["0", "-0.0"]),
        // Inline tables that differ only in how a number is written.
        (
            "\"episode.allocation\" = [{ kind = \"beta\", alpha = 2, beta = 1.5 }, { kind = \"beta\", alpha = 2.0, beta = 1.5 }]",
            ["alpha = 2,", "alpha = 2.0,"],
        ),
        (
            "\"reward\" = [{ c = 0.0 }, { c = 1.0 }, { c = -0.0 }]",
            ["c = 0.0", "c = -0.0"],
        ),
    ] {
        let p = sweep_file(dir.path(), grid);
        let e = Sweep::from_path(&p).unwrap_err();
        let msg = message(&e);
        assert!(key_of(&e).starts_with("grid.\""), "{grid}: {msg}");
        assert!(msg.contains("sweep.toml"), "{msg}");
        for v in values {
            assert!(msg.contains(v), "{grid}: {v} not in {msg}");
        }
    }
    // Different values that build one configuration: a table spelling out a default
    // (`mode = "carry_over"`) the other leaves out.
    let p = sweep_file(
        dir.path(),
        "\"episode.allocation\" = [{ kind = \"beta\", alpha = 2.0, beta = 1.5 }, { kind = \"beta\", alpha = 2.0, beta = 1.5, mode = \"carry_over\" }]",
    );
    let e = Sweep::from_path(&p).unwrap_err();
    assert_eq!(key_of(&e), "grid", "{e}");
    assert!(
        message(&e).contains("same configuration") && message(&e).contains("carry_over"),
        "{e}"
    );
    // Distinct values still pass.
    let p = sweep_file(dir.path(), "\"reward.c\" = [0.0, 0.5, 1]");
    assert_eq!(Sweep::from_path(&p).unwrap().combos.len(), 3);
}

fn cpu() -> gpomcp::runner::Execution {
    gpomcp::runner::Execution {
        backend: gpomcp::rollout::BackendKind::Cpu,
        threads: 1,
        precision: Default::default(),
    }
}

/// A 2 × 1 grid search over one seed (2 jobs), its two shards run into `s0/` and `s1/`.
fn two_shards(dir: &Path) -> (Sweep, PathBuf, PathBuf) {
    write(
        dir,
        "base.toml",
        dynamic_config("steps = 6\ntotal_simulations = 30", "").as_bytes(),
    );
    let g = write(
        dir,
        "grid.toml",
        b"[grid_search]\nbase = \"base.toml\"\nalpha = [1.0, 2.0]\nbeta = [1.0]\nseeds = [0]\n",
    );
    let sweep = GridSearch::from_path(&g).unwrap().sweep().unwrap();
    let (s0, s1) = (dir.join("s0"), dir.join("s1"));
    for (d, i) in [(&s0, 0), (&s1, 1)] {
        let shard = Shard { index: i, count: 2 };
        assert_eq!(
            run_sweep(&sweep, shard, d, false, cpu(), || {})
                .unwrap()
                .ran,
            1
        );
    }
    (sweep, s0.join("results.jsonl"), s1.join("results.jsonl"))
}

/// `path` with its line `n` (1-based) edited as JSON by `edit`.
fn edit_line(path: &Path, n: usize, edit: impl Fn(&mut serde_json::Value)) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    let mut v: serde_json::Value = serde_json::from_str(&rows[n - 1]).unwrap();
    edit(&mut v);
    rows[n - 1] = v.to_string();
    std::fs::write(path, rows.join("\n") + "\n").unwrap();
}

#[test]
fn lines_of_another_search_are_refused_by_merge_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let (sweep, s0, s1) = two_shards(dir.path());
    let out = dir.path().join("m.jsonl");
    // The two shards merge, complete.
    assert_eq!(
        merge::merge(&[s0.clone(), s1.clone()], &out, false)
            .unwrap()
            .episodes
            .len(),
        2
    );
    let good = std::fs::read(&s1).unwrap();
    let restore = || std::fs::write(&s1, &good).unwrap();
    // (edit of shard 1's only line, text the error must hold)
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        // The case: a curve the search never had, in place of a real job.
        (
            Box::new(|v| {
                v["key"] = "alpha=99,beta=99,seed=0".into();
                v["alpha"] = 99.0.into();
                v["beta"] = 99.0.into();
            }),
            "alpha=99,beta=99,seed=0 is not a job",
        ),
        // A real key with another curve's numbers (what top.md ranks by).
        (
            Box::new(|v| v["alpha"] = 99.0.into()),
            "has alpha 99, beta 1; its job's curve is alpha 2, beta 1",
        ),
        (Box::new(|v| v["seed"] = 7.into()), "has seed 7"),
        // Shard 0's job (index 0) in shard 1's file.
        (
            Box::new(|v| {
                v["key"] = "alpha=1,beta=1,seed=0".into();
                v["alpha"] = 1.0.into();
            }),
            "not in shard 1/2",
        ),
    ];
    for (edit, needle) in &cases {
        restore();
        edit_line(&s1, 2, edit);
        let before = std::fs::read(&s1).unwrap();
        let _ = std::fs::remove_file(&out);
        let e = merge::merge(&[s0.clone(), s1.clone()], &out, true).unwrap_err();
        assert!(matches!(e, ResultsError::ForeignRow { line: 2, .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains(needle) && msg.contains("s1/results.jsonl"),
            "{msg}"
        );
        assert!(!out.exists(), "merge wrote {}", out.display());
        // Resuming that shard refuses it too, and leaves the file as it was.
        let dir1 = s1.parent().unwrap();
        let e = run_sweep(
            &sweep,
            Shard { index: 1, count: 2 },
            dir1,
            true,
            cpu(),
            || {},
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(needle) && msg.contains("s1/results.jsonl: line 2"),
            "{msg}"
        );
        assert_eq!(std::fs::read(&s1).unwrap(), before);
    }
    restore();
    // A shard resumed as another shard: refused (its lines are checked against its own).
    let e = run_sweep(
        &sweep,
        Shard { index: 0, count: 2 },
        s1.parent().unwrap(),
        true,
        cpu(),
        || {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("holds shard 1/2"), "{e}");
    // A header whose configuration was edited (a third curve added) no longer matches
    // its hash: its jobs are not the search's.
    edit_line(&s1, 1, |v| {
        let c = v["config"]
            .as_str()
            .unwrap()
            .replace("alpha = [1.0, 2.0]", "alpha = [1.0, 2.0, 99.0]");
        v["config"] = c.into();
    });
    let e = merge::merge(std::slice::from_ref(&s1), &out, true).unwrap_err();
    assert!(
        matches!(e, ResultsError::Corrupt { line: 1, .. }) && e.to_string().contains("config_hash"),
        "{e}"
    );
}

#[test]
fn a_sweeps_lines_are_checked_against_its_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let p = sweep_file(dir.path(), "\"reward.c\" = [1.0, 3]");
    let sweep = Sweep::from_path(&p).unwrap();
    let d = dir.path().join("all");
    assert_eq!(
        run_sweep(&sweep, Shard::ALL, &d, false, cpu(), || {})
            .unwrap()
            .ran,
        2
    );
    let path = d.join("results.jsonl");
    // Resumed as it is: nothing to run, nothing refused.
    assert_eq!(
        run_sweep(&sweep, Shard::ALL, &d, true, cpu(), || {})
            .unwrap()
            .ran,
        0
    );
    // Line 3 is job 1 ("reward.c" = 3, an integer as written): another value is foreign.
    edit_line(&path, 3, |v| v["params"]["reward.c"] = 99.0.into());
    let e = merge::merge(
        std::slice::from_ref(&path),
        &dir.path().join("m.jsonl"),
        true,
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, ResultsError::ForeignRow { line: 3, .. }) && msg.contains("99.0"),
        "{msg}"
    );
    let e = run_sweep(&sweep, Shard::ALL, &d, true, cpu(), || {}).unwrap_err();
    assert!(e.to_string().contains("results.jsonl: line 3"), "{e}");
    // Inline tables and strings read back from the header as they were written: a
    // finished sweep over them resumes with nothing to run and merges complete.
    let p = sweep_file(
        dir.path(),
        "\"episode.allocation\" = [{ kind = \"fixed\" }, { kind = \"beta\", alpha = 2, beta = 1.5 }]\n\"planner.exploration\" = [\"observed\", 3]",
    );
    let sweep = Sweep::from_path(&p).unwrap();
    let d = dir.path().join("tables");
    assert_eq!(
        run_sweep(&sweep, Shard::ALL, &d, false, cpu(), || {})
            .unwrap()
            .ran,
        4
    );
    assert_eq!(
        run_sweep(&sweep, Shard::ALL, &d, true, cpu(), || {})
            .unwrap()
            .ran,
        0
    );
    let merged = merge::merge(
        &[d.join("results.jsonl")],
        &dir.path().join("t.jsonl"),
        false,
    );
    assert_eq!(merged.unwrap().episodes.len(), 4);
}

#[test]
fn merge_refuses_an_output_that_is_one_of_its_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let (_, s0, s1) = two_shards(dir.path());
    let d0 = s0.parent().unwrap().to_path_buf();
    let d1 = s1.parent().unwrap().to_path_buf();
    let before = std::fs::read(&s0).unwrap();
    let listing = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        v.sort();
        v
    };
    let files_before = listing(&d0);
    std::os::unix::fs::symlink(&d0, dir.path().join("link")).unwrap();
    // The case, then the same directory through `./`, `..` and a symlink.
    for out in [
        d0.clone(),
        dir.path().join("./s0/."),
        dir.path().join("s1/../s0"),
        dir.path().join("link"),
    ] {
        let run = crate::common::gpomcp()
            .current_dir(dir.path())
            .args(["merge", "--out"])
            .arg(&out)
            .arg(&d0)
            .arg(&d1)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{}: merged", out.display());
        assert!(stderr.contains("is the input"), "{stderr}");
        assert_eq!(std::fs::read(&s0).unwrap(), before);
        assert_eq!(listing(&d0), files_before, "something was written");
    }
    // A relative spelling, from the shards' parent directory.
    let run = crate::common::gpomcp()
        .current_dir(dir.path())
        .args(["merge", "--out", "./s0", "s0/results.jsonl", "s1"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert_eq!(std::fs::read(&s0).unwrap(), before);
    // In the library too, also through a hard link; another output merges.
    let hard = dir.path().join("hard.jsonl");
    std::fs::hard_link(&s0, &hard).unwrap();
    let e = merge::merge(&[s0.clone(), s1.clone()], &hard, false).unwrap_err();
    assert!(matches!(e, ResultsError::OutIsInput { .. }), "{e}");
    assert_eq!(std::fs::read(&s0).unwrap(), before);
    let m = dir.path().join("merged");
    let run = crate::common::gpomcp()
        .args(["merge", "--out"])
        .arg(&m)
        .arg(&d0)
        .arg(&d1)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(
        results_file::load(&m.join("results.jsonl"))
            .unwrap()
            .episodes
            .len(),
        2
    );
}
