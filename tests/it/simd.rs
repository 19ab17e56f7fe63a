//! The CPU backend's SIMD kernels end to end: an episode's trajectory is the same bits with
//! the portable scalar kernels (`GPOMCP_SIMD=scalar`) as with the fastest ones this CPU
//! runs, and a bad `GPOMCP_SIMD` is refused.

use std::path::Path;
use std::process::Command;

use gpomcp::simd::Simd;

fn gpomcp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A short dynamic-function episode: 60 samples, so the cached v vectors and the path's
/// Gram products cross several multiples of every kernel's lane count.
fn short_config(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("short.toml");
    std::fs::write(
        &p,
        r#"
seed = 4
[environment]
kind = "dynamic"
[gp]
mean = 0.0215
outputscale = 0.02838
lengthscale = 14.134
noise = 0.69325
[planner]
exploration = "observed"
[episode]
steps = 60
total_simulations = 1800
"#,
    )
    .unwrap();
    p
}

/// steps.csv without its timing column.
fn results(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let timing = header.iter().position(|h| *h == "planning_seconds");
    let keep = |line: &str| -> String {
        line.split(',')
            .enumerate()
            .filter(|(i, _)| Some(*i) != timing)
            .map(|(_, f)| f)
            .collect::<Vec<_>>()
            .join(",")
    };
    std::iter::once(keep(&header.join(",")))
        .chain(lines.map(keep))
        .collect::<Vec<_>>()
        .join("\n")
}

fn run(cfg: &Path, out: &Path, simd: &str) {
    let o = gpomcp()
        .args(["run", "--config"])
        .arg(cfg)
        .args([
            "--seed",
            "4",
            "--backend",
            "cpu",
            "--threads",
            "1",
            "--force",
            "--out",
        ])
        .arg(out)
        .env("GPOMCP_SIMD", simd)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "GPOMCP_SIMD={simd}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn an_episode_is_the_same_bits_with_scalar_and_simd_kernels() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path());
    let scalar = dir.path().join("scalar");
    run(&cfg, &scalar, "scalar");
    let want = results(&scalar);
    assert_eq!(want.lines().count(), 61, "header + 60 steps");
    // The default, then every level this CPU runs by name.
    let mut levels = vec!["auto".to_string()];
    levels.extend(
        Simd::available()
            .iter()
            .map(|s| s.level().name().to_string()),
    );
    for level in &levels {
        let out = dir.path().join(level);
        run(&cfg, &out, level);
        assert_eq!(results(&out), want, "GPOMCP_SIMD={level} vs scalar");
        let summary = |d: &Path| {
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                    .unwrap();
            (
                s["accumulated_reward"].as_f64().unwrap().to_bits(),
                s["map_rmse"].as_f64().unwrap().to_bits(),
            )
        };
        assert_eq!(summary(&out), summary(&scalar), "GPOMCP_SIMD={level}");
    }
}

#[test]
fn a_bad_gpomcp_simd_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path());
    let o = gpomcp()
        .args(["run", "--config"])
        .arg(&cfg)
        .args(["--backend", "cpu", "--out"])
        .arg(dir.path().join("o"))
        .env("GPOMCP_SIMD", "avx9")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("GPOMCP_SIMD=\"avx9\""), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
