//! The CPU rollout backend (f64): the reference numbers every other backend is held to.
//!
//! Requests of different beliefs run in parallel on a rayon pool; the requests of one
//! belief run in order on one thread, because they share that belief's per-cell cache.

use rayon::prelude::*;

use super::{walk_cells, BackendError, BeliefId, RewardSpec, RolloutBackend, SimRequest};
use crate::env::{CellId, Grid};
use crate::gp::cache::PosteriorCache;
use crate::gp::fantasy::PathConditioner;
use crate::gp::{dot, Gp, Hyperparams};

/// One episode's belief: the real-data GP and its per-cell cache.
#[derive(Debug)]
struct CpuBelief {
    grid: Grid,
    gp: Gp,
    cache: PosteriorCache,
    reward: RewardSpec,
    /// Scratch reused across simulations.
    scratch: Scratch,
}

#[derive(Debug, Default)]
struct Scratch {
    cells: Vec<CellId>,
    slots: Vec<u32>,
    kn: Vec<f64>,
    path: PathConditioner,
}

impl CpuBelief {
    /// Per-step rewards of one simulation (see [`crate::gp::fantasy`] for the math).
    fn simulate(&mut self, req: &SimRequest, out: &mut Vec<f64>) {
        out.clear();
        let s = &mut self.scratch;
        walk_cells(&self.grid, req, &mut s.cells);
        s.slots.clear();
        for &c in &s.cells {
            s.slots.push(self.cache.slot(&self.gp, &self.grid, c));
        }
        s.path.clear();
        let kernel = *self.gp.kernel();
        let noise = self.gp.hyperparams().noise;
        for j in 0..s.slots.len() {
            let pj = self.cache.get(s.slots[j]);
            s.kn.clear();
            for &sa in &s.slots[..j] {
                let pa = self.cache.get(sa);
                s.kn.push(kernel.eval(&pa.point, &pj.point) - dot(&pa.v, &pj.v));
            }
            let var = s.path.push(&s.kn, pj.var, noise);
            out.push(self.reward.reward(pj.mean, var + noise));
        }
    }
}

/// The CPU backend.
pub struct CpuBackend {
    beliefs: Vec<Option<CpuBelief>>,
    pool: Option<rayon::ThreadPool>,
    threads: usize,
}

/// The threads a `--threads` value means: 0 = all cores.
pub fn resolve_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

impl CpuBackend {
    /// A backend on `threads` threads (1 = the calling thread only; 0 = all cores).
    pub fn new(threads: usize) -> Self {
        let threads = resolve_threads(threads);
        let pool = (threads > 1).then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a rayon pool of a positive size builds")
        });
        Self {
            beliefs: Vec::new(),
            pool,
            threads,
        }
    }

    fn belief_mut(&mut self, id: BeliefId) -> Result<&mut CpuBelief, BackendError> {
        self.beliefs
            .get_mut(id.0 as usize)
            .and_then(Option::as_mut)
            .ok_or(BackendError::UnknownBelief(id.0))
    }
}

impl RolloutBackend for CpuBackend {
    fn name(&self) -> String {
        format!(
            "cpu ({} thread{})",
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        )
    }

    fn open_belief(
        &mut self,
        grid: &Grid,
        hyp: Hyperparams,
        reward: RewardSpec,
    ) -> Result<BeliefId, BackendError> {
        let belief = CpuBelief {
            grid: grid.clone(),
            gp: Gp::new(hyp)?,
            cache: PosteriorCache::new(),
            reward,
            scratch: Scratch::default(),
        };
        Ok(BeliefId(
            super::insert_slot(&mut self.beliefs, belief) as u32
        ))
    }

    fn observe(&mut self, id: BeliefId, cell: CellId, value: f64) -> Result<(), BackendError> {
        let b = self.belief_mut(id)?;
        let p = b.grid.point(cell);
        b.gp.push(p, value)?;
        Ok(())
    }

    fn close_belief(&mut self, id: BeliefId) {
        if let Some(b) = self.beliefs.get_mut(id.0 as usize) {
            *b = None;
        }
    }

    fn begin_call(&mut self, id: BeliefId, _root: CellId, _max_depth: u32) {
        if let Ok(b) = self.belief_mut(id) {
            b.cache.begin_call();
        }
    }

    fn simulate(
        &mut self,
        requests: &[SimRequest],
        out: &mut [Vec<f64>],
    ) -> Result<(), BackendError> {
        assert_eq!(requests.len(), out.len(), "one output per request");
        if let Some(r) = requests.iter().find(|r| {
            self.beliefs
                .get(r.belief as usize)
                .is_none_or(Option::is_none)
        }) {
            return Err(BackendError::UnknownBelief(r.belief));
        }
        if self.pool.is_none() {
            // Belief by belief (a stable sort keeps each belief's requests in order): the
            // belief's cache stays hot instead of alternating between beliefs.
            let mut order: Vec<usize> = (0..requests.len()).collect();
            order.sort_by_key(|&i| requests[i].belief);
            for i in order {
                let b = self.beliefs[requests[i].belief as usize]
                    .as_mut()
                    .expect("requests name open beliefs");
                b.simulate(&requests[i], &mut out[i]);
            }
            return Ok(());
        }
        // Group the outputs by belief, then let each belief's group run on one thread.
        let mut groups: Vec<Vec<(usize, &mut Vec<f64>)>> =
            (0..self.beliefs.len()).map(|_| Vec::new()).collect();
        for (i, o) in out.iter_mut().enumerate() {
            groups[requests[i].belief as usize].push((i, o));
        }
        let pool = self.pool.as_ref().expect("checked above");
        let beliefs = &mut self.beliefs;
        pool.install(|| {
            beliefs
                .par_iter_mut()
                .zip(groups.par_iter_mut())
                .for_each(|(b, group)| {
                    if let Some(b) = b.as_mut() {
                        for (i, o) in group.iter_mut() {
                            b.simulate(&requests[*i], o);
                        }
                    }
                });
        });
        Ok(())
    }

    fn walk(&mut self, request: &SimRequest) -> Vec<CellId> {
        let b = self.beliefs[request.belief as usize]
            .as_ref()
            .expect("requests name open beliefs");
        let mut cells = Vec::new();
        walk_cells(&b.grid, request, &mut cells);
        cells
    }
}
