//! Issue 26, part 2: noisy sensors. `[environment] sensor_noise = σ` makes every executed
//! sample measure the ground truth plus N(0, σ²), drawn from (seed, step): runs are
//! deterministic per seed, σ = 0 is the config without the key bit for bit, a batch of
//! episodes (and the GPU backend) measures what each episode alone measures, the `truth`
//! column is the environment's, `accumulated_reward` sums the truth and
//! `accumulated_measured` the measurements, the noise has mean 0 and standard deviation
//! σ, and a belief whose GP noise is below σ² is warned about.

use gpomcp::config::Config;
use gpomcp::episode::{EpisodeResult, StepRecord};
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend, PrecisionChoice};
use gpomcp::runner::lockstep::run_lockstep;
use gpomcp::runner::{run_episode, run_episode_with, Job};

use super::common::{gpomcp, small, small_with};

/// A record without its wall time.
fn untimed(r: &StepRecord) -> String {
    format!(
        "{:?}",
        StepRecord {
            planning_seconds: 0.0,
            ..r.clone()
        }
    )
}

fn prints(r: &EpisodeResult) -> Vec<String> {
    r.records.iter().map(untimed).collect()
}

fn noisy(sigma: f64, more: &str) -> Config {
    small_with(&format!("\"environment.sensor_noise\" = {sigma:?}\n{more}"))
}

#[test]
fn noise_is_deterministic_per_seed_and_zero_is_no_key() {
    let plain = run_episode(&small().build().unwrap(), 2).unwrap();
    let zero_cfg = noisy(0.0, "");
    // σ = 0 is not written: the written config (summary.json's, --resume's) is today's.
    assert_eq!(zero_cfg.to_toml(), small().to_toml());
    let zero = run_episode(&zero_cfg.build().unwrap(), 2).unwrap();
    assert_eq!(prints(&plain), prints(&zero));
    for r in &plain.records {
        assert_eq!(r.truth.map(f64::to_bits), Some(r.value.to_bits()));
    }
    let s = &plain.summary;
    assert_eq!(s.accumulated_measured, Some(s.accumulated_reward));

    let cfg = noisy(0.01, "").build().unwrap();
    let (a, b) = (run_episode(&cfg, 2).unwrap(), run_episode(&cfg, 2).unwrap());
    assert_eq!(prints(&a), prints(&b));
    assert_eq!(
        a.summary.accumulated_measured.map(f64::to_bits),
        b.summary.accumulated_measured.map(f64::to_bits)
    );
    // Noise moves every measurement off the truth; another seed measures other noise.
    assert!(a.records.iter().all(|r| r.truth != Some(r.value)));
    let other = run_episode(&cfg, 3).unwrap();
    assert_ne!(
        a.records[0].value - a.records[0].truth.unwrap(),
        other.records[0].value - other.records[0].truth.unwrap()
    );
    assert!(s.accumulated_reward.is_finite());
}

/// The columns and the sums: `truth` is the environment's at the recorded cell,
/// `accumulated_reward` the running sum of `truth`, `accumulated_measured` the sum of
/// `value`, in order (so bit for bit).
#[test]
fn truth_is_the_environments_and_the_sums_are_of_truth_and_value() {
    let cfg = noisy(0.02, "");
    let env = cfg.environment().unwrap();
    let r = run_episode(&cfg.build().unwrap(), 5).unwrap();
    let (mut truth_sum, mut value_sum) = (0.0, 0.0);
    for rec in &r.records {
        let cell = env.grid().cell([rec.ix, rec.iy, rec.iz]);
        assert_eq!(rec.truth, Some(env.truth(cell)), "step {}", rec.step);
        truth_sum += rec.truth.unwrap();
        value_sum += rec.value;
        assert_eq!(rec.accumulated_reward.to_bits(), truth_sum.to_bits());
    }
    assert_eq!(r.summary.accumulated_reward.to_bits(), truth_sum.to_bits());
    assert_eq!(r.summary.accumulated_measured, Some(value_sum));
}

/// The measured noise over 20 seeds × 100 steps of a random walk (n = 2000 draws) has
/// mean 0 within 4.5 standard errors (σ/√n) and variance σ² within 4.5 of its standard
/// errors (σ²·√(2/(n − 1)), the sample variance of normal draws); fixed seeds, so the test
/// is deterministic, and a correct sensor fails it with probability below 10⁻⁵ each.
#[test]
fn measured_noise_has_mean_zero_and_standard_deviation_sigma() {
    let sigma = 0.25;
    let cfg = noisy(
        sigma,
        "\"planner.kind\" = \"random_walk\"\n\"episode.steps\" = 100",
    )
    .build()
    .unwrap();
    let e: Vec<f64> = (0..20)
        .flat_map(|seed| run_episode(&cfg, seed).unwrap().records)
        .map(|r| r.value - r.truth.unwrap())
        .collect();
    let n = e.len() as f64;
    assert_eq!(n, 2000.0);
    let mean = e.iter().sum::<f64>() / n;
    let var = e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    assert!(mean.abs() < 4.5 * sigma / n.sqrt(), "mean {mean}");
    assert!(
        (var - sigma * sigma).abs() < 4.5 * sigma * sigma * (2.0 / (n - 1.0)).sqrt(),
        "variance {var}, σ² = {}",
        sigma * sigma
    );
}

/// The lockstep runner measures what each episode alone measures (the noise is the
/// episode's, not the batch's), on the CPU and, where there is an adapter, on the GPU
/// (host-side measurements: the same trajectories as the CPU).
#[test]
fn a_batch_and_the_gpu_measure_what_each_episode_alone_measures() {
    let a = noisy(0.01, "").build().unwrap();
    let b = noisy(0.03, "\"planner.kind\" = \"greedy\"")
        .build()
        .unwrap();
    let jobs: Vec<Job> = (0..6u64)
        .map(|i| Job {
            scenario: if i % 2 == 0 { &a } else { &b },
            seed: i / 2,
        })
        .collect();
    let batch = run_lockstep(&jobs, &mut CpuBackend::new(1), |_, _| {}).unwrap();
    let alone: Vec<EpisodeResult> = jobs
        .iter()
        .map(|j| run_episode_with(j.scenario, j.seed, &mut CpuBackend::new(1), |_| {}).unwrap())
        .collect();
    for (i, (x, y)) in batch.iter().zip(&alone).enumerate() {
        assert_eq!(prints(x), prints(y), "episode {i}");
    }
    match GpuBackend::new(AdapterChoice::Any, PrecisionChoice::F64, 25, 24) {
        Ok(mut gpu) => {
            let on_gpu = run_lockstep(&jobs, &mut gpu, |_, _| {}).unwrap();
            for (i, (x, y)) in on_gpu.iter().zip(&alone).enumerate() {
                let path = |r: &EpisodeResult| -> Vec<(Option<u32>, [u32; 3], u64)> {
                    r.records
                        .iter()
                        .map(|s| (s.action, [s.ix, s.iy, s.iz], s.value.to_bits()))
                        .collect()
                };
                assert_eq!(path(x), path(y), "episode {i} on the GPU");
            }
        }
        Err(e) if std::env::var("GPOMCP_REQUIRE_GPU").is_ok_and(|v| v == "1") => {
            panic!("GPOMCP_REQUIRE_GPU=1 but no f64 GPU backend: {e}")
        }
        Err(e) => eprintln!("SKIPPED the GPU half: no f64 GPU adapter ({e})"),
    }
}

#[test]
fn bad_noise_names_its_key_on_both_kinds() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("r.csv"), "1,2\n3,4\n").unwrap();
    let gp = "[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 1.0\n";
    let kinds = [
        "kind = \"dynamic\"\n",
        "kind = \"field\"\ndata = \"r.csv\"\n",
    ];
    for kind in kinds {
        for v in ["-0.1", "nan", "inf", "1e101"] {
            let text = format!("[environment]\n{kind}sensor_noise = {v}\n{gp}");
            let e = Config::from_toml(&text, &dir.path().join("c.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("environment.sensor_noise") && e.contains("c.toml"),
                "{kind} {v}: {e}"
            );
        }
        let text = format!("[environment]\n{kind}sensor_noise = 0.5\n{gp}");
        let cfg = Config::from_toml(&text, &dir.path().join("c.toml")).unwrap();
        assert_eq!(cfg.environment.sensor_noise(), 0.5);
        assert!(cfg.to_toml().contains("sensor_noise = 0.5"));
    }
}

/// A field's samples are noisy too, with the field's truth in the `truth` column.
#[test]
fn a_field_measures_with_noise() {
    let dir = tempfile::tempdir().unwrap();
    let rows: Vec<String> = (0..6)
        .map(|i| {
            (0..6)
                .map(|j| format!("{}", i * 6 + j))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    std::fs::write(dir.path().join("r.csv"), rows.join("\n")).unwrap();
    let text = "[environment]\nkind = \"field\"\ndata = \"r.csv\"\ncell_size = 1.0\nsensor_noise = 2.0\n[gp]\nmean = 17.0\noutputscale = 100.0\nlengthscale = 3.0\nnoise = 4.0\n[episode]\nsteps = 10\ntotal_simulations = 90\n";
    let cfg = Config::from_toml(text, &dir.path().join("c.toml")).unwrap();
    assert_eq!(cfg.sensor_noise_warning(), None, "noise = σ² is enough");
    let env = cfg.environment().unwrap();
    let r = run_episode(&cfg.build().unwrap(), 1).unwrap();
    for rec in &r.records {
        let truth = env.truth(env.grid().cell([rec.ix, rec.iy, rec.iz]));
        assert_eq!(rec.truth, Some(truth));
        assert_ne!(rec.value, truth);
    }
}

/// The warning: said (on stderr, by `run`) when the belief's noise is below σ², and not
/// otherwise; steps.csv has `value` and `truth`, summary.json `accumulated_measured`.
#[test]
fn a_belief_noise_below_the_sensors_variance_is_warned_about() {
    // test-small's noise 0.003 < 0.1² = 0.01.
    let cfg = noisy(0.1, "");
    let w = cfg.sensor_noise_warning().expect("a warning");
    assert!(w.contains("gp.noise = 0.003") && w.contains("0.01"), "{w}");
    assert_eq!(noisy(0.05, "").sensor_noise_warning(), None); // 0.0025 < 0.003
    assert_eq!(small().sensor_noise_warning(), None);

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("noisy.toml");
    std::fs::write(&path, cfg.to_toml()).unwrap();
    let out = gpomcp()
        .args(["run", "--config"])
        .arg(&path)
        .args(["--seeds", "0..1", "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("warning: environment.sensor_noise = 0.1"),
        "{stderr}"
    );
    let seed = dir.path().join("out/seed-0");
    let csv = std::fs::read_to_string(seed.join("steps.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains(",value,accumulated_reward,") && header.ends_with(",truth"),
        "{csv}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(seed.join("summary.json")).unwrap()).unwrap();
    // The sum of the `value` column as written (shortest round-trip text), in order.
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let col = rd
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "value")
        .unwrap();
    let sum: f64 = rd
        .records()
        .map(|r| r.unwrap()[col].parse::<f64>().unwrap())
        .sum();
    assert_eq!(summary["accumulated_measured"].as_f64(), Some(sum));
    assert_ne!(
        summary["accumulated_measured"],
        summary["accumulated_reward"]
    );
}
