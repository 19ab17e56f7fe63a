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
use rayon::prelude::*;

use crate::rollout::{RolloutBackend, SimRequest};

/// From this many episodes on, a lockstep batch walks its trees on all cores (below it,
/// the thread handoffs cost more than the descents).
pub const PARALLEL_EPISODES: usize = 4;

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
    // Each episode's requests of the wave, then their range in `requests`.
    let mut own: Vec<Vec<SimRequest>> = (0..jobs.len()).map(|_| Vec::new()).collect();
    let mut spans: Vec<Option<(usize, usize)>> = vec![None; jobs.len()];
    let mut out: Vec<Vec<f64>> = Vec::new();
    // The trees are independent, so their descents and backups run on all cores when the
    // batch is big enough to pay for it; calls that end or start (which touch the
    // backend) run one after another, in episode order. Either way every episode's
    // requests land in `requests` in episode order, so the numbers do not depend on it.
    let parallel = jobs.len() >= PARALLEL_EPISODES;
    loop {
        requests.clear();
        if parallel {
            episodes
                .par_iter_mut()
                .zip(own.par_iter_mut())
                .for_each(|(slot, buf)| {
                    buf.clear();
                    if let Some(ep) = slot.as_mut() {
                        if !ep.continue_wave(buf) {
                            buf.clear();
                        }
                    }
                });
        } else {
            own.iter_mut().for_each(Vec::clear);
        }
        for (i, slot) in episodes.iter_mut().enumerate() {
            spans[i] = None;
            let Some(ep) = slot.as_mut() else { continue };
            if own[i].is_empty() && !ep.next_wave(backend, &mut |r| on_step(i, r), &mut own[i])? {
                let ep = slot.take().expect("checked above");
                let r = ep.finish(backend);
                on_finish(i, &r);
                results[i] = Some(r);
                continue;
            }
            let start = requests.len();
            requests.append(&mut own[i]);
            spans[i] = Some((start, requests.len()));
        }
        if requests.is_empty() {
            break;
        }
        out.resize_with(requests.len(), Vec::new);
        backend.simulate(&requests, &mut out[..requests.len()])?;
        let out = &out;
        let back = |(slot, span): (&mut Option<Episode>, &Option<(usize, usize)>)| {
            if let (Some(ep), Some((start, end))) = (slot.as_mut(), span) {
                ep.backup_wave(&out[*start..*end]);
            }
        };
        if parallel {
            episodes.par_iter_mut().zip(spans.par_iter()).for_each(back);
        } else {
            episodes.iter_mut().zip(spans.iter()).for_each(back);
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every episode finishes"))
        .collect())
}
