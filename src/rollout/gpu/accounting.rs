//! Counting the GPU backend's work and memory on the host, from what it allocates and
//! dispatches: the device bytes of a belief, and the floating-point operations of the
//! table solves and of the simulations. `gpomcp bench --memory` prints them; `auto`'s
//! cost model reads them.
//!
//! The operation counts follow the shader's loops (one multiply and one add per term of
//! a dot product; a kernel value as its 3 differences, 6 products, 3 sums and the exp's
//! [`EXP_FLOPS`]); they are counts of what is issued, not of what a device sustains.

use super::cells::{plan_rounds, CellSlots, Tables};
use super::layout::{Precision, MAX_STEPS};
use super::page::PageDims;
use super::reachable_cells;
use crate::env::{CellId, Grid};
use crate::gp::Hyperparams;
use crate::rollout::{BackendError, BeliefId, RewardSpec, RolloutBackend, SimRequest};

/// Operations of the f64 shader's exp (`layout::EXP_F64`): range reduction (6), the
/// degree-13 polynomial by Horner (26) and 2^k by squaring (about 8 for the kernel's
/// |k| < 2^8).
pub const EXP_FLOPS: u64 = 40;

/// One kernel value k(a, b).
pub const KERNEL_FLOPS: u64 = 12 + EXP_FLOPS;

/// Operations of one table job: entries `from..n` of v (each a kernel value, a dot
/// product of length i, a difference and a division), then μ = m + v·β and
/// σ² = s − v·v over all n.
pub fn job_flops(from: u64, n: u64) -> u64 {
    let entries: u64 = (from..n).map(|i| KERNEL_FLOPS + 2 * i + 2).sum();
    entries + 4 * n + 2
}

/// Operations of one simulation of `steps` steps on a belief of `n` samples: step j
/// conditions on the j cells before it (each a kernel value, a dot product of v's over n,
/// a row of the path's factor and a division), then its variance, the square root of
/// its row's pivot and the reward (counted as 8).
pub fn simulation_flops(n: u64, steps: u64) -> u64 {
    (0..steps)
        .map(|j| {
            let conditioning: u64 = (0..j).map(|a| KERNEL_FLOPS + 2 * n + 2 * a + 3).sum();
            conditioning + 2 * j + 1 + 2 + 8
        })
        .sum()
}

/// Device bytes one belief holds on a page of `dims`: its factor, samples, table (v and
/// the cell entries), hash and meta.
pub fn belief_bytes(dims: &PageDims, p: Precision) -> BeliefBytes {
    BeliefBytes {
        factor: dims.tri() * p.bytes(),
        samples: dims.n_cap as u64 * p.sample_bytes(),
        table: dims.cell_cap as u64 * (dims.n_cap as u64 * p.bytes() + p.cell_entry_bytes()),
        hash: dims.hash_cap as u64 * 8,
        meta: p.meta_bytes(),
    }
}

/// [`belief_bytes`]' parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BeliefBytes {
    pub factor: u64,
    pub samples: u64,
    pub table: u64,
    pub hash: u64,
    pub meta: u64,
}

impl BeliefBytes {
    pub fn total(&self) -> u64 {
        self.factor + self.samples + self.table + self.hash + self.meta
    }
}

/// What the backend issued, summed since it was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TableCounts {
    /// Planning calls begun.
    pub calls: u64,
    /// Submissions (a wave is one unless its cells overflow a table).
    pub rounds: u64,
    /// Cells solved from scratch.
    pub cold: u64,
    /// Cells extended by the samples since their last solve.
    pub extended: u64,
    /// Entries of v computed (cold and extended).
    pub entries: u64,
    pub table_flops: u64,
    pub simulations: u64,
    pub simulation_flops: u64,
    /// Σ over simulations of steps·(steps − 1)/2: the terms that condition a step on
    /// the ones before it (each a dot product over n).
    pub conditioning_terms: u64,
}

impl TableCounts {
    /// The counts since `earlier` (a copy taken then).
    pub fn since(&self, earlier: &TableCounts) -> TableCounts {
        TableCounts {
            calls: self.calls - earlier.calls,
            rounds: self.rounds - earlier.rounds,
            cold: self.cold - earlier.cold,
            extended: self.extended - earlier.extended,
            entries: self.entries - earlier.entries,
            table_flops: self.table_flops - earlier.table_flops,
            simulations: self.simulations - earlier.simulations,
            simulation_flops: self.simulation_flops - earlier.simulation_flops,
            conditioning_terms: self.conditioning_terms - earlier.conditioning_terms,
        }
    }

    /// Adds one simulation of `steps` steps on `n` samples.
    pub fn add_simulation(&mut self, n: u32, steps: usize) {
        let s = steps as u64;
        self.simulations += 1;
        self.simulation_flops += simulation_flops(n as u64, s);
        self.conditioning_terms += s * s.saturating_sub(1) / 2;
    }

    /// Adds one job of entries `from..n`.
    pub fn add_job(&mut self, from: u32, n: u32) {
        if from == 0 {
            self.cold += 1;
        } else {
            self.extended += 1;
        }
        self.entries += (n - from) as u64;
        self.table_flops += job_flops(from as u64, n as u64);
    }
}

/// One planning call's counts, as [`Counting`] records them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CallCount {
    /// Real samples of the belief during the call.
    pub n: u32,
    /// Cells within reach of the call's root: what a table solved from scratch for every
    /// reachable cell at each call (the GPU backend before its tables were lazy) held.
    pub reach: u32,
    /// The call's depth (`begin_call`'s `max_depth`: shorter near an episode's end).
    pub max_depth: u32,
    /// What the GPU backend issues for the call.
    pub counts: TableCounts,
}

impl CallCount {
    /// FLOPs the from-scratch table would have issued for the call.
    pub fn full_table_flops(&self) -> u64 {
        self.reach as u64 * job_flops(0, self.n as u64)
    }
}

/// A model belief of [`Counting`].
struct ModelBelief {
    grid: Grid,
    slots: CellSlots,
    n: u32,
}

impl Tables for Vec<Option<ModelBelief>> {
    fn table(&mut self, belief: u32) -> Option<(&Grid, &mut CellSlots, u32)> {
        let b = self.get_mut(belief as usize)?.as_mut()?;
        Some((&b.grid, &mut b.slots, b.n))
    }
}

/// A backend that computes with `inner` and counts what the GPU backend (with the same
/// depth and table size) would issue for the same calls: the same table planning
/// ([`super::cells::plan_rounds`]) on the host, no device needed. Used by
/// `gpomcp bench --memory`; a test holds its counts to the GPU backend's.
pub struct Counting<B> {
    inner: B,
    beliefs: Vec<Option<ModelBelief>>,
    max_depth: u32,
    table_cells: u32,
    stamp: u64,
    counts: TableCounts,
    calls: Vec<CallCount>,
    /// The call in progress: counts at its start, n, reach and depth.
    open_call: Option<(TableCounts, u32, u32, u32)>,
}

impl<B: RolloutBackend> Counting<B> {
    pub fn new(inner: B, max_depth: u32, table_cells: u32) -> Self {
        Self {
            inner,
            beliefs: Vec::new(),
            max_depth: max_depth.min(MAX_STEPS),
            table_cells: table_cells.max(super::MIN_TABLE_CELLS),
            stamp: 0,
            counts: TableCounts::default(),
            calls: Vec::new(),
            open_call: None,
        }
    }

    /// Everything counted so far.
    pub fn counts(&self) -> TableCounts {
        self.counts
    }

    /// Each finished planning call's counts, in order.
    pub fn calls(&mut self) -> &[CallCount] {
        self.close_call();
        &self.calls
    }

    fn close_call(&mut self) {
        if let Some((start, n, reach, max_depth)) = self.open_call.take() {
            self.calls.push(CallCount {
                n,
                reach,
                max_depth,
                counts: self.counts.since(&start),
            });
        }
    }
}

impl<B: RolloutBackend> RolloutBackend for Counting<B> {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn open_belief(
        &mut self,
        grid: &Grid,
        hyp: Hyperparams,
        reward: RewardSpec,
    ) -> Result<BeliefId, BackendError> {
        let id = self.inner.open_belief(grid, hyp, reward)?;
        // The GPU backend's table size: its cap, or the largest reach if smaller.
        let open = Grid {
            blocked: None,
            ..grid.clone()
        };
        let centre = grid.cell(grid.dims.map(|d| d / 2));
        let reach = reachable_cells(&open, centre, self.max_depth).len() as u32;
        let b = ModelBelief {
            grid: grid.clone(),
            slots: CellSlots::new(reach.min(self.table_cells)),
            n: 0,
        };
        let i = id.0 as usize;
        if self.beliefs.len() <= i {
            self.beliefs.resize_with(i + 1, || None);
        }
        self.beliefs[i] = Some(b);
        Ok(id)
    }

    fn observe(&mut self, belief: BeliefId, cell: CellId, value: f64) -> Result<(), BackendError> {
        self.inner.observe(belief, cell, value)?;
        if let Some(Some(b)) = self.beliefs.get_mut(belief.0 as usize) {
            b.n += 1;
        }
        Ok(())
    }

    fn close_belief(&mut self, belief: BeliefId) {
        self.inner.close_belief(belief);
        if let Some(b) = self.beliefs.get_mut(belief.0 as usize) {
            *b = None;
        }
    }

    fn begin_call(&mut self, belief: BeliefId, root: CellId, max_depth: u32) {
        self.inner.begin_call(belief, root, max_depth);
        self.close_call();
        self.counts.calls += 1;
        if let Some(Some(b)) = self.beliefs.get(belief.0 as usize) {
            let reach = reachable_cells(&b.grid, root, max_depth.min(self.max_depth)).len();
            let mut start = self.counts;
            start.calls -= 1;
            self.open_call = Some((start, b.n, reach as u32, max_depth));
        }
    }

    fn simulate(
        &mut self,
        requests: &[SimRequest],
        out: &mut [Vec<f64>],
    ) -> Result<(), BackendError> {
        self.inner.simulate(requests, out)?;
        let rounds = plan_rounds(
            &mut self.beliefs,
            requests,
            MAX_STEPS as usize,
            &mut self.stamp,
        )
        .map_err(|e| BackendError::Capacity(format!("{e:?}")))?;
        for round in &rounds {
            self.counts.rounds += 1;
            for part in &round.beliefs {
                let n = self.beliefs[part.belief as usize]
                    .as_ref()
                    .map_or(0, |b| b.n);
                for j in &part.jobs {
                    self.counts.add_job(j.from, n);
                }
            }
        }
        for r in requests {
            let n = self.beliefs[r.belief as usize].as_ref().map_or(0, |b| b.n);
            self.counts.add_simulation(n, r.num_steps());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cold_solve_is_quadratic_and_an_extension_linear() {
        // n = 3 from scratch: entries i = 0, 1, 2 cost K + 2, K + 4, K + 6; then 4·3 + 2.
        let k = KERNEL_FLOPS;
        assert_eq!(job_flops(0, 3), 3 * k + 12 + 14);
        // One new sample (entry 2 only): K + 6, then the same 14.
        assert_eq!(job_flops(2, 3), k + 6 + 14);
        // n = 200: ≈ n² = 40,000 for the dot products, plus n kernels.
        let cold = job_flops(0, 200);
        assert_eq!(cold, 200 * k + 200 * 199 + 400 + 802);
        // An extension by one sample is linear: its entry, then μ and σ² (6n + K + 4).
        assert_eq!(job_flops(199, 200), k + 400 + 802);
        assert!(job_flops(199, 200) * 40 < cold);
    }

    #[test]
    fn simulation_flops_count_each_step_against_the_ones_before() {
        // Two steps, n = 1: step 0 has no conditioning (1 + 2 + 8 = 11 with its variance),
        // step 1 one term (K + 2 + 0 + 3) plus 2 + 1 + 2 + 8.
        let k = KERNEL_FLOPS;
        assert_eq!(simulation_flops(1, 2), 11 + (k + 5) + 13);
        assert_eq!(simulation_flops(5, 0), 0);
    }

    #[test]
    fn a_belief_of_two_hundred_samples_and_two_thousand_cells_fits_four_megabytes() {
        let d = PageDims::fit(200, 2048, 1 << 30, Precision::F64).unwrap();
        let b = belief_bytes(&d, Precision::F64);
        // v: 2048 × 200 × 8 B; entries 2048 × 24 B; factor 200·201/2 × 8 B.
        assert_eq!(b.table, 2048 * (1600 + 24));
        assert_eq!(b.factor, 20_100 * 8);
        assert!(b.total() <= 4_000_000, "{}", b.total());
    }
}
