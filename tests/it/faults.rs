//! Faults through the binary: a disk that fills mid grid-search (a small tmpfs, where the
//! machine lets this test mount one; skipped with a message otherwise) and two writers
//! against one directory. The files are checked afterwards: only complete lines, no
//! temporary files, every episode once, and the same numbers as an undisturbed run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use gpomcp::experiment::results_file;

fn gpomcp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A 3 × 3 × 2-seed search of short episodes (18 lines of about 1.3 KB).
fn search(dir: &Path) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        "backend = \"cpu\"\n[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.02\noutputscale = 0.03\nlengthscale = 4.0\nnoise = 0.003\n[episode]\nsteps = 25\ntotal_simulations = 300\n",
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

fn grid_search(grid: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    gpomcp()
        .args(["grid-search", "--config", grid.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap(), "--threads", "2"])
        .args(extra)
        .output()
        .unwrap()
}

/// Episodes by key, without wall time.
fn numbers(path: &Path) -> Vec<(String, u64, u64)> {
    let mut v: Vec<_> = results_file::load(path)
        .unwrap()
        .episodes
        .into_iter()
        .map(|e| (e.key, e.accumulated_reward.to_bits(), e.total_simulations))
        .collect();
    v.sort();
    v
}

/// Every line of the file is complete and parses; no temporary file is left.
fn check_clean(dir: &Path) -> usize {
    let loaded = results_file::load(&dir.join("results.jsonl")).unwrap();
    assert!(!loaded.truncated_tail, "a torn last line");
    assert_eq!(loaded.damaged_line, None, "a torn interior line");
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.ends_with(".tmp"), "left behind: {name}");
    }
    loaded.episodes.len()
}

/// A mounted tmpfs, unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self(at.to_path_buf()))
    }

    fn resize(&self, size: &str) {
        let s = Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(s.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_disk_that_fills_mid_search_loses_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let grid = search(dir.path());
    let Some(fs) = Tmpfs::mount(&dir.path().join("small"), "12k") else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN)");
        return;
    };
    let out = fs.0.join("out");
    let full = grid_search(&grid, &out, &[]);
    let stderr = String::from_utf8_lossy(&full.stderr);
    assert!(!full.status.success(), "the search fit in 12 KiB?");
    assert!(
        stderr.contains("truncated back to its last complete line"),
        "{stderr}"
    );
    let kept = check_clean(&out);
    assert!(kept < 18, "{kept}");
    // Space returns: --resume finishes the search with every episode once.
    fs.resize("4m");
    let resumed = grid_search(&grid, &out, &["--resume"]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert_eq!(check_clean(&out), 18);
    // The same numbers as a search on a disk with room.
    let calm = dir.path().join("calm");
    assert!(grid_search(&grid, &calm, &[]).status.success());
    assert_eq!(
        numbers(&out.join("results.jsonl")),
        numbers(&calm.join("results.jsonl"))
    );
}

#[test]
fn two_writers_of_one_directory_cannot_mix() {
    let dir = tempfile::tempdir().unwrap();
    let grid = search(dir.path());
    let out = dir.path().join("out");
    let mut first = gpomcp()
        .args(["grid-search", "--config", grid.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap(), "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first holds the lock (it writes its pid into the lock file).
    let lock = out.join(gpomcp::experiment::outdir::LOCK_FILE);
    let pid = first.id().to_string();
    let t = std::time::Instant::now();
    while std::fs::read_to_string(&lock).ok().as_deref() != Some(pid.as_str()) {
        assert!(
            t.elapsed().as_secs() < 60,
            "the first writer never took the lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = grid_search(&grid, &out, &["--resume"]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(err.contains(&format!("pid {pid}")), "{err}");
    // A `run` into it is refused the same way.
    let run = gpomcp()
        .args(["run", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("in use"));
    assert!(first.wait().unwrap().success());
    // Every episode once, and the lock is free again.
    assert_eq!(check_clean(&out), 18);
    let again = grid_search(&grid, &out, &["--resume"]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(check_clean(&out), 18);
}
