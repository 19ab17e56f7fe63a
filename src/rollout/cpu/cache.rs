//! Per-cell posterior caches that survive new real samples.
//!
//! A simulation touches up to `horizon` cells and needs v = L⁻¹ k(X, x) of each (for μ, the
//! variance and every kn(a, b)). Solving for v costs O(n²); but L only gains rows, so a v
//! computed for n samples is extended to n + 1 with one dot product. Cells the robot keeps
//! planning around (the next few steps) are therefore paid for once, then maintained at O(n)
//! per real sample. Cells not touched for [`KEEP_CALLS`] planning calls are dropped.
//!
//! The cells of one simulation that are out of date are brought up to date together
//! ([`PosteriorCache::update`]): row i of L is shared by every cell's i-th substitution
//! step, so the cells' dot products with it run as one multi-operand kernel
//! ([`crate::simd::dots`]) instead of one latency-bound dot product after another. Every
//! entry is computed by the same operations as [`Gp::extend_v`], so the bits are the same.

use crate::env::{CellId, Grid};
use crate::gp::{Gp, VALUE_BLOCK};
use crate::simd::{dot1, dots, kernel_values, substitute, Operands, Simd};

/// How many planning calls an untouched cell stays cached.
pub const KEEP_CALLS: u64 = 2;

/// Cells per page of the cell → slot map.
const PAGE_BITS: u32 = 10;
const PAGE: usize = 1 << PAGE_BITS;
/// A page entry of an uncached cell.
const ABSENT: u32 = u32::MAX;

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
    /// n at which `mean` and `var` were computed (`usize::MAX`: never).
    n: usize,
    /// The planning call (generation) that last touched this cell.
    last_used: u64,
    /// The cell, while the slot holds one (`None`: on the free list).
    cell: Option<CellId>,
}

/// Cache of [`CellPosterior`]s for one belief.
#[derive(Debug, Default)]
pub struct PosteriorCache {
    slots: Vec<CellPosterior>,
    /// Cell → slot, [`PAGE`] cells per page, a page allocated when one of its cells is
    /// first cached (the cells a robot plans over cluster around it): two loads per
    /// lookup and no hashing (the hashed lookup was ≈ 3 % of an episode's profile).
    /// Which slot a cell gets never reaches the results.
    pages: Vec<Option<Box<[u32; PAGE]>>>,
    /// Slots holding a cell.
    live: usize,
    free: Vec<u32>,
    generation: u64,
    /// Scratch of [`Self::update`].
    row_dots: Vec<f64>,
    /// Scratch of [`Self::update`]: the first missing entry of each stale cell's v.
    starts: Vec<usize>,
}

impl PosteriorCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a planning call: evicts cells untouched for [`KEEP_CALLS`] calls.
    pub fn begin_call(&mut self) {
        self.generation += 1;
        let gen = self.generation;
        for (s, p) in self.slots.iter_mut().enumerate() {
            let Some(cell) = p.cell else { continue };
            if p.last_used + KEEP_CALLS < gen {
                let (page, off) = page_of(cell);
                if let Some(page) = self.pages[page].as_mut() {
                    page[off] = ABSENT;
                }
                p.cell = None;
                self.free.push(s as u32);
                self.live -= 1;
            }
        }
    }

    /// Number of cached cells.
    pub fn len(&self) -> usize {
        self.live
    }

    pub fn is_empty(&self) -> bool {
        self.live == 0
    }

    /// The slot of `cell` (a new, not yet computed one if the cell is not cached), marked
    /// as used in this planning call. Its posterior is current once [`Self::update`] has
    /// run on it (see [`Self::is_current`]).
    pub fn lookup(&mut self, grid: &Grid, cell: CellId) -> u32 {
        let (page, off) = page_of(cell);
        if page >= self.pages.len() {
            self.pages.resize_with(page + 1, || None);
        }
        let entries = self.pages[page].get_or_insert_with(|| Box::new([ABSENT; PAGE]));
        let s = match entries[off] {
            ABSENT => {
                let s = match self.free.pop() {
                    Some(s) => {
                        let old = &mut self.slots[s as usize];
                        old.point = grid.point(cell);
                        old.v.clear();
                        old.n = usize::MAX;
                        old.cell = Some(cell);
                        s
                    }
                    None => {
                        self.slots.push(CellPosterior {
                            point: grid.point(cell),
                            v: Vec::new(),
                            mean: 0.0,
                            var: 0.0,
                            n: usize::MAX,
                            last_used: 0,
                            cell: Some(cell),
                        });
                        (self.slots.len() - 1) as u32
                    }
                };
                entries[off] = s;
                self.live += 1;
                s
            }
            s => s,
        };
        self.slots[s as usize].last_used = self.generation;
        s
    }

    /// Whether a slot's posterior is that of `gp` (its n samples).
    pub fn is_current(&self, slot: u32, gp: &Gp) -> bool {
        self.slots[slot as usize].n == gp.len()
    }

    /// Brings the posteriors of `stale` (distinct slots) up to date with `gp`: v extended
    /// by forward substitution to all n samples, then μ and the variance. Reorders `stale`.
    pub fn update(&mut self, gp: &Gp, simd: Simd, stale: &mut [u32]) {
        let n = gp.len();
        let kernel = gp.kernel();
        // Shortest v first: at row i the cells that need entry i are then a prefix.
        stale.sort_unstable_by_key(|&s| self.slots[s as usize].v.len());
        // Each cell's missing entries start as its kernel values k(x_i, x), all at once
        // (whole registers of samples), and are substituted in place below.
        self.starts.clear();
        for &s in stale.iter() {
            let p = &mut self.slots[s as usize];
            let start = p.v.len();
            self.starts.push(start);
            // Straight into v (no copy through a scratch buffer): padded to whole blocks
            // when a block or more is missing, the padding's values then dropped; mostly
            // one or two entries (a sample since the cell's last use) otherwise.
            let cols = if n - start >= VALUE_BLOCK {
                gp.input_columns_padded(start)
            } else {
                gp.input_columns(start)
            };
            p.v.resize(start + cols[0].len(), 0.0);
            kernel_values(simd, kernel, cols, &p.point, &mut p.v[start..]);
            p.v.truncate(n);
        }
        let first_row = self.starts.first().map_or(n, |&s| s);
        // The rows only the first (shortest) cell needs — all of a cell computed from
        // scratch, mostly, as the others are a sample or two behind — in one call.
        let alone = first_row..self.starts.get(1).map_or(n, |&s| s);
        let mut active = 0;
        if let Some(&s0) = stale.first() {
            substitute(
                simd,
                gp.factor_packed(),
                &mut self.slots[s0 as usize].v,
                alone.clone(),
            );
            active = 1;
        }
        for i in alone.end..n {
            while active < stale.len() && self.starts[active] == i {
                active += 1;
            }
            let li = gp.factor_row(i);
            self.row_dots.resize(active, 0.0);
            let vs = SlotVectors {
                slots: &self.slots,
                ids: &stale[..active],
            };
            dots(simd, &li[..i], &vs, &mut self.row_dots);
            for (&s, &d) in stale[..active].iter().zip(&self.row_dots) {
                let p = &mut self.slots[s as usize];
                // The operations of `Gp::extend_v`, in its order: (k − L_i · v) / L_ii.
                p.v[i] = (p.v[i] - d) / li[i];
            }
        }
        // μ = m + v · β and var = k(x, x) − v · v, as `Gp`'s formulas compute them.
        self.row_dots.resize(stale.len(), 0.0);
        let vs = SlotVectors {
            slots: &self.slots,
            ids: stale,
        };
        dots(simd, &gp.beta()[..n], &vs, &mut self.row_dots);
        for (&s, &vb) in stale.iter().zip(&self.row_dots) {
            let p = &mut self.slots[s as usize];
            p.mean = gp.hyperparams().mean + vb;
            p.var = kernel.diag() - dot1(simd, &p.v, &p.v);
            p.n = n;
        }
    }

    /// The posterior of a slot returned by [`Self::lookup`].
    pub fn get(&self, slot: u32) -> &CellPosterior {
        &self.slots[slot as usize]
    }

    /// The v vectors of `slots`, as the operands of one [`dots`] call (no list of slices
    /// built per call: that allocation was a few per cent of an episode).
    pub fn vectors<'a>(&'a self, slots: &'a [u32]) -> SlotVectors<'a> {
        SlotVectors {
            slots: &self.slots,
            ids: slots,
        }
    }
}

/// The page of the cell → slot map holding `cell`, and the cell's place in it.
#[inline]
fn page_of(cell: CellId) -> (usize, usize) {
    ((cell >> PAGE_BITS) as usize, cell as usize & (PAGE - 1))
}

/// The v vectors of some cached cells, by slot: [`Operands`] for [`dots`].
#[derive(Debug, Clone, Copy)]
pub struct SlotVectors<'a> {
    slots: &'a [CellPosterior],
    ids: &'a [u32],
}

impl Operands for SlotVectors<'_> {
    #[inline(always)]
    fn count(&self) -> usize {
        self.ids.len()
    }
    #[inline(always)]
    fn get(&self, k: usize, n: usize) -> &[f64] {
        let v = &self.slots[self.ids[k] as usize].v;
        assert!(v.len() >= n, "operand {k} has {} < {n} elements", v.len());
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::{dot, Hyperparams};

    /// The slot of `cell`, brought up to date with `gp` on its own.
    fn slot(cache: &mut PosteriorCache, gp: &Gp, grid: &Grid, cell: CellId) -> u32 {
        let s = cache.lookup(grid, cell);
        if !cache.is_current(s, gp) {
            cache.update(gp, Simd::SCALAR, &mut [s]);
        }
        s
    }

    fn gp_with(n: usize) -> (Gp, Grid) {
        let grid = Grid {
            dims: [9, 8, 7],
            origin: [0.0; 3],
            step: [0.6, 0.6, 0.15],
            actions: vec![[0, 0, 0]],
            blocked: None,
        };
        let mut gp = Gp::new(Hyperparams {
            mean: 0.02,
            outputscale: 0.03,
            lengthscales: [1.4, 1.4, 0.9],
            noise: 0.001,
        })
        .unwrap();
        for i in 0..n as u32 {
            let c = grid.cell([(i * 5) % 9, (i * 3) % 8, (i * 2) % 7]);
            gp.push(grid.point(c), ((i as f64) * 0.7).sin()).unwrap();
        }
        (gp, grid)
    }

    /// The posterior by `Gp`'s own one-cell formulas.
    fn reference(gp: &Gp, point: &[f64; 3]) -> (Vec<f64>, f64, f64) {
        let v = gp.solve_v(point);
        let mean = gp.hyperparams().mean + dot(&v, gp.beta());
        let var = gp.kernel().diag() - dot(&v, &v);
        (v, mean, var)
    }

    #[test]
    fn batched_updates_equal_the_one_cell_formulas_bit_for_bit() {
        // Cells cached at different n (cold, one sample behind, several behind) updated in
        // one batch, at every kernel level.
        for simd in Simd::available() {
            let (mut gp, grid) = gp_with(3);
            let mut cache = PosteriorCache::new();
            let cells: Vec<CellId> = (0..11).map(|i| grid.cell([i % 9, i % 8, i % 7])).collect();
            for &c in &cells[..4] {
                slot(&mut cache, &gp, &grid, c);
            }
            let (extra, _) = gp_with(40);
            for i in 3..40 {
                gp.push(extra.inputs()[i], 0.1 * i as f64).unwrap();
                if i == 20 {
                    for &c in &cells[4..7] {
                        slot(&mut cache, &gp, &grid, c);
                    }
                }
            }
            let mut stale: Vec<u32> = cells.iter().map(|&c| cache.lookup(&grid, c)).collect();
            assert!(stale.iter().all(|&s| !cache.is_current(s, &gp)));
            cache.update(&gp, simd, &mut stale);
            for &c in &cells {
                let s = cache.lookup(&grid, c);
                assert!(cache.is_current(s, &gp));
                let p = cache.get(s);
                let (v, mean, var) = reference(&gp, &grid.point(c));
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&p.v), bits(&v), "level {}", simd.level());
                assert_eq!(p.mean.to_bits(), mean.to_bits());
                assert_eq!(p.var.to_bits(), var.to_bits());
            }
        }
    }

    #[test]
    fn untouched_cells_are_evicted_after_keep_calls() {
        let (gp, grid) = gp_with(5);
        let mut cache = PosteriorCache::new();
        let (a, b) = (grid.cell([1, 1, 1]), grid.cell([2, 2, 2]));
        slot(&mut cache, &gp, &grid, a);
        for _ in 0..KEEP_CALLS {
            cache.begin_call();
            slot(&mut cache, &gp, &grid, b);
        }
        assert_eq!(cache.len(), 2);
        cache.begin_call();
        assert_eq!(
            cache.len(),
            1,
            "a was last used {} calls ago",
            KEEP_CALLS + 1
        );
        // Its slot is reused for a new cell, which starts from scratch.
        let c = grid.cell([3, 3, 3]);
        let s = slot(&mut cache, &gp, &grid, c);
        assert_eq!(cache.get(s).v, gp.solve_v(&grid.point(c)));
    }
}
