//! A planning call's reach (every cell its simulations can visit) and the open-addressing
//! hash from cell id to table slot that the shader probes.

use std::collections::HashSet;

use super::layout::{BLOCKED, EMPTY};
use crate::env::{CellId, Grid};

/// The cells within `depth` moves of `root`, root first, in breadth-first order: what a
/// planning call's simulations can visit (the largest such set sizes a belief's table).
pub fn reachable_cells(grid: &Grid, root: CellId, depth: u32) -> Vec<CellId> {
    let mut seen = HashSet::from([root]);
    let mut order = vec![root];
    let mut frontier = vec![root];
    for _ in 0..depth {
        let mut next = Vec::new();
        for &c in &frontier {
            for a in 0..grid.num_actions() {
                let n = grid.transition(c, a);
                if seen.insert(n) {
                    order.push(n);
                    next.push(n);
                }
            }
        }
        frontier = next;
    }
    order
}

/// The shader's hash of a cell id (the same PCG hash as the rollout keys).
fn hash_slot(cell: CellId, mask: u32) -> u32 {
    super::super::rng::pcg_hash(cell) & mask
}

/// Linear-probing hash of `entries` (cell, table slot) and of `walls` (marked
/// [`BLOCKED`]) with `capacity` slots, a power of two larger than both together; slots
/// are [cell, table slot], EMPTY when free.
pub fn hash_entries(entries: &[(CellId, u32)], walls: &[CellId], capacity: u32) -> Vec<[u32; 2]> {
    debug_assert!(capacity.is_power_of_two() && entries.len() + walls.len() < capacity as usize);
    let mask = capacity - 1;
    let mut hash = vec![[EMPTY, EMPTY]; capacity as usize];
    let all = entries
        .iter()
        .copied()
        .chain(walls.iter().map(|&w| (w, BLOCKED)));
    for (c, slot) in all {
        let mut h = hash_slot(c, mask);
        while hash[h as usize][0] != EMPTY {
            h = (h + 1) & mask;
        }
        hash[h as usize] = [c, slot];
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_counts_cells_within_the_moves() {
        // 2-D, 5 actions (stay, ±x, ±y): within d moves of an interior cell lie the
        // 2d(d+1) + 1 cells of the L1 ball.
        let grid = Grid {
            dims: [20, 20, 1],
            origin: [0.0; 3],
            step: [1.0; 3],
            actions: vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]],
            blocked: None,
        };
        let root = grid.cell([10, 10, 0]);
        for d in 0..5u32 {
            assert_eq!(
                reachable_cells(&grid, root, d).len() as u32,
                2 * d * (d + 1) + 1
            );
        }
        assert_eq!(reachable_cells(&grid, root, 3)[0], root);
    }

    #[test]
    fn hash_finds_every_cell_and_nothing_else() {
        let cells: Vec<u32> = (0..100).map(|i| i * 7 + 3).collect();
        let entries: Vec<(u32, u32)> = cells.iter().zip(0..).map(|(&c, s)| (c, s)).collect();
        let hash = hash_entries(&entries, &[], 256);
        let lookup = |cell: u32| {
            let mut h = hash_slot(cell, 255);
            loop {
                let e = hash[h as usize];
                if e[0] == cell {
                    return Some(e[1]);
                }
                if e[0] == EMPTY {
                    return None;
                }
                h = (h + 1) & 255;
            }
        };
        for (slot, &c) in cells.iter().enumerate() {
            assert_eq!(lookup(c), Some(slot as u32));
        }
        assert_eq!(lookup(4), None);
    }
}
