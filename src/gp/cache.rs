//! Per-cell posterior caches that survive new real samples.
//!
//! A simulation touches up to `horizon` cells and needs v = L⁻¹ k(X, x) of each (for μ, the
//! variance and every kn(a, b)). Solving for v costs O(n²); but L only gains rows, so a v
//! computed for n samples is extended to n + 1 with one dot product. Cells the robot keeps
//! planning around (the next few steps) are therefore paid for once, then maintained at O(n)
//! per real sample. Cells not touched for [`KEEP_CALLS`] planning calls are dropped.

use std::collections::HashMap;

use super::{dot, Gp};
use crate::env::{CellId, Grid};

/// How many planning calls an untouched cell stays cached.
pub const KEEP_CALLS: u64 = 2;

/// The real-data posterior at one cell.
#[derive(Debug, Clone)]
pub struct CellPosterior {
    /// Workspace coordinates of the cell.
    pub point: [f64; 3],
    /// v = L⁻¹ k(X, x), for all n real samples.
    pub v: Vec<f64>,
    /// Posterior mean μ(x).
    pub mean: f64,
    /// Latent posterior variance kn(x, x) (not clamped: the fantasy update clamps).
    pub var: f64,
    /// n at which `mean` and `var` were computed.
    n: usize,
    /// The planning call (generation) that last touched this cell.
    last_used: u64,
}

/// Cache of [`CellPosterior`]s for one belief.
#[derive(Debug, Default)]
pub struct PosteriorCache {
    slots: Vec<CellPosterior>,
    index: HashMap<CellId, u32>,
    free: Vec<u32>,
    generation: u64,
}

impl PosteriorCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a planning call: evicts cells untouched for [`KEEP_CALLS`] calls.
    pub fn begin_call(&mut self) {
        self.generation += 1;
        let (gen, slots, free) = (self.generation, &self.slots, &mut self.free);
        self.index.retain(|_, &mut s| {
            let keep = slots[s as usize].last_used + KEEP_CALLS >= gen;
            if !keep {
                free.push(s);
            }
            keep
        });
    }

    /// Number of cached cells.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The slot of `cell`, brought up to date with `gp` (computed or extended).
    pub fn slot(&mut self, gp: &Gp, grid: &Grid, cell: CellId) -> u32 {
        let s = match self.index.get(&cell) {
            Some(&s) => s,
            None => {
                let fresh = CellPosterior {
                    point: grid.point(cell),
                    v: Vec::with_capacity(gp.len() + 8),
                    mean: 0.0,
                    var: 0.0,
                    n: usize::MAX,
                    last_used: 0,
                };
                let s = match self.free.pop() {
                    Some(s) => {
                        let old = &mut self.slots[s as usize];
                        let mut v = std::mem::take(&mut old.v);
                        v.clear();
                        *old = CellPosterior { v, ..fresh };
                        s
                    }
                    None => {
                        self.slots.push(fresh);
                        (self.slots.len() - 1) as u32
                    }
                };
                self.index.insert(cell, s);
                s
            }
        };
        let p = &mut self.slots[s as usize];
        p.last_used = self.generation;
        if p.n != gp.len() {
            gp.extend_v(&p.point, &mut p.v);
            p.mean = gp.hyperparams().mean + dot(&p.v, gp.beta());
            p.var = gp.kernel().diag() - dot(&p.v, &p.v);
            p.n = gp.len();
        }
        s
    }

    /// The posterior of a slot returned by [`Self::slot`].
    pub fn get(&self, slot: u32) -> &CellPosterior {
        &self.slots[slot as usize]
    }
}
