//! Where a fleet's robots start when the config names no `starts`, the checks a named
//! start passes, and the lawnmower baseline's split of the field into one strip per robot.
//! All of it works in the x-y plane of the start's depth or time slice (masks are 2-D, and
//! on a time-varying grid every robot must start in the same slice).

use std::collections::VecDeque;
use std::sync::Arc;

use crate::env::obstacles::CellMask;
use crate::env::{CellId, Grid};
use crate::planner::baselines;

/// The grid's x-y moves as (action, dx, dy): the actions whose third offset is stay's
/// (time advances with every action on a time grid) and that move in x or y.
fn xy_moves(grid: &Grid) -> Vec<(usize, i64, i64)> {
    let stay_dz = grid.actions[0][2];
    grid.actions
        .iter()
        .enumerate()
        .filter(|(_, o)| o[2] == stay_dz && (o[0], o[1]) != (0, 0))
        .map(|(a, o)| (a, i64::from(o[0]), i64::from(o[1])))
        .collect()
}

/// The free cells reachable from `start` in its slice, in breadth-first order over the
/// x-y moves in action order (`start` first), each with the (cell, action) it was reached
/// from.
fn breadth_first(grid: &Grid, start: CellId) -> Vec<(CellId, Option<(CellId, usize)>)> {
    let moves = xy_moves(grid);
    let [nx, ny, _] = grid.dims.map(i64::from);
    let z = grid.coords(start)[2];
    let mut seen = vec![false; (nx * ny) as usize];
    let s = grid.coords(start);
    seen[(s[1] as i64 * nx + s[0] as i64) as usize] = true;
    let mut order = vec![(start, None)];
    let mut queue = VecDeque::from([start]);
    while let Some(c) = queue.pop_front() {
        let [x, y, _] = grid.coords(c).map(i64::from);
        for &(a, dx, dy) in &moves {
            let (tx, ty) = (x + dx, y + dy);
            if tx < 0 || ty < 0 || tx >= nx || ty >= ny || seen[(ty * nx + tx) as usize] {
                continue;
            }
            let t = grid.cell([tx as u32, ty as u32, z]);
            if grid.is_blocked(t) {
                continue;
            }
            seen[(ty * nx + tx) as usize] = true;
            order.push((t, Some((c, a))));
            queue.push_back(t);
        }
    }
    order
}

/// Whether `b` is one x-y move from `a` (same slice).
fn adjacent(grid: &Grid, a: CellId, b: CellId, moves: &[(usize, i64, i64)]) -> bool {
    let (ca, cb) = (grid.coords(a), grid.coords(b));
    ca[2] == cb[2]
        && moves.iter().any(|&(_, dx, dy)| {
            i64::from(ca[0]) + dx == i64::from(cb[0]) && i64::from(ca[1]) + dy == i64::from(cb[1])
        })
}

/// The default starts of `robots` robots around `start`: robot 0 at `start`; each next
/// robot at the first free cell in breadth-first order from `start` (x-y moves in action
/// order, so nearest first) that is neither an earlier robot's start nor one move from
/// one. The robots are thus packed around the start with a free cell between neighbours,
/// so no two can aim at each other's cell on the first step. An error says how many fit.
pub fn default_starts(grid: &Grid, start: CellId, robots: u32) -> Result<Vec<CellId>, String> {
    let moves = xy_moves(grid);
    let mut out = vec![start];
    for (c, _) in breadth_first(grid, start) {
        if out.len() == robots as usize {
            break;
        }
        if out.iter().all(|&s| s != c && !adjacent(grid, s, c, &moves)) {
            out.push(c);
        }
    }
    if out.len() < robots as usize {
        return Err(format!(
            "only {} robots fit around the start with a free cell between them (the free cells reachable from it); give fleet.starts or fewer robots",
            out.len()
        ));
    }
    Ok(out)
}

/// Checks the named starts against the grid: on it, free, distinct, and on a grid whose
/// actions advance time, in the time slice of the environment's start `env_start` (the
/// robots move together, one slice per step). An error names the start's index.
pub fn check_starts(
    grid: &Grid,
    env_start: CellId,
    starts: &[Vec<u32>],
) -> Result<Vec<CellId>, (usize, String)> {
    let timed = grid.actions[0][2] != 0;
    let slice = grid.coords(env_start)[2];
    let mut out: Vec<CellId> = Vec::with_capacity(starts.len());
    for (i, s) in starts.iter().enumerate() {
        let c = [s[0], s[1], s[2]];
        if (0..3).any(|k| c[k] >= grid.dims[k]) {
            return Err((i, format!("{c:?} is off the grid of {:?} cells", grid.dims)));
        }
        if timed && c[2] != slice {
            return Err((
                i,
                format!("{c:?}: every robot starts in the start's time slice, iz = {slice}"),
            ));
        }
        let cell = grid.cell(c);
        if grid.is_blocked(cell) {
            return Err((i, format!("{c:?} is a blocked cell")));
        }
        if let Some(j) = out.iter().position(|&o| o == cell) {
            return Err((i, format!("{c:?} is robot {j}'s start too")));
        }
        out.push(cell);
    }
    Ok(out)
}

/// The y rows of strip `robot` of `robots`: the rows split into contiguous bands, band r
/// being rows ⌊r·ny/N⌋ ..< ⌊(r+1)·ny/N⌋ (empty where there are fewer rows than robots).
pub fn strip_rows(ny: u32, robot: u32, robots: u32) -> (u32, u32) {
    let band = |r: u32| (u64::from(r) * u64::from(ny) / u64::from(robots)) as u32;
    (band(robot), band(robot + 1))
}

/// Robot `robot`'s lawnmower in a fleet of `robots`: the shortest way over free cells from
/// its start into its strip ([`strip_rows`]), then the obstacle-aware sweep
/// ([`baselines::lawnmower_around`]) of the strip's free cells reachable from where it
/// enters. An empty or unreachable strip leaves the robot the whole field's lawnmower.
pub fn strip_lawnmower(
    grid: &Grid,
    start: CellId,
    robot: u32,
    robots: u32,
    n: usize,
) -> Vec<usize> {
    let (lo, hi) = strip_rows(grid.dims[1], robot, robots);
    let outside = |c: CellId| {
        let y = grid.coords(c)[1];
        y < lo || y >= hi
    };
    let order = breadth_first(grid, start);
    let Some(entry) = order.iter().position(|&(c, _)| !outside(c)) else {
        return baselines::lawnmower_actions(grid, start, n);
    };
    let mut way = Vec::new();
    let mut at = entry;
    while let Some((from, a)) = order[at].1 {
        way.push(a);
        at = order
            .iter()
            .position(|&(c, _)| c == from)
            .expect("a cell's predecessor was reached before it");
    }
    way.reverse();
    let mut strip = grid.clone();
    let mask = CellMask::from_fn(grid.num_cells(), |c| grid.is_blocked(c) || outside(c));
    strip.blocked = Some(Arc::new(mask));
    let mut out = way;
    out.truncate(n);
    let rest = n - out.len();
    out.extend(baselines::lawnmower_around(&strip, order[entry].0, rest));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A static nx × ny grid with 4-neighbour moves (stay, +x, −x, +y, −y) and these
    /// blocked x-y cells.
    fn grid(nx: u32, ny: u32, blocked: &[[u32; 2]]) -> Grid {
        let mut g = Grid {
            dims: [nx, ny, 1],
            origin: [0.0; 3],
            step: [1.0; 3],
            actions: vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]],
            blocked: None,
        };
        if !blocked.is_empty() {
            let set: Vec<CellId> = blocked.iter().map(|&[x, y]| g.cell([x, y, 0])).collect();
            g.blocked = Some(Arc::new(CellMask::from_fn(g.num_cells(), |c| {
                set.contains(&c)
            })));
        }
        g
    }

    /// By hand on a 5 × 5 grid from (2, 2): breadth-first order visits (3,2) (1,2) (2,3)
    /// (2,1) (one move from the start: skipped), then (4,2), two moves away: robot 1; the
    /// next in the order, (3,3), is two moves from both (2,2) and (4,2): robot 2.
    #[test]
    fn default_starts_keep_a_free_cell_between_robots() {
        let g = grid(5, 5, &[]);
        let s = default_starts(&g, g.cell([2, 2, 0]), 3).unwrap();
        let c: Vec<[u32; 3]> = s.iter().map(|&c| g.coords(c)).collect();
        assert_eq!(c, [[2, 2, 0], [4, 2, 0], [3, 3, 0]]);
        // A 1 × 3 corridor holds two robots (its ends) and no third.
        let g = grid(3, 1, &[]);
        let e = default_starts(&g, g.cell([0, 0, 0]), 3).unwrap_err();
        assert!(e.contains("only 2 robots fit"), "{e}");
    }

    /// A wall leaves the cells behind it unreachable: no robot starts there.
    #[test]
    fn default_starts_stay_on_the_reachable_side_of_a_wall() {
        let g = grid(4, 3, &[[1, 0], [1, 1], [1, 2]]);
        // Free and reachable: (0,0), (0,1), (0,2); (0,2) is two moves from (0,0), so two
        // robots fit; the six free cells behind the wall would hold more.
        let e = default_starts(&g, g.cell([0, 0, 0]), 3).unwrap_err();
        assert!(e.contains("only 2"), "{e}");
        let g = grid(4, 4, &[[1, 0], [1, 1], [1, 2]]);
        let s = default_starts(&g, g.cell([0, 0, 0]), 2).unwrap();
        assert_eq!(g.coords(s[1]), [0, 2, 0]);
    }

    #[test]
    fn named_starts_are_checked() {
        let g = grid(4, 4, &[[3, 3]]);
        let start = g.cell([0, 0, 0]);
        let ok = check_starts(&g, start, &[vec![0, 0, 0], vec![2, 1, 0]]).unwrap();
        assert_eq!(ok, vec![0, g.cell([2, 1, 0])]);
        let bad = |s: &[Vec<u32>]| check_starts(&g, start, s).unwrap_err();
        assert_eq!(bad(&[vec![0, 0, 0], vec![3, 3, 0]]).0, 1);
        assert!(bad(&[vec![4, 0, 0]]).1.contains("off the grid"));
        assert!(bad(&[vec![1, 0, 0], vec![1, 0, 0]]).1.contains("robot 0"));
    }

    #[test]
    fn strips_split_the_rows_into_bands() {
        let bands: Vec<_> = (0..3).map(|r| strip_rows(16, r, 3)).collect();
        assert_eq!(bands, [(0, 5), (5, 10), (10, 16)]);
        assert_eq!(strip_rows(2, 1, 4), (0, 1));
        assert_eq!(strip_rows(2, 0, 4), (0, 0));
    }

    /// From (0, 0) robot 1 of 2 on a 3 × 4 grid walks up to row 2 (two +y moves), then
    /// sweeps its strip's six cells without leaving rows 2..4.
    #[test]
    fn a_strip_lawnmower_enters_its_strip_and_stays() {
        let g = grid(3, 4, &[]);
        let a = strip_lawnmower(&g, g.cell([0, 0, 0]), 1, 2, 12);
        assert_eq!(&a[..2], &[3, 3]);
        let mut c = g.cell([0, 0, 0]);
        let mut seen = HashSet::new();
        for (i, &act) in a.iter().enumerate() {
            c = g.transition(c, act);
            if i >= 1 {
                assert!(g.coords(c)[1] >= 2, "step {i}: {:?}", g.coords(c));
                seen.insert(c);
            }
        }
        assert_eq!(seen.len(), 6);
    }
    use std::collections::HashSet;
}
