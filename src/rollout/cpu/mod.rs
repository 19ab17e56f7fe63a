//! The CPU rollout backend (f64): the reference numbers every other backend is held to.
//!
//! Requests of different beliefs run in parallel on a rayon pool; the requests of one
//! belief run in order on one thread, because they share that belief's per-cell cache.

use rayon::prelude::*;

use super::objective::Objective;
use super::{walk_cells, BackendError, BeliefId, RewardSpec, RolloutBackend, SimRequest};
use crate::env::{CellId, Grid};
use crate::gp::{path_values_len, Gp, Hyperparams};

pub mod cache;
pub mod gram;
pub mod path;

use crate::simd::{kernel_path_values, Simd};
use cache::PosteriorCache;
use path::PathSolver;

/// One episode's belief: the real-data GP and its per-cell cache.
#[derive(Debug)]
struct CpuBelief {
    grid: Grid,
    gp: Gp,
    cache: PosteriorCache,
    objective: Objective,
    simd: Simd,
    /// Scratch reused across simulations.
    scratch: Scratch,
}

#[derive(Debug, Default)]
struct Scratch {
    cells: Vec<CellId>,
    slots: Vec<u32>,
    stale: Vec<u32>,
    /// kn(x_j, x_j) of the path's steps (the rest of kn lives in `path`).
    kn_self: Vec<f64>,
    /// v_a · v_j of the pairs a < j of the path's cells, j by j.
    gram: Vec<f64>,
    /// The path's cell coordinates, one array per dimension.
    coords: [Vec<f64>; 3],
    /// k(x_a, x_j) of the pairs a < j of the path's cells, j by j.
    kvals: Vec<f64>,
    var: Vec<f64>,
    path: PathSolver,
}

impl CpuBelief {
    /// Per-step rewards of one simulation (see [`crate::gp::fantasy`] for the math).
    ///
    /// The same arithmetic as conditioning step by step with
    /// [`crate::gp::fantasy::PathConditioner`] on `kn(a, j) = k(a, j) − v_a · v_j`, done
    /// in an order the CPU runs faster: first every out-of-date cell of the path together,
    /// then the kernel values k(a, j) of all the path's pairs in one call, then the Gram
    /// products v_a · v_j of all the pairs in register tiles ([`gram::path_gram`]), then the
    /// fantasy variances column by column ([`PathSolver`]).
    fn simulate(&mut self, req: &SimRequest, out: &mut Vec<f64>) {
        out.clear();
        let Scratch {
            cells,
            slots,
            stale,
            kn_self,
            gram,
            coords,
            kvals,
            var,
            path,
        } = &mut self.scratch;
        walk_cells(&self.grid, req, cells);
        slots.clear();
        stale.clear();
        for &c in cells.iter() {
            let slot = self.cache.lookup(&self.grid, c);
            slots.push(slot);
            if !self.cache.is_current(slot, &self.gp) && !stale.contains(&slot) {
                stale.push(slot);
            }
        }
        self.cache.update(&self.gp, self.simd, stale);
        let d = slots.len();
        let kernel = *self.gp.kernel();
        let noise = self.gp.hyperparams().noise;
        kn_self.clear();
        for c in coords.iter_mut() {
            c.clear();
        }
        for &slot in slots.iter() {
            let p = self.cache.get(slot).point;
            for (c, x) in coords.iter_mut().zip(p) {
                c.push(x);
            }
        }
        // k(x_a, x_j) of every pair a < j of the path (j by j), in one call: a few hundred
        // kernel values fill the SIMD registers where one step's few would not.
        kvals.resize(path_values_len(d), 0.0);
        let [c0, c1, c2] = &*coords;
        kernel_path_values(self.simd, &kernel, [c0, c1, c2], d, kvals);
        // v_a · v_j of every pair, in register tiles.
        gram.resize(d * d.saturating_sub(1) / 2, 0.0);
        gram::path_gram(self.simd, &self.cache.vectors(slots), self.gp.len(), gram);
        let (kn, stride) = path.begin(d);
        let mut first = 0;
        for j in 0..d {
            kn_self.push(self.cache.get(slots[j]).var);
            let row = first..first + j;
            for (a, (&g, &k)) in gram[row.clone()].iter().zip(&kvals[row]).enumerate() {
                kn[a * stride + j] = k - g;
            }
            first += j;
        }
        path.solve(self.simd, kn_self, noise, var);
        for (&slot, &var) in slots.iter().zip(var.iter()) {
            let p = self.cache.get(slot);
            out.push(self.objective.step_reward(p.mean, var, noise));
        }
    }
}

/// The CPU backend.
pub struct CpuBackend {
    beliefs: Vec<Option<CpuBelief>>,
    pool: Option<rayon::ThreadPool>,
    threads: usize,
    simd: Simd,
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
    /// A backend on `threads` threads (1 = the calling thread only; 0 = all cores), with
    /// the kernels `GPOMCP_SIMD` asks for, by default the fastest this CPU runs. Every
    /// level gives the same bits, so a bad value only costs speed here: it falls back to
    /// [`Simd::best`]; the CLI and [`super::make_backend`] refuse it ([`Self::from_env`]).
    pub fn new(threads: usize) -> Self {
        Self::with_simd(threads, Simd::from_env_or_best())
    }

    /// [`Self::new`], refusing a bad `GPOMCP_SIMD`.
    pub fn from_env(threads: usize) -> Result<Self, crate::simd::SimdError> {
        Ok(Self::with_simd(threads, Simd::from_env()?))
    }

    /// A backend whose kernels run at `simd`'s instruction-set level ([`Simd::SCALAR`]:
    /// the portable reference code).
    pub fn with_simd(threads: usize, simd: Simd) -> Self {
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
            simd,
        }
    }

    /// The cells a request visits after its root (tree steps, then rollout steps), as
    /// this backend walks them: the check that backends walk identically compares it with
    /// [`super::gpu::GpuBackend::walk`]. (Not on [`RolloutBackend`]: only tests need it.)
    pub fn walk(&self, request: &SimRequest) -> Vec<CellId> {
        let b = self.beliefs[request.belief as usize]
            .as_ref()
            .expect("requests name open beliefs");
        let mut cells = Vec::new();
        walk_cells(&b.grid, request, &mut cells);
        cells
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
            objective: Objective::new(reward),
            simd: self.simd,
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
        b.objective.observe(value);
        Ok(())
    }

    fn close_belief(&mut self, id: BeliefId) {
        if let Some(b) = self.beliefs.get_mut(id.0 as usize) {
            *b = None;
        }
    }

    fn begin_call(&mut self, id: BeliefId, root: CellId, max_depth: u32) {
        if let Ok(b) = self.belief_mut(id) {
            b.cache.begin_call();
            let grid = &b.grid;
            b.objective.begin_call(&b.gp, grid, root, || {
                super::gpu::reachable_cells(grid, root, max_depth)
            });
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
}
