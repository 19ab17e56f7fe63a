//! Lockstep batched searches: many independent episodes advance together, each wave
//! sending one wave per active episode (W simulations × K rollouts; 1 × 1 in the paper's
//! setting) to the backend in a single batch.
//!
//! One POMCP tree is sequential (each simulation depends on the backups before it), so the
//! batch is across episodes, never inside a tree: every episode keeps exactly the
//! semantics it has when run alone (DeepMind's mctx batches independent searches the
//! same way).

use crate::config::Config;
use crate::episode::{Episode, EpisodeError, EpisodeResult, StepRecord};
use crate::rollout::{RolloutBackend, SimRequest};

/// Runs every (config, seed) episode in lockstep on `backend`; results come back in input
/// order. `on_step(i, record)` reports episode i's executed steps as they happen.
pub fn run_lockstep(
    jobs: &[(&Config, u64)],
    backend: &mut dyn RolloutBackend,
    on_step: impl FnMut(usize, &StepRecord),
) -> Result<Vec<EpisodeResult>, EpisodeError> {
    run_lockstep_with(jobs, backend, on_step, |_, _| {})
}

/// [`run_lockstep`], also calling `on_finish(i, result)` the moment episode i ends (so a
/// caller can write its results before the batch is over).
pub fn run_lockstep_with(
    jobs: &[(&Config, u64)],
    backend: &mut dyn RolloutBackend,
    mut on_step: impl FnMut(usize, &StepRecord),
    mut on_finish: impl FnMut(usize, &EpisodeResult),
) -> Result<Vec<EpisodeResult>, EpisodeError> {
    let mut episodes = Vec::with_capacity(jobs.len());
    for &(cfg, seed) in jobs {
        episodes.push(Some(Episode::start(cfg, seed, backend)?));
    }
    let mut results: Vec<Option<EpisodeResult>> = (0..jobs.len()).map(|_| None).collect();
    let mut requests: Vec<SimRequest> = Vec::with_capacity(jobs.len());
    // Episode i's requests are requests[spans[k].1 .. spans[k].2] with spans[k].0 = i.
    let mut spans: Vec<(usize, usize, usize)> = Vec::with_capacity(jobs.len());
    let mut out: Vec<Vec<f64>> = Vec::new();
    loop {
        requests.clear();
        spans.clear();
        for (i, slot) in episodes.iter_mut().enumerate() {
            let Some(ep) = slot.as_mut() else { continue };
            let start = requests.len();
            if ep.next_wave(backend, &mut |r| on_step(i, r), &mut requests)? {
                spans.push((i, start, requests.len()));
            } else {
                let ep = slot.take().expect("checked above");
                let r = ep.finish(backend);
                on_finish(i, &r);
                results[i] = Some(r);
            }
        }
        if requests.is_empty() {
            break;
        }
        out.resize_with(requests.len(), Vec::new);
        backend.simulate(&requests, &mut out[..requests.len()])?;
        for &(i, start, end) in &spans {
            episodes[i]
                .as_mut()
                .expect("an episode with a wave in flight is active")
                .backup_wave(&out[start..end]);
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every episode finishes"))
        .collect())
}
