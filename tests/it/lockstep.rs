//! Lockstep batching: an episode inside a batch behaves exactly as it does alone.

use gpomcp::episode::EpisodeResult;
use gpomcp::rollout::cpu::CpuBackend;
use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend, PrecisionChoice};
use gpomcp::rollout::RolloutBackend;
use gpomcp::runner::lockstep::run_lockstep;
use gpomcp::runner::{run_episode_with, Job};
use gpomcp::scenario::Scenario;

use crate::common;

/// The small config with these `[planner]` lines and `episode.allocation`.
fn config(planner: &[(&str, &str)], allocation: &str) -> Scenario {
    let mut lines: Vec<String> = planner
        .iter()
        .map(|(k, v)| format!("\"planner.{k}\" = {v}"))
        .collect();
    lines.push(format!("\"episode.allocation\" = {allocation}"));
    common::small_with(&lines.join("\n")).build().unwrap()
}

/// One step without its wall-clock field.
type StepPrint = (u32, Option<u32>, u32, u32, u32, u64, String, String);

/// The trajectory and numbers of an episode, without wall-clock fields.
fn fingerprint(r: &EpisodeResult) -> Vec<StepPrint> {
    r.records
        .iter()
        .map(|s| {
            (
                s.step,
                s.action,
                s.ix,
                s.iy,
                s.simulations,
                s.total_simulations,
                format!("{:e}", s.accumulated_reward),
                s.commit_tests.clone(),
            )
        })
        .collect()
}

fn check_batch_equals_alone(mut make: impl FnMut() -> Box<dyn RolloutBackend>) {
    let baseline = config(&[], r#"{ kind = "fixed" }"#);
    let combined = config(
        &[
            (
                "root_algorithm",
                r#"{ algorithm = "ugapeb", epsilon = 10.0 }"#,
            ),
            ("commitment", r#"{ kind = "ttest", p = 0.05 }"#),
        ],
        r#"{ kind = "beta", alpha = 6.0, beta = 1.0, mode = "slice" }"#,
    );
    // 16 episodes: two configs interleaved, different seeds.
    let jobs: Vec<Job> = (0..16u64)
        .map(|i| Job {
            scenario: if i % 2 == 0 { &baseline } else { &combined },
            seed: i / 2,
        })
        .collect();
    let mut be = make();
    let batch = run_lockstep(&jobs, be.as_mut(), |_, _| {}).unwrap();
    // One backend runs the episodes alone one after another (each closes its belief), so
    // a device backend compiles its shaders once.
    let mut be = make();
    for (i, job) in jobs.iter().enumerate() {
        let seed = job.seed;
        let alone = run_episode_with(job.scenario, seed, be.as_mut(), |_| {}).unwrap();
        assert_eq!(
            fingerprint(&batch[i]),
            fingerprint(&alone),
            "episode {i} (seed {seed})"
        );
        assert_eq!(
            batch[i].summary.accumulated_reward.to_bits(),
            alone.summary.accumulated_reward.to_bits()
        );
    }
}

#[test]
fn cpu_episode_in_a_batch_of_16_equals_the_episode_alone() {
    check_batch_equals_alone(|| Box::new(CpuBackend::new(1)));
    // The multi-threaded backend runs the same numbers.
    check_batch_equals_alone(|| Box::new(CpuBackend::new(2)));
}

#[test]
fn gpu_episode_in_a_batch_of_16_equals_the_episode_alone() {
    let probe = GpuBackend::new(AdapterChoice::Any, PrecisionChoice::Auto, 25, 24);
    if let Err(e) = probe {
        if std::env::var("GPOMCP_REQUIRE_GPU").is_ok_and(|v| v == "1") {
            panic!("GPOMCP_REQUIRE_GPU=1 but no GPU backend: {e}");
        }
        eprintln!("SKIPPED: no GPU adapter ({e}); set GPOMCP_REQUIRE_GPU=1 to make this a failure");
        return;
    }
    check_batch_equals_alone(|| {
        Box::new(GpuBackend::new(AdapterChoice::Any, PrecisionChoice::Auto, 25, 24).unwrap())
    });
}

#[test]
fn gpu_wave_buffers_are_reused_across_waves_and_episodes() {
    // The same episode twice on one backend: the second run submits the same waves, so it
    // finds every shape, request, output and staging buffer it needs in the pool and
    // creates none, and its numbers are the first run's and a fresh backend's.
    let Some(mut gpu) = common::gpu_or_skip(25, 24) else {
        return;
    };
    let s = config(&[], r#"{ kind = "fixed" }"#);
    let first = run_episode_with(&s, 3, &mut gpu, |_| {}).unwrap();
    let created = gpu.wave_buffers_created();
    // 24 planning calls of 20 simulations, in waves each of which used to allocate its
    // own shape, request, output and staging buffers (and two more with a table solve).
    assert!(
        created > 0 && created < 40,
        "{created} wave buffers for the first episode"
    );
    eprintln!("{created} wave buffers created for the first episode");
    let second = run_episode_with(&s, 3, &mut gpu, |_| {}).unwrap();
    assert_eq!(
        gpu.wave_buffers_created(),
        created,
        "the second episode reused every buffer"
    );
    assert_eq!(fingerprint(&first), fingerprint(&second));
    let fresh = run_episode_with(&s, 3, &mut common::gpu_or_skip(25, 24).unwrap(), |_| {}).unwrap();
    assert_eq!(fingerprint(&first), fingerprint(&fresh));
}
