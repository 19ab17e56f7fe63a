//! Issue 25's regression cases (bounds): the sizes and numbers of `curves` and `bench`,
//! the beta curve's shapes, the GP's magnitudes and lengthscales, and figures of extreme
//! values — each bounded by a stated limit with an error naming the flag or key.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use gpomcp::config::{Config, ConfigError};
use gpomcp::experiment::jsonl::{EpisodeLine, Header};
use gpomcp::experiment::results_file::ResultsWriter;
use gpomcp::limits::{self, MAX_BETA_SHAPE, MAX_CURVE_STEPS, MIN_BETA_SHAPE};
use gpomcp::planner::allocation::{checked_schedule, AllocationMode};

use super::{build, key_of, write};

/// Runs the binary with `args`, killing it past `limit` (a hang is a failure, not a
/// stuck test run).
fn run_bounded(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t.elapsed() > limit {
            child.kill().unwrap();
            let out = child.wait_with_output().unwrap();
            panic!(
                "gpomcp {args:?} still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn cli(args: &[&str]) -> (bool, String, String) {
    let out = run_bounded(args, Duration::from_secs(60));
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn curves_steps_and_total_are_bounded_naming_the_flag() {
    // 2^32 − 1 steps once tried to allocate 17 GB; now refused before any allocation.
    for steps in ["4294967295", "1000001"] {
        let (ok, out, err) = cli(&["curves", "--alpha", "2", "--beta", "2", "--steps", steps]);
        assert!(!ok);
        assert!(out.is_empty(), "nothing printed before the check: {out}");
        assert!(
            err.contains("--steps") && err.contains("limit of 1000000"),
            "{err}"
        );
    }
    // --total: steps × total against the episode budget 10^11; 200 × (5·10^8 + 1) is past
    // it, 200 × 5·10^8 exactly at it.
    let (ok, _, err) = cli(&[
        "curves",
        "--alpha",
        "2",
        "--beta",
        "2",
        "--total",
        "500000001",
    ]);
    assert!(!ok);
    assert!(
        err.contains("--total") && err.contains("100000000000"),
        "{err}"
    );
    let (ok, out, err) = cli(&[
        "curves",
        "--alpha",
        "2",
        "--beta",
        "2",
        "--total",
        "500000000",
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.lines().count(), 1 + 199, "a header and 199 calls");
    // The library's bound, at and just past both ends, without printing a million lines.
    assert!(limits::curve_size(MAX_CURVE_STEPS, 100_000).is_ok());
    assert_eq!(
        limits::curve_size(MAX_CURVE_STEPS + 1, 2).unwrap_err().key,
        "--steps"
    );
    assert_eq!(
        limits::curve_size(MAX_CURVE_STEPS, 100_001)
            .unwrap_err()
            .key,
        "--total"
    );
}

/// I_x(a, b) for integer shapes from the binomial tail P(Bin(a + b − 1, x) ≥ a), summed in
/// log space from its first term: independent of the crate's Beta CDF.
fn beta_cdf_binomial(a: u64, b: u64, x: f64) -> f64 {
    let n = a + b - 1;
    let ln_choose: f64 = (1..=a).map(|i| ((n - a + i) as f64 / i as f64).ln()).sum();
    let mut t = (ln_choose + a as f64 * x.ln() + (n - a) as f64 * (1.0 - x).ln()).exp();
    let mut sum = 0.0;
    for j in a..=n {
        sum += t;
        t *= (n - j) as f64 / (j + 1) as f64 * x / (1.0 - x);
    }
    sum
}

/// The carry-over rule written out (module docs of `planner::allocation`): each call brings
/// the total to ⌊F((u+1)/T)·R⌋ (with the crate's 1e-6 rounding slack), at least the floor.
fn carry_over_by_hand(f: impl Fn(f64) -> f64, steps: u32, total: u32, floor: u32) -> Vec<u32> {
    let mut used = 0u64;
    (0..steps - 1)
        .map(|u| {
            let curve = f(f64::from(u + 1) / f64::from(steps)) * f64::from(total);
            let n = ((curve - used as f64 + 1e-6).floor().max(0.0) as u32).max(floor);
            used += u64::from(n);
            n
        })
        .collect()
}

#[test]
fn beta_shapes_past_the_cdfs_accuracy_are_refused() {
    // α = β = 1e200 gave every call the floor (168 of 500) without a word.
    let (ok, out, err) = cli(&[
        "curves", "--alpha", "1e200", "--beta", "1e200", "--steps", "25", "--total", "500",
    ]);
    assert!(!ok);
    assert!(out.is_empty(), "{out}");
    assert!(err.contains("--alpha") && err.contains("10000"), "{err}");
    let (ok, _, err) = cli(&["curves", "--alpha", "2", "--beta", "5e-324"]);
    assert!(!ok);
    assert!(err.contains("--beta") && err.contains("1e-300"), "{err}");

    // At the upper limit the curve is computed: Beta(10^4, 10^4) is a step at 1/2 of
    // width σ = 1/√(4·20001) ≈ 0.0035. With T = 25 and R = 500 the calls at x ≤ 0.48
    // get the floor 7 (R·F(0.48) = 3.8e-6 by the binomial tail, SciPy's betainc agrees),
    // the call at x = 0.52 brings the total to ⌊500·(1 − 7.6e-9) + 1e-6⌋ = 499, and the
    // rest get the floor.
    let sched = checked_schedule(
        MAX_BETA_SHAPE,
        MAX_BETA_SHAPE,
        AllocationMode::CarryOver,
        25,
        500,
        5,
    )
    .unwrap();
    let f = |x: f64| beta_cdf_binomial(10_000, 10_000, x);
    assert!((f(0.48) - 7.610739113e-9).abs() < 1e-17, "{}", f(0.48));
    assert_eq!(sched, carry_over_by_hand(f, 25, 500, 7));
    assert_eq!(sched[12], 499 - 12 * 7);
    assert_eq!(sched.iter().sum::<u32>(), 12 * 7 + 415 + 11 * 7);
    // At the lower limit: Beta(1e-300, 1e-300) puts half its mass at each end, so the
    // first call gets ⌊500 · 1/2⌋ = 250 and every other call the floor.
    let sched = checked_schedule(
        MIN_BETA_SHAPE,
        MIN_BETA_SHAPE,
        AllocationMode::CarryOver,
        25,
        500,
        5,
    )
    .unwrap();
    assert_eq!(sched[0], 250);
    assert!(sched[1..].iter().all(|&n| n == 7), "{sched:?}");
    // Just past either end.
    let above = f64::from_bits(MAX_BETA_SHAPE.to_bits() + 1);
    let below = f64::from_bits(MIN_BETA_SHAPE.to_bits() - 1);
    for (a, b, flag) in [(above, 1.0, "--alpha"), (1.0, below, "--beta")] {
        let e = checked_schedule(a, b, AllocationMode::Slice, 25, 500, 5).unwrap_err();
        assert_eq!(e.key, flag, "{e}");
    }

    // A config's curve: the same bounds, naming the key.
    let dir = tempfile::tempdir().unwrap();
    for (alloc, key) in [
        ("alpha = 1e308, beta = 1.0", "episode.allocation.alpha"),
        ("alpha = 2.0, beta = 1e200", "episode.allocation.beta"),
        ("alpha = 2.0, beta = 5e-324", "episode.allocation.beta"),
        (
            "alpha = 10000.000000000002, beta = 1.0",
            "episode.allocation.alpha",
        ),
    ] {
        let text = small_config(&format!(
            "[episode]\nsteps = 25\ntotal_simulations = 500\nallocation = {{ kind = \"beta\", {alloc} }}\n"
        ));
        let e = build(dir.path(), &text).unwrap_err();
        assert_eq!(key_of(&e), key, "{e}");
    }
    let text = small_config(
        "[episode]\nsteps = 25\ntotal_simulations = 500\nallocation = { kind = \"beta\", alpha = 10000.0, beta = 1e-300 }\n",
    );
    build(dir.path(), &text).unwrap();

    // A grid-search file: refused when it is read, naming its key.
    let base = crate::common::repo("configs/test-small.toml");
    for (grid, key) in [
        ("alpha = [1.0, 1e308]\nbeta = [1.0]", "grid_search.alpha"),
        (
            "alpha = [1.0]\nbeta = [2.0, 10000.000000000002]",
            "grid_search.beta",
        ),
    ] {
        let p = dir.path().join("grid.toml");
        std::fs::write(
            &p,
            format!(
                "[grid_search]\nbase = {:?}\n{grid}\nseeds = [0]\nmode = \"carry_over\"\n",
                base.display().to_string()
            ),
        )
        .unwrap();
        let e = gpomcp::experiment::grid::GridSearch::from_path(&p).unwrap_err();
        assert_eq!(key_of(&e), key, "{e}");
    }
}

/// configs/test-small.toml's environment and GP with `rest` appended (a `[gp]` in `rest`
/// replaces the GP).
fn small_config(rest: &str) -> String {
    let gp = if rest.contains("[gp]") {
        ""
    } else {
        "[gp]\nmean = 0.02\noutputscale = 0.03\nlengthscale = 4.0\nnoise = 0.003\n"
    };
    format!("[environment]\nkind = \"dynamic\"\n{gp}{rest}")
}

fn gp_config(gp: &str) -> String {
    small_config(&format!(
        "[gp]\n{gp}\n[episode]\nsteps = 4\ntotal_simulations = 40\n"
    ))
}

#[test]
fn gp_values_past_their_magnitude_are_refused_and_at_it_the_metrics_are_finite() {
    let dir = tempfile::tempdir().unwrap();
    let ok_gp = |mean: &str, scale: &str, noise: &str| {
        format!("mean = {mean}\noutputscale = {scale}\nlengthscale = 4.0\nnoise = {noise}")
    };
    for (gp, key) in [
        (ok_gp("1e308", "0.03", "0.003"), "gp.mean"),
        (ok_gp("-1.0000000000000002e100", "0.03", "0.003"), "gp.mean"),
        (ok_gp("0.0", "1e200", "1e199"), "gp.outputscale"),
        (ok_gp("0.0", "1e-101", "1e-102"), "gp.outputscale"),
        (ok_gp("0.0", "1.0", "1e300"), "gp.noise"),
    ] {
        let e = build(dir.path(), &gp_config(&gp)).unwrap_err();
        assert_eq!(key_of(&e), key, "{gp}: {e}");
        assert!(
            e.to_string().contains("1e100") || e.to_string().contains("1e-100"),
            "{e}"
        );
    }
    // At the limits an episode's map metrics are finite numbers. The dynamic function's
    // values are O(0.1), so with a prior mean of 1e100 every cell's error is of that
    // order: the posterior mean lies between the prior mean and the samples, at most
    // 1e100 from either, so the RMSE lies in (0, 1e100 + 1].
    for gp in [
        ok_gp("1e100", "1.0", "0.1"),
        ok_gp("-1e100", "1e100", "1e100"),
        ok_gp("0.0", "1e-100", "1e-100"),
    ] {
        let cfg = build(dir.path(), &gp_config(&gp)).unwrap();
        let r = gpomcp::runner::run_episode(&cfg.build().unwrap(), 0).unwrap();
        let (rmse, mae) = (r.summary.map_rmse.unwrap(), r.summary.map_mae.unwrap());
        assert!(rmse.is_finite() && mae.is_finite(), "{gp}: {rmse} {mae}");
        assert!(rmse > 0.0 && rmse <= 1e100 + 1.0, "{gp}: {rmse}");
    }
}

#[test]
fn bench_sizes_are_bounded_naming_the_flag() {
    // cpu1, no lockstep wave or breakdown, one repetition: the flags given replace these.
    let with = |extra: &[&str]| {
        let mut a = vec!["bench", "--backends", "cpu1"];
        for (flag, v) in [
            ("--wave", "0"),
            ("--breakdown-episodes", "0"),
            ("--min-seconds", "0"),
        ] {
            if !extra.contains(&flag) {
                a.extend([flag, v]);
            }
        }
        a.extend_from_slice(extra);
        cli(&a)
    };
    // 2^32 requests wrapped to none and reported 0 steps/s for a batch never run.
    for (flags, flag, limit) in [
        (
            &["--batches", "4294967296", "--n", "2"][..],
            "--batches",
            "1048576",
        ),
        (&["--batches", "0", "--n", "2"][..], "--batches", "1048576"),
        (&["--batches", "1", "--n", "100000"][..], "--n", "1024"),
        (
            &["--batches", "1", "--n", "2", "--wave", "1000000"][..],
            "--wave",
            "4096",
        ),
        (
            &["--batches", "1", "--n", "2", "--min-seconds", "inf"][..],
            "--min-seconds",
            "3600",
        ),
        (
            &["--batches", "1", "--n", "2", "--breakdown-steps", "1"][..],
            "--breakdown-steps",
            "200",
        ),
    ] {
        let (ok, out, err) = with(flags);
        assert!(!ok, "{flags:?}");
        assert!(
            err.contains(flag) && err.contains(limit),
            "{flags:?}: {err}"
        );
        assert!(
            !out.contains("| cpu"),
            "no row measured before the check: {out}"
        );
    }
    // At the limits the sizes pass (measuring them is too slow for a test).
    gpomcp::bench::check_sizes(&gpomcp::bench::BenchSizes {
        batches: &[1, limits::MAX_BENCH_BATCH],
        ns: &[0, limits::MAX_BENCH_SAMPLES],
        min_seconds: limits::MAX_BENCH_SECONDS,
        wave: limits::MAX_BENCH_EPISODES,
        breakdown_episodes: limits::MAX_BENCH_EPISODES,
        breakdown_steps: 200,
    })
    .unwrap();
    // And a small batch is measured: one row with a positive rate.
    let (ok, out, err) = with(&["--batches", "3", "--n", "2"]);
    assert!(ok, "{err}");
    let row = out.lines().find(|l| l.starts_with("| cpu")).unwrap();
    let rate: f64 = row.split('|').nth(5).unwrap().trim().parse().unwrap();
    assert!(rate > 0.0, "{row}");
}

fn sweep_line(c: f64, seed: u64, reward: f64) -> EpisodeLine {
    let mut params = serde_json::Map::new();
    params.insert("reward.c".into(), serde_json::json!(c));
    EpisodeLine {
        params: Some(params),
        reward_curve: vec![1.0, reward],
        simulation_curve: vec![0, 10],
        ..super::line(&format!("reward.c={c},seed={seed}"), seed, reward)
    }
}

fn sweep_results(dir: &Path, rewards: [f64; 4]) {
    let h = Header {
        format: "gpomcp-results".into(),
        config_hash: "h".into(),
        config: "sweep".into(),
        shard: "all".into(),
        backend: Some("cpu".into()),
        precision: Some("f64".into()),
        jobs: Some(4),
    };
    let (mut w, _) = ResultsWriter::open(&dir.join("results.jsonl"), &h, false).unwrap();
    for (i, r) in rewards.into_iter().enumerate() {
        w.append(&sweep_line([1.0, 2.0][i / 2], i as u64 % 2, r))
            .unwrap();
    }
}

#[test]
fn plot_of_extreme_values_ends_with_an_error_or_a_figure() {
    // One reward of 1e200 (or 1e308): the std over its seeds overflows to ∞, and plotters
    // searched for tick marks on an infinite axis forever.
    for big in [1e200, 1e308] {
        let dir = tempfile::tempdir().unwrap();
        sweep_results(dir.path(), [10.0, big, 12.0, 13.0]);
        let out = run_bounded(
            &["plot", dir.path().to_str().unwrap()],
            Duration::from_secs(30),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(
            err.contains("accumulated reward axis") && err.contains("overflows"),
            "{err}"
        );
        assert!(
            err.contains("sweep-reward-c-reward.svg"),
            "names the figure: {err}"
        );
    }
    // 1e150 squares to 1e300, still finite: a figure.
    let dir = tempfile::tempdir().unwrap();
    sweep_results(dir.path(), [10.0, 1e150, 12.0, 13.0]);
    let out = run_bounded(
        &["plot", dir.path().to_str().unwrap()],
        Duration::from_secs(30),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("sweep-reward-c-reward.svg").exists());
    // An experiment's steps.csv holding "inf" is refused naming the file and line.
    let dir = tempfile::tempdir().unwrap();
    let seed = dir.path().join("m/seed-0");
    std::fs::create_dir_all(&seed).unwrap();
    write(
        &seed,
        "steps.csv",
        b"step,accumulated_reward,total_simulations\n0,1.0,5\n1,inf,10\n",
    );
    let out = run_bounded(
        &["plot", dir.path().to_str().unwrap()],
        Duration::from_secs(30),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("steps.csv") && err.contains("line 3") && err.contains("finite"),
        "{err}"
    );
}

#[test]
fn lengthscales_whose_square_underflows_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let gp = |ls: &str| {
        gp_config(&format!(
            "mean = 0.02\noutputscale = 0.03\n{ls}\nnoise = 0.003"
        ))
    };
    // 1e-300 passed and failed later with "pivot² = NaN": ℓ² underflows to 0, so the
    // kernel's factor −1/(2ℓ²) is −∞ and its value at distance 0 is ∞ · 0.
    for (ls, key) in [
        ("lengthscale = 1e-300", "gp.lengthscale"),
        ("lengthscales = [4.0, 4.0, 1e-300]", "gp.lengthscales"),
        ("lengthscale = 1e-160", "gp.lengthscale"),
    ] {
        let e = build(dir.path(), &gp(ls)).unwrap_err();
        assert_eq!(key_of(&e), key, "{ls}: {e}");
        assert!(e.to_string().contains("c.toml"), "{e}");
        assert!(!e.to_string().contains("NaN"), "{e}");
    }
    // The bound is where 0.5/ℓ² overflows: ℓ² ≥ 0.5 / f64::MAX, ℓ ≈ 5.3e-155. Just above
    // it the kernel between distinct cells is exactly 0 (independent cells, which the
    // engine computes correctly and ran before): such a config is not refused, and an
    // episode of it gives finite results.
    let smallest = (0.5 / f64::MAX).sqrt() * (1.0 + 1e-12);
    assert!((-0.5 / (smallest * smallest)).is_finite());
    let text = gp(&format!("lengthscale = {smallest:?}"));
    build(dir.path(), &text).unwrap();
    let cfg = dir.path().join("tiny-l.toml");
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.path().join("out");
    let o = crate::common::gpomcp()
        .args(["run", "--seed", "0", "--backend", "cpu", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(
        summary["accumulated_reward"].as_f64().unwrap().is_finite(),
        "{summary}"
    );
    // A field with ground truth by GP interpolation: refused before the truth is computed.
    write(
        dir.path(),
        "s.csv",
        b"x,y,value\n0,0,1\n10,0,2\n0,10,3\n10,10,4\n",
    );
    let field = String::from(
        "[environment]\nkind = \"field\"\ndata = \"s.csv\"\ncell_size = 3.0\ninterpolation = \"gp\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nnoise = 0.01\nlengthscale = 1e-300\n[episode]\nsteps = 10\ntotal_simulations = 50\n"
    );
    let e = build(dir.path(), &field).unwrap_err();
    assert_eq!(key_of(&e), "gp.lengthscale", "{e}");
    // A sweep's override is checked the same way.
    let pairs = vec![("gp.lengthscale".to_string(), toml::Value::Float(1e-300))];
    let e = crate::common::small().with_overrides(&pairs).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Value { key, .. } if key == "gp.lengthscale"),
        "{e}"
    );
}

#[test]
fn every_shipped_config_passes_the_new_bounds() {
    let mut files = Vec::new();
    for dir in ["configs", "configs/fitted-gp", "configs/lake"] {
        for e in std::fs::read_dir(crate::common::repo(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    assert!(files.len() > 60, "{}", files.len());
    files.sort();
    let mut loaded: Vec<(String, Config)> = Vec::new();
    for p in files {
        let text = std::fs::read_to_string(&p).unwrap();
        if text.contains("[grid_search]") {
            let g = gpomcp::experiment::grid::GridSearch::from_path(&p).unwrap();
            for &v in g.spec.alpha.iter().chain(&g.spec.beta) {
                limits::beta_shape("grid_search", v).unwrap();
            }
        } else if text.lines().any(|l| l.starts_with("base = ")) {
            gpomcp::experiment::sweep::Sweep::from_path(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        } else {
            // Loading a lake's field takes seconds in this build, and the 26 lake configs
            // share two: each (environment, gp, limits) is loaded once, and the other
            // configs with it are checked as overrides of its other sections (validated
            // like a file, the loaded grid reused — the sweep's path).
            let table: toml::Table = toml::from_str(&text).unwrap();
            let shared = ["environment", "gp", "limits"];
            let ident: Vec<Option<&toml::Value>> = shared.iter().map(|k| table.get(*k)).collect();
            let ident = format!("{ident:?}");
            match loaded.iter().find(|(i, _)| *i == ident) {
                Some((_, base)) => {
                    let pairs: Vec<(String, toml::Value)> = table
                        .iter()
                        .filter(|(k, _)| {
                            !shared.contains(&k.as_str()) && *k != "seed" && *k != "backend"
                        })
                        .map(|(k, v)| (k.clone(), v.clone()))
                        .collect();
                    base.with_overrides(&pairs)
                        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                }
                None => loaded.push((
                    ident,
                    Config::from_path(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
                )),
            }
        }
    }
}
