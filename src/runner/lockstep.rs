//! Lockstep batched searches: many independent episodes advance together, each wave
//! sending one wave per active episode (W simulations × K rollouts; 1 × 1 in the paper's
//! setting) to the backend in a single batch.
//!
//! One POMCP tree is sequential (each simulation depends on the backups before it), so the
//! batch is across episodes, never inside a tree: every episode keeps exactly the
//! semantics it has when run alone (DeepMind's mctx batches independent searches the
//! same way).
//!
//! On a backend whose waves run asynchronously (a GPU), the episodes are split into two
//! halves that take turns: while the device runs one half's wave, the CPU backs up the
//! other half's results and walks its trees for the next (double-buffering). Each
//! episode still sees exactly its own sequence of waves, so the numbers are the same.

use rayon::prelude::*;

use super::Job;
use crate::episode::{EpisodeError, EpisodeResult, StepRecord};
// A job is one robot's episode or a fleet's (`[fleet] robots`), batched alike.
use crate::fleet::Batched;
use crate::rollout::{RolloutBackend, SimRequest, WaveTicket};

/// From this many episodes on, a lockstep batch walks its trees on all cores (below it,
/// the thread handoffs cost more than the descents).
pub const PARALLEL_EPISODES: usize = 4;

/// Runs every (scenario, seed) episode in lockstep on `backend`; results come back in input
/// order. `on_step(i, record)` reports episode i's executed steps as they happen.
pub fn run_lockstep(
    jobs: &[Job<'_>],
    backend: &mut dyn RolloutBackend,
    on_step: impl FnMut(usize, &StepRecord),
) -> Result<Vec<EpisodeResult>, EpisodeError> {
    run_lockstep_with(jobs, backend, on_step, |_, _| {})
}

/// A group of episodes that waves together: `episodes[k]` is job `first + k`.
struct Group {
    first: usize,
    episodes: Vec<Option<Batched>>,
    /// Each episode's requests of the wave being built, then moved into `requests`.
    own: Vec<Vec<SimRequest>>,
    /// Each episode's range in `requests` for the wave in flight.
    spans: Vec<Option<(usize, usize)>>,
    requests: Vec<SimRequest>,
    parallel: bool,
}

impl Group {
    /// Builds the group's next wave into `self.requests` (empty once every episode is
    /// over). The trees are independent, so their descents run on all cores when the
    /// group is big enough; calls that end or start (which touch the backend) run one
    /// after another, in episode order. Either way every episode's requests land in
    /// episode order, so the numbers do not depend on it.
    fn build(
        &mut self,
        backend: &mut dyn RolloutBackend,
        on_step: &mut dyn FnMut(usize, &StepRecord),
        on_finish: &mut dyn FnMut(usize, &EpisodeResult),
        results: &mut [Option<EpisodeResult>],
    ) -> Result<(), EpisodeError> {
        self.requests.clear();
        if self.parallel {
            self.episodes
                .par_iter_mut()
                .zip(self.own.par_iter_mut())
                .for_each(|(slot, buf)| {
                    buf.clear();
                    if let Some(ep) = slot.as_mut() {
                        if !ep.continue_wave(buf) {
                            buf.clear();
                        }
                    }
                });
        } else {
            self.own.iter_mut().for_each(Vec::clear);
        }
        for (k, slot) in self.episodes.iter_mut().enumerate() {
            let i = self.first + k;
            self.spans[k] = None;
            let Some(ep) = slot.as_mut() else { continue };
            if self.own[k].is_empty()
                && !ep.next_wave(backend, &mut |r| on_step(i, r), &mut self.own[k])?
            {
                let ep = slot.take().expect("checked above");
                let r = ep.finish(backend);
                on_finish(i, &r);
                results[i] = Some(r);
                continue;
            }
            let start = self.requests.len();
            self.requests.append(&mut self.own[k]);
            self.spans[k] = Some((start, self.requests.len()));
        }
        Ok(())
    }

    /// Backs up the wave's rewards (`out[j]` for `self.requests[j]`).
    fn backup(&mut self, out: &[Vec<f64>]) {
        let back = |(slot, span): (&mut Option<Batched>, &Option<(usize, usize)>)| {
            if let (Some(ep), Some((start, end))) = (slot.as_mut(), span) {
                ep.backup_wave(&out[*start..*end]);
            }
        };
        if self.parallel {
            self.episodes
                .par_iter_mut()
                .zip(self.spans.par_iter())
                .for_each(back);
        } else {
            self.episodes
                .iter_mut()
                .zip(self.spans.iter())
                .for_each(back);
        }
    }
}

/// [`run_lockstep`], also calling `on_finish(i, result)` the moment episode i ends (so a
/// caller can write its results before the batch is over).
pub fn run_lockstep_with(
    jobs: &[Job<'_>],
    backend: &mut dyn RolloutBackend,
    mut on_step: impl FnMut(usize, &StepRecord),
    mut on_finish: impl FnMut(usize, &EpisodeResult),
) -> Result<Vec<EpisodeResult>, EpisodeError> {
    let mut episodes = Vec::with_capacity(jobs.len());
    for job in jobs {
        episodes.push(Some(Batched::start(job.scenario, job.seed, backend)?));
    }
    let mut results: Vec<Option<EpisodeResult>> = (0..jobs.len()).map(|_| None).collect();
    // Two halves take turns on an asynchronous backend; otherwise one group.
    let halves = backend.overlaps_waves() && jobs.len() >= 2;
    let split = if halves { jobs.len() / 2 } else { jobs.len() };
    let mut rest = episodes;
    let second: Vec<Option<Batched>> = rest.split_off(split);
    let mut groups = Vec::new();
    for (first, eps) in [(0, rest), (split, second)] {
        if eps.is_empty() {
            continue;
        }
        let n = eps.len();
        groups.push(Group {
            first,
            episodes: eps,
            own: (0..n).map(|_| Vec::new()).collect(),
            spans: vec![None; n],
            requests: Vec::new(),
            parallel: n >= PARALLEL_EPISODES,
        });
    }
    let mut tickets: Vec<Option<WaveTicket>> = groups.iter().map(|_| None).collect();
    let mut out: Vec<Vec<f64>> = Vec::new();
    loop {
        let mut busy = false;
        for (g, ticket) in groups.iter_mut().zip(tickets.iter_mut()) {
            // Finish this group's wave in flight (the other group's may still run), back
            // it up, and hand out the next one.
            if let Some(t) = ticket.take() {
                let rewards = backend.finish_wave(t)?;
                g.backup(&rewards);
            }
            g.build(backend, &mut on_step, &mut on_finish, &mut results)?;
            if g.requests.is_empty() {
                continue;
            }
            busy = true;
            if halves {
                *ticket = Some(backend.submit_wave(&g.requests)?);
            } else {
                out.resize_with(g.requests.len(), Vec::new);
                backend.simulate(&g.requests, &mut out[..g.requests.len()])?;
                g.backup(&out[..g.requests.len()]);
            }
        }
        if !busy {
            break;
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every episode finishes"))
        .collect())
}
