//! The `gpomcp` binary end to end: outputs, determinism, and bad input.

use std::path::Path;
use std::process::Command;

fn gpomcp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A short episode config (so the debug-build test stays quick) in `dir`.
fn short_config(dir: &Path, extra_gp: &str) -> std::path::PathBuf {
    let text = format!(
        r#"
seed = 3
[environment]
kind = "dynamic"
[gp]
mean = 0.02
outputscale = 0.03
lengthscale = 14.0
noise = 0.01
{extra_gp}
[planner]
exploration = "observed"
[episode]
steps = 30
total_simulations = 600
"#
    );
    let p = dir.join("short.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn run_ok(args: &[&str]) -> String {
    let out = gpomcp().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "gpomcp {args:?} failed: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn without_timing_columns(csv: &str) -> String {
    // planning_seconds is wall time; everything else must repeat.
    let at = csv
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "planning_seconds"))
        .expect("a planning_seconds column");
    csv.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(at);
            f.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn summary_without_wall(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    assert!(o.remove("wall_seconds").is_some());
    v
}

#[test]
fn run_writes_results_and_is_repeatable() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), "");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for out in [&a, &b] {
        run_ok(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--seed",
            "5",
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    let sa = summary_without_wall(&a.join("summary.json"));
    assert_eq!(sa, summary_without_wall(&b.join("summary.json")));
    assert_eq!(sa["steps"], 29);
    assert_eq!(sa["total_simulations"], 29 * 20);
    assert_eq!(sa["seed"], 5);
    assert!(sa["config"]
        .as_str()
        .unwrap()
        .contains("total_simulations = 600"));
    let ca = std::fs::read_to_string(a.join("steps.csv")).unwrap();
    let cb = std::fs::read_to_string(b.join("steps.csv")).unwrap();
    assert_eq!(without_timing_columns(&ca), without_timing_columns(&cb));
    // Header + 30 samples (step 0 is the start), and the accumulated reward is the sum of
    // the sampled values.
    let mut rdr = csv::Reader::from_reader(ca.as_bytes());
    let header = rdr.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (value, accumulated) = (col("value"), col("accumulated_reward"));
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 30);
    let sum: f64 = rows.iter().map(|r| r[value].parse::<f64>().unwrap()).sum();
    let acc: f64 = rows.last().unwrap()[accumulated].parse().unwrap();
    assert!((sum - acc).abs() < 1e-12);
    assert!((sa["accumulated_reward"].as_f64().unwrap() - acc).abs() < 1e-12);
}

#[test]
fn the_run_line_says_what_summary_json_says() {
    // K = 2 rollouts per leaf, so simulations (tree descents) and leaf rollouts differ and
    // a line that printed one for the other would fail.
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), "");
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "exploration = \"observed\"",
        "exploration = \"observed\"\nrollouts_per_leaf = 2",
    );
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("o");
    let run = gpomcp()
        .args(["run", "--config", cfg.to_str().unwrap(), "--seeds", "0..2"])
        .args([
            "--threads",
            "2",
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(run.status.success());
    let (stdout, stderr) = (
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr),
    );
    // The backend line names what each episode ran on, as summary.json does, and the
    // pool separately.
    assert!(
        stderr.contains("backend: cpu, one thread per episode; at most 2 at a time on 2 thread(s); 2 episode(s)"),
        "{stderr}"
    );
    for seed in 0..2 {
        let s = summary_without_wall(&out.join(format!("seed-{seed}/summary.json")));
        assert_eq!(s["backend"], "cpu (1 thread)");
        assert_eq!(
            s["leaf_rollouts"].as_u64().unwrap(),
            2 * s["total_simulations"].as_u64().unwrap()
        );
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("seed {seed:>3}:")))
            .unwrap_or_else(|| panic!("no line for seed {seed}: {stdout}"));
        let expect = format!(
            "seed {seed:>3}: accumulated reward {:.4}, {} steps, {} simulations, ",
            s["accumulated_reward"].as_f64().unwrap(),
            s["steps"],
            s["total_simulations"]
        );
        assert!(line.starts_with(&expect), "{line:?} vs {expect:?}");
    }
}

#[test]
fn seeds_range_writes_one_summary_per_seed_and_an_aggregate() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), "");
    let out = dir.path().join("multi");
    run_ok(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--seeds",
        "0..3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let agg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(agg["runs"], 3);
    let rewards: Vec<f64> = (0..3)
        .map(|s| {
            summary_without_wall(&out.join(format!("seed-{s}/summary.json")))["accumulated_reward"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let mean = rewards.iter().sum::<f64>() / 3.0;
    let std = (rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!((agg["mean_accumulated_reward"].as_f64().unwrap() - mean).abs() < 1e-12);
    assert!((agg["std_accumulated_reward"].as_f64().unwrap() - std).abs() < 1e-12);
    // A seed run inside the range equals the same seed run alone.
    let alone = dir.path().join("alone");
    run_ok(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--seed",
        "1",
        "--out",
        alone.to_str().unwrap(),
    ]);
    assert_eq!(
        summary_without_wall(&alone.join("summary.json")),
        summary_without_wall(&out.join("seed-1/summary.json"))
    );
}

fn run_err(args: &[&str]) -> String {
    let out = gpomcp().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "gpomcp {args:?} should fail");
    assert!(
        !stderr.contains("panicked"),
        "panic instead of an error: {stderr}"
    );
    stderr
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(short_config(dir.path(), "")).unwrap();
    let cases = [
        (
            base.replace("lengthscale = 14.0", "lenghtscale = 14.0"),
            "lenghtscale",
        ),
        (
            base.replace("lengthscale = 14.0", "lengthscale = -2.0"),
            "gp.lengthscale",
        ),
        (
            base.replace("exploration = \"observed\"", "gamma = 1.5"),
            "planner.gamma",
        ),
        (
            base.replace("exploration = \"observed\"", "exploration = \"obsrved\""),
            "planner.exploration",
        ),
        (base.replace("noise = 0.01", "noise = nan"), "gp.noise"),
        (
            base.replace("kind = \"dynamic\"", "kind = \"lake\""),
            "lake",
        ),
        // The dynamic function has 200 time slices; more steps would resample the last.
        (
            base.replace("steps = 30", "steps = 201")
                .replace("total_simulations = 600", "total_simulations = 30000"),
            "episode.steps",
        ),
    ];
    for (text, needle) in cases {
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let err = run_err(&[
            "run",
            "--config",
            p.to_str().unwrap(),
            "--out",
            dir.path().join("o").to_str().unwrap(),
        ]);
        assert!(err.contains(needle), "expected {needle:?} in: {err}");
        assert!(
            err.contains("bad.toml"),
            "the message names the file: {err}"
        );
    }
    let err = run_err(&["run", "--config", "/nonexistent/x.toml"]);
    assert!(err.contains("/nonexistent/x.toml"), "{err}");
    let err = run_err(&["run", "--seeds", "5..2"]);
    assert!(err.contains("--seeds"), "{err}");
}

#[test]
fn backend_selection_without_an_adapter() {
    // Point the Vulkan loader at no driver at all: no adapter exists.
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), "");
    let no_vulkan = |args: &[&str]| {
        gpomcp()
            .args(args)
            .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .output()
            .unwrap()
    };
    let out = no_vulkan(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--backend",
        "gpu",
        "--out",
        dir.path().join("g").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "gpu without an adapter must fail");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("no") && stderr.contains("adapter") && stderr.contains("Vulkan"),
        "{stderr}"
    );
    let out = no_vulkan(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--backend",
        "auto",
        "--out",
        dir.path().join("a").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "auto falls back: {stderr}");
    assert!(
        stderr.contains("backend (auto): cpu"),
        "auto says what it chose: {stderr}"
    );
    assert!(dir.path().join("a/summary.json").exists());
}

#[test]
fn experiment_suite_writes_a_table_per_config() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(short_config(dir.path(), "")).unwrap();
    let cfgs = dir.path().join("cfgs");
    std::fs::create_dir_all(&cfgs).unwrap();
    std::fs::write(cfgs.join("dynamic-baseline.toml"), &base).unwrap();
    std::fs::write(
        cfgs.join("dynamic-combined.toml"),
        base.replace(
            "exploration = \"observed\"",
            "root_algorithm = { algorithm = \"ugapeb\", epsilon = 10.0 }\ncommitment = { kind = \"ttest\", p = 0.05 }",
        ),
    )
    .unwrap();
    let out = dir.path().join("exp");
    let stdout = run_ok(&[
        "experiment",
        "combined",
        "--configs",
        cfgs.to_str().unwrap(),
        "--seeds",
        "0..2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        table.contains("`dynamic-baseline`") && table.contains("`dynamic-combined`"),
        "{table}"
    );
    assert!(stdout.contains("dynamic-combined"));
    // The table's mean is the mean of the per-seed summaries.
    let r: Vec<f64> = (0..2)
        .map(|s| {
            summary_without_wall(&out.join(format!("dynamic-baseline/seed-{s}/summary.json")))
                ["accumulated_reward"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(
        table.contains(&format!("{:.2} ±", (r[0] + r[1]) / 2.0)),
        "{table}"
    );
    // Its figures: reward and rollouts bands and the trajectories, one series per config.
    run_ok(&["plot", out.to_str().unwrap()]);
    for f in ["reward.svg", "rollouts.svg", "trajectories.svg"] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("dynamic-combined"),
            "{f}"
        );
    }
    // --png: each figure's PNG beside it, rendered in-process at the SVG's own size (its
    // width and height attributes), not blank.
    // With an empty PATH no external converter (rsvg-convert, ImageMagick) can run.
    let empty = tempfile::tempdir().unwrap();
    let plotted = gpomcp()
        .args(["plot", out.to_str().unwrap(), "--png"])
        .env("PATH", empty.path())
        .output()
        .unwrap();
    assert!(
        plotted.status.success(),
        "{}",
        String::from_utf8_lossy(&plotted.stderr)
    );
    let listed = String::from_utf8_lossy(&plotted.stdout).into_owned();
    for f in ["reward", "rollouts", "trajectories"] {
        let png = out.join(format!("{f}.png"));
        assert!(listed.contains(&png.display().to_string()), "{listed}");
        let img = resvg::tiny_skia::Pixmap::decode_png(&std::fs::read(&png).unwrap()).unwrap();
        let svg = std::fs::read_to_string(out.join(format!("{f}.svg"))).unwrap();
        let attr = |name: &str| -> u32 {
            let at = svg.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
            svg[at..at + svg[at..].find('"').unwrap()].parse().unwrap()
        };
        assert_eq!(
            (img.width(), img.height()),
            (attr("width"), attr("height")),
            "{f}"
        );
        let dark = img.pixels().iter().filter(|p| p.red() < 128).count();
        assert!(dark > 1000, "{f}.png: {dark} dark pixels");
    }
    let err = run_err(&["experiment", "bogus", "--configs", cfgs.to_str().unwrap()]);
    assert!(err.contains("unknown experiment"), "{err}");
}

#[test]
fn curves_prints_the_allocation_and_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("c.svg");
    // beta(1, 1) is the linear curve: every slice is R / T = 30000 / 200 = 150.
    let out = run_ok(&[
        "curves",
        "--alpha",
        "1",
        "--beta",
        "1",
        "--mode",
        "slice",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.chars().next().is_some_and(|c| c.is_ascii_digit()))
        .collect();
    assert_eq!(rows.len(), 199);
    assert!(
        rows.iter().all(|r| r.split(',').nth(1) == Some("150")),
        "{rows:?}"
    );
    assert_eq!(rows.last().unwrap().split(',').nth(2), Some("29850"));
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    // beta(6, 1) at u = 0 is floored to K + 2 = 7 (F(1/200)·30000 ≈ 5e-10).
    let out = run_ok(&["curves", "--alpha", "6", "--beta", "1"]);
    assert!(out.lines().any(|l| l == "0,7,7"), "{out}");
    let err = run_err(&["curves", "--alpha", "-1", "--beta", "1"]);
    assert!(err.contains("--alpha"), "{err}");
}

#[test]
fn steps_limit_names_the_key_and_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(short_config(dir.path(), "")).unwrap();
    let p = dir.path().join("long.toml");
    std::fs::write(
        &p,
        base.replace("steps = 30", "steps = 1000")
            .replace("total_simulations = 600", "total_simulations = 30000"),
    )
    .unwrap();
    let err = run_err(&["run", "--config", p.to_str().unwrap()]);
    assert!(
        err.contains("episode.steps") && err.contains("200") && err.contains("1000"),
        "{err}"
    );
}

#[test]
fn fit_detects_an_ecomapper_log_by_its_header() {
    let dir = tempfile::tempdir().unwrap();
    // A tiny EcoMapper-style log: ';'-separated, Latitude/Longitude, a depth and a value.
    let mut log =
        String::from("Time;Latitude;Longitude;Current Step;Temp C;DTB Height (m);YSI-Chl ug/L\n");
    for i in 0..40 {
        let (a, b) = (i % 8, i / 8);
        let v = 5.0 + (a as f64 * 0.7).sin() + (b as f64 * 0.5).cos();
        log.push_str(&format!(
            "{i};{:.8};{:.8};3;18.0;{:.2};{v:.3}\n",
            34.1 + a as f64 * 2e-5,
            -118.3 + b as f64 * 2e-5,
            (i % 3) as f64 * 0.5
        ));
    }
    let p = dir.path().join("survey.log");
    std::fs::write(&p, log).unwrap();
    let out = gpomcp()
        .args(["fit", "--data", p.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("detected format ecomapper"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("[gp]"));
    // A CSV with x,y,value is detected as csv.
    let csv = dir.path().join("s.csv");
    let rows: String = (0..30)
        .map(|i| format!("{},{},{}\n", i % 6, i / 6, (i as f64 * 0.3).sin()))
        .collect();
    std::fs::write(&csv, format!("x,y,value\n{rows}")).unwrap();
    let out = gpomcp()
        .args(["fit", "--data", csv.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("detected format csv"), "{stderr}");
}

#[test]
fn auto_probe_is_quiet_without_a_runtime_dir() {
    // Mesa complains about XDG_RUNTIME_DIR while enumerating adapters; the auto probe gives
    // it a private one, so none of that noise reaches the user.
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), "");
    let out = gpomcp()
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--backend",
            "auto",
        ])
        .args(["--out", dir.path().join("a").to_str().unwrap()])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    if stderr.contains("(Cpu)") {
        // Only a software adapter exists (lavapipe): say so, and do not advise installing it.
        assert!(
            stderr.contains("software adapter found, not used for auto (use --backend gpu)"),
            "{stderr}"
        );
        assert!(!stderr.contains("apt-get install"), "{stderr}");
    }
}
