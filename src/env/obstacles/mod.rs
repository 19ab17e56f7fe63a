//! Obstacles: cells the robot may not enter (land around a lake, an island, a no-go
//! zone), as a bitset on the [`Grid`], and the environment that carries one.
//!
//! The rule is the paper's rule for the grid's edge, extended: a move into a blocked cell
//! becomes "stay", exactly as a move off the grid does ([`Grid::transition`]). Because
//! every layer moves through `Grid::transition` (the tree, the CPU rollouts, the baseline
//! planners, `serve`) and the GPU's per-call cell hash is built from it
//! (`rollout/gpu/table.rs`), the rule holds everywhere with one implementation on each
//! side. Masks are 2-D: a blocked x-y cell is blocked at every depth and every time
//! slice (a shoreline does not move), so "stay" from a free cell is always free.
//!
//! Where masks come from is [`sources`]: a mask raster, GeoJSON polygons, or a raster
//! field's own no-data cells.

use std::collections::VecDeque;
use std::sync::Arc;

use super::{CellId, Environment, Grid};

pub mod sources;

/// A set of cells of one grid, one bit per cell.
#[derive(Clone, PartialEq, Eq)]
pub struct CellMask {
    words: Vec<u64>,
    cells: u32,
    count: u32,
}

impl CellMask {
    /// The mask of a grid of `cells` cells whose cell `c` is set when `set(c)`.
    pub fn from_fn(cells: usize, mut set: impl FnMut(CellId) -> bool) -> Self {
        let mut words = vec![0u64; cells.div_ceil(64)];
        let mut count = 0;
        for c in 0..cells as CellId {
            if set(c) {
                words[c as usize / 64] |= 1 << (c % 64);
                count += 1;
            }
        }
        Self {
            words,
            cells: cells as u32,
            count,
        }
    }

    /// The mask of a grid whose x-y cell (ix, iy) is set, at every z, when `xy[iy * nx + ix]`.
    pub fn broadcast_xy(dims: [u32; 3], xy: &[bool]) -> Self {
        let plane = (dims[0] * dims[1]) as usize;
        debug_assert_eq!(xy.len(), plane);
        let cells = plane * dims[2] as usize;
        Self::from_fn(cells, |c| xy[c as usize % plane])
    }

    /// Whether `cell` is set.
    #[inline]
    pub fn contains(&self, cell: CellId) -> bool {
        self.words[cell as usize / 64] >> (cell % 64) & 1 == 1
    }

    /// Cells set.
    pub fn count(&self) -> usize {
        self.count as usize
    }

    /// Cells of the grid the mask is of.
    pub fn cells(&self) -> usize {
        self.cells as usize
    }

    /// The set cells, in increasing order.
    pub fn iter(&self) -> impl Iterator<Item = CellId> + '_ {
        (0..self.cells).filter(|&c| self.contains(c))
    }
}

impl std::fmt::Debug for CellMask {
    // A grid of a million cells must not print a million bits in a config's debug form.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CellMask({} of {} cells)", self.count, self.cells)
    }
}

impl serde::Serialize for CellMask {
    /// As the sorted ids of the set cells: what `serve`'s `info` and Python's
    /// `Planner.grid` show a robot's node, which draws them or plans around them.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// Why a grid's obstacles leave nowhere to go.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReachError {
    #[error("the start cell {0:?} is blocked by the obstacles")]
    StartBlocked([u32; 3]),
    #[error("the start cell {0:?} is enclosed: every move from it is blocked by the obstacles or leaves the grid")]
    Enclosed([u32; 3]),
}

/// What the obstacles leave of the x-y plane, for the run's report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reach {
    /// Blocked x-y cells.
    pub blocked: usize,
    /// Free x-y cells.
    pub free: usize,
    /// Free x-y cells reachable from the start (the start included).
    pub reachable: usize,
}

impl std::fmt::Display for Reach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} of {} x-y cells blocked; {} of the {} free ones reachable from the start",
            self.blocked,
            self.blocked + self.free,
            self.reachable,
            self.free
        )
    }
}

/// Counts the x-y cells the obstacles leave reachable from `start` (a breadth-first
/// search over the actions' x-y moves at the start's depth or time slice: masks are 2-D,
/// so every slice is the same); a blocked or enclosed start is an error.
pub fn reach(grid: &Grid, start: CellId) -> Result<Reach, ReachError> {
    let [nx, ny, _] = grid.dims;
    let plane = (nx * ny) as usize;
    let sc = grid.coords(start);
    let blocked_xy = |ix: u32, iy: u32| {
        grid.blocked
            .as_ref()
            .is_some_and(|m| m.contains(grid.cell([ix, iy, sc[2]])))
    };
    if blocked_xy(sc[0], sc[1]) {
        return Err(ReachError::StartBlocked(sc));
    }
    let blocked = (0..plane as u32)
        .filter(|&c| blocked_xy(c % nx, c / nx))
        .count();
    let mut seen = vec![false; plane];
    let mut queue = VecDeque::from([(sc[0], sc[1])]);
    seen[(sc[1] * nx + sc[0]) as usize] = true;
    let mut reachable = 0;
    while let Some((x, y)) = queue.pop_front() {
        reachable += 1;
        for a in &grid.actions {
            let (tx, ty) = (x as i64 + a[0] as i64, y as i64 + a[1] as i64);
            if tx < 0 || ty < 0 || tx >= nx as i64 || ty >= ny as i64 {
                continue;
            }
            let (tx, ty) = (tx as u32, ty as u32);
            let i = (ty * nx + tx) as usize;
            if !seen[i] && !blocked_xy(tx, ty) {
                seen[i] = true;
                queue.push_back((tx, ty));
            }
        }
    }
    // A grid of one x-y cell has nowhere to go with or without obstacles: that is the
    // grid's shape, not an enclosure.
    if reachable == 1 && plane > 1 && grid.blocked.is_some() {
        return Err(ReachError::Enclosed(sc));
    }
    Ok(Reach {
        blocked,
        free: plane - blocked,
        reachable,
    })
}

/// An environment with obstacles: another environment's field, start and truth on its
/// grid with a blocked mask.
pub struct Obstructed {
    inner: Arc<dyn Environment>,
    grid: Grid,
}

impl Obstructed {
    /// `inner` with the cells of `blocked` (a mask of `inner`'s grid) blocked; its start
    /// must be free and not enclosed.
    pub fn new(inner: Arc<dyn Environment>, blocked: Arc<CellMask>) -> Result<Self, ReachError> {
        let mut grid = inner.grid().clone();
        assert_eq!(blocked.cells(), grid.num_cells(), "a mask of another grid");
        grid.blocked = Some(blocked);
        reach(&grid, inner.start())?;
        Ok(Self { inner, grid })
    }
}

impl Environment for Obstructed {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn grid(&self) -> &Grid {
        &self.grid
    }
    fn start(&self) -> CellId {
        self.inner.start()
    }
    fn truth(&self, cell: CellId) -> f64 {
        self.inner.truth(cell)
    }
    fn truth_all(&self) -> Vec<f64> {
        self.inner.truth_all()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(nx: u32, ny: u32, blocked: &[[u32; 2]]) -> Grid {
        let mut g = Grid {
            dims: [nx, ny, 3],
            origin: [0.0; 3],
            step: [1.0; 3],
            actions: vec![[0, 0, 1], [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1]],
            blocked: None,
        };
        let mut xy = vec![false; (nx * ny) as usize];
        for &[x, y] in blocked {
            xy[(y * nx + x) as usize] = true;
        }
        g.blocked = Some(Arc::new(CellMask::broadcast_xy(g.dims, &xy)));
        g
    }

    #[test]
    fn a_mask_holds_exactly_its_cells() {
        let m = CellMask::from_fn(130, |c| c % 7 == 3 || c == 129);
        let want: Vec<u32> = (0..130).filter(|c| c % 7 == 3 || *c == 129).collect();
        assert_eq!(m.iter().collect::<Vec<_>>(), want);
        assert_eq!(m.count(), want.len());
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            serde_json::to_string(&want).unwrap()
        );
    }

    #[test]
    fn a_move_into_a_blocked_cell_stays_and_time_still_advances() {
        // 3 × 1 plane, the middle cell blocked: from (0, 0) "+x" would enter it.
        let g = grid(3, 1, &[[1, 0]]);
        let start = g.cell([0, 0, 0]);
        assert_eq!(g.coords(g.transition(start, 1)), [0, 0, 1]);
        // Off the grid stays too; a free move is unchanged.
        assert_eq!(g.coords(g.transition(start, 2)), [0, 0, 1]);
        let g2 = grid(3, 1, &[]);
        assert_eq!(g2.coords(g2.transition(start, 1)), [1, 0, 1]);
    }

    #[test]
    fn reach_counts_the_connected_free_cells() {
        // 5 × 5 with a wall at x = 2 except a gap at y = 4: all 20 free cells connect.
        let wall: Vec<[u32; 2]> = (0..4).map(|y| [2, y]).collect();
        let g = grid(5, 5, &wall);
        let r = reach(&g, g.cell([0, 0, 0])).unwrap();
        assert_eq!((r.blocked, r.free, r.reachable), (4, 21, 21));
        // Close the gap: the left half is 2 columns × 5 = 10 cells.
        let mut wall5 = wall.clone();
        wall5.push([2, 4]);
        let g = grid(5, 5, &wall5);
        let r = reach(&g, g.cell([0, 0, 0])).unwrap();
        assert_eq!((r.blocked, r.free, r.reachable), (5, 20, 10));
    }

    #[test]
    fn a_blocked_or_enclosed_start_is_an_error() {
        let g = grid(3, 3, &[[1, 1]]);
        assert_eq!(
            reach(&g, g.cell([1, 1, 0])),
            Err(ReachError::StartBlocked([1, 1, 0]))
        );
        let g = grid(3, 3, &[[0, 1], [2, 1], [1, 0], [1, 2]]);
        assert_eq!(
            reach(&g, g.cell([1, 1, 0])),
            Err(ReachError::Enclosed([1, 1, 0]))
        );
    }
}
