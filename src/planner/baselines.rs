//! Baseline planners to compare POMCP against (`[planner] kind = ...`): a seeded random
//! walk, a one-step greedy planner over the GP belief, and a boustrophedon lawnmower.
//!
//! They run through the same episode loop as POMCP, so results files, suites and plots
//! treat them alike. Greedy reads the belief only through the rollout backend (one
//! one-step [`SimRequest`] per action), so it needs no GP of its own and gives the same
//! answers on every backend that scores cells the same.

use serde::{Deserialize, Serialize};

use crate::env::{CellId, Grid};
use crate::rollout::{rng, SimRequest};

/// `[planner] kind = "pomcp" | "random_walk" | "greedy" | "lawnmower"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// The paper's planner (every other `[planner]` key applies to it only).
    #[default]
    Pomcp,
    /// Uniform over the actions that stay in the workspace, seeded.
    RandomWalk,
    /// One-step argmax of the reward over the GP belief.
    Greedy,
    /// Boustrophedon coverage of the x–y extent, from the start cell.
    Lawnmower,
}

impl PlannerKind {
    /// Whether this is the default (so configs that do not name a kind serialise as before).
    pub fn is_pomcp(&self) -> bool {
        *self == PlannerKind::Pomcp
    }
}

/// The actions that stay on the grid from `cell`, in action order. Action 0 ("stay") is
/// always one; a move that would leave the grid falls back to "stay", so an action is
/// in the workspace exactly when it reaches a cell other than stay's.
pub fn in_workspace_actions(grid: &Grid, cell: CellId) -> Vec<usize> {
    let stay = grid.transition(cell, 0);
    (0..grid.num_actions())
        .filter(|&a| a == 0 || grid.transition(cell, a) != stay)
        .collect()
}

/// The random walk's action at decision `step`: uniform over [`in_workspace_actions`],
/// drawn from the project's keyed PCG hash, so it is a pure function of (seed, step).
pub fn random_walk_action(grid: &Grid, cell: CellId, seed: u64, step: u32) -> usize {
    let actions = in_workspace_actions(grid, cell);
    // Simulation index u32::MAX: a key no POMCP rollout of this seed uses.
    let key = rng::rollout_key(seed, step, u32::MAX);
    actions[rng::rollout_action(key, 0, actions.len() as u32) as usize]
}

/// One greedy decision: asks the backend for the one-step reward of every in-workspace
/// action (one request each), then picks the largest (the lowest action on ties).
#[derive(Debug, Clone)]
pub struct Greedy {
    belief: u32,
    root: CellId,
    candidates: Vec<(usize, CellId)>,
    rewards: Vec<f64>,
    in_flight: bool,
}

impl Greedy {
    pub fn new(grid: &Grid, belief: u32, root: CellId) -> Self {
        let candidates = in_workspace_actions(grid, root)
            .into_iter()
            .map(|a| (a, grid.transition(root, a)))
            .collect();
        Self {
            belief,
            root,
            candidates,
            rewards: Vec::new(),
            in_flight: false,
        }
    }

    /// The next one-step request, or `None` when every candidate is scored.
    pub fn next_request(&mut self) -> Option<SimRequest> {
        assert!(!self.in_flight, "back up the last request first");
        let &(_, next) = self.candidates.get(self.rewards.len())?;
        self.in_flight = true;
        Some(SimRequest {
            belief: self.belief,
            path: vec![self.root, next],
            rollout_depth: 0,
            key: 0,
        })
    }

    /// Takes the rewards of the request [`Self::next_request`] returned last.
    pub fn backup(&mut self, rewards: &[f64]) {
        assert!(self.in_flight, "no request in flight");
        self.in_flight = false;
        self.rewards.push(rewards[0]);
    }

    /// Requests evaluated so far.
    pub fn simulations(&self) -> u32 {
        self.rewards.len() as u32
    }

    /// The action with the largest one-step reward (the first of equal ones).
    pub fn best_action(&self) -> usize {
        assert_eq!(
            self.rewards.len(),
            self.candidates.len(),
            "not every action scored"
        );
        argmax_first(&self.rewards).map_or(0, |i| self.candidates[i].0)
    }
}

/// Index of the largest value, the first one on ties; NaN never wins.
fn argmax_first(values: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in values.iter().enumerate() {
        if best.is_none_or(|b| v > values[b]) && !v.is_nan() {
            best = Some(i);
        }
    }
    best
}

/// The lawnmower's first `n` actions from `start`: along the x axis to the nearer x edge,
/// along y to the nearer y edge (that corner is where the sweep starts), then rows along
/// x, one y step between rows, the direction reversing each row; at the far corner the
/// sweep starts again in the other direction. Moves keep the third axis as "stay" does:
/// a static field's depth stays the start depth; on the dynamic function time advances
/// one slice per step as with every action, so from its start (25, 25) the 199-step
/// budget spends 48 steps reaching the corner (49, 49) and sweeps about three rows of the
/// 50 × 50 plane (198 distinct x-y cells) while the bump circles elsewhere.
///
/// With obstacles the sweep is [`lawnmower_around`]'s.
pub fn lawnmower_actions(grid: &Grid, start: CellId, n: usize) -> Vec<usize> {
    if grid.blocked.is_some() {
        return lawnmower_around(grid, start, n);
    }
    let [nx, ny, _] = grid.dims.map(i64::from);
    let stay_dz = grid.actions[0][2];
    let action_for = |dx: i64, dy: i64| {
        grid.actions
            .iter()
            .position(|o| i64::from(o[0]) == dx && i64::from(o[1]) == dy && o[2] == stay_dz)
            .unwrap_or(0)
    };
    let c = grid.coords(start);
    let (mut x, mut y) = (i64::from(c[0]), i64::from(c[1]));
    let mut out = Vec::with_capacity(n);
    if nx * ny <= 1 {
        out.resize(n, 0);
        return out;
    }
    let push = |dx: i64, dy: i64, x: &mut i64, y: &mut i64, out: &mut Vec<usize>| {
        *x += dx;
        *y += dy;
        out.push(action_for(dx, dy));
    };
    let tx = if x <= nx - 1 - x { 0 } else { nx - 1 };
    let ty = if y <= ny - 1 - y { 0 } else { ny - 1 };
    while x != tx && out.len() < n {
        push((tx - x).signum(), 0, &mut x, &mut y, &mut out);
    }
    while y != ty && out.len() < n {
        push(0, (ty - y).signum(), &mut x, &mut y, &mut out);
    }
    while out.len() < n {
        let mut dx = if x == 0 { 1 } else { -1 };
        let dy = if y == 0 { 1 } else { -1 };
        for row in 0..ny {
            for _ in 0..nx - 1 {
                push(dx, 0, &mut x, &mut y, &mut out);
            }
            dx = -dx;
            if row + 1 < ny {
                push(0, dy, &mut x, &mut y, &mut out);
            }
        }
    }
    out.truncate(n);
    out
}

/// The lawnmower on a grid with obstacles: the same rows (from the x-y corner nearest
/// the start, along x, reversing each row), visiting the free cells reachable from the
/// start in that order. Blocked cells are skipped; the way to the next unvisited cell of
/// the sweep is a shortest path over free cells (breadth-first, in action order), which
/// detours around an island and along a shore; cells passed on the way count as visited.
/// When every reachable cell is visited the sweep runs again, backwards.
pub fn lawnmower_around(grid: &Grid, start: CellId, n: usize) -> Vec<usize> {
    let [nx, ny, _] = grid.dims;
    let stay_dz = grid.actions[0][2];
    let c = grid.coords(start);
    let z = c[2];
    let free = |x: u32, y: u32| !grid.is_blocked(grid.cell([x, y, z]));
    // The x-y moves, as (action, dx, dy).
    let moves: Vec<(usize, i64, i64)> = grid
        .actions
        .iter()
        .enumerate()
        .filter(|(_, o)| o[2] == stay_dz && (o[0], o[1]) != (0, 0))
        .map(|(a, o)| (a, i64::from(o[0]), i64::from(o[1])))
        .collect();
    let step = |x: u32, y: u32, dx: i64, dy: i64| {
        let (tx, ty) = (x as i64 + dx, y as i64 + dy);
        (tx >= 0 && ty >= 0 && tx < nx as i64 && ty < ny as i64 && free(tx as u32, ty as u32))
            .then_some((tx as u32, ty as u32))
    };
    // Breadth-first paths from (x, y): the predecessor (cell, action) of every reached cell.
    let paths_from = |x: u32, y: u32| {
        let mut prev: Vec<Option<(u32, usize)>> = vec![None; (nx * ny) as usize];
        let mut seen = vec![false; (nx * ny) as usize];
        seen[(y * nx + x) as usize] = true;
        let mut queue = std::collections::VecDeque::from([(x, y)]);
        while let Some((qx, qy)) = queue.pop_front() {
            for &(a, dx, dy) in &moves {
                if let Some((tx, ty)) = step(qx, qy, dx, dy) {
                    let i = (ty * nx + tx) as usize;
                    if !seen[i] {
                        seen[i] = true;
                        prev[i] = Some((qy * nx + qx, a));
                        queue.push_back((tx, ty));
                    }
                }
            }
        }
        (seen, prev)
    };
    let (reachable, _) = paths_from(c[0], c[1]);
    let (x0, y0) = (
        if c[0] <= nx - 1 - c[0] { 0 } else { nx - 1 },
        if c[1] <= ny - 1 - c[1] { 0 } else { ny - 1 },
    );
    let mut sweep = Vec::new();
    for r in 0..ny {
        let y = if y0 == 0 { r } else { ny - 1 - r };
        for k in 0..nx {
            let x = if (x0 == 0) == (r % 2 == 0) {
                k
            } else {
                nx - 1 - k
            };
            if reachable[(y * nx + x) as usize] {
                sweep.push((x, y));
            }
        }
    }
    let mut out = Vec::with_capacity(n);
    if sweep.len() <= 1 {
        out.resize(n, 0);
        return out;
    }
    let (mut x, mut y) = (c[0], c[1]);
    let mut visited = vec![false; (nx * ny) as usize];
    visited[(y * nx + x) as usize] = true;
    let mut next = 0;
    while out.len() < n {
        if next == sweep.len() {
            // Everything visited: sweep back.
            sweep.reverse();
            visited.iter_mut().for_each(|v| *v = false);
            visited[(y * nx + x) as usize] = true;
            next = 0;
        }
        let (wx, wy) = sweep[next];
        next += 1;
        if visited[(wy * nx + wx) as usize] {
            continue;
        }
        let (_, prev) = paths_from(x, y);
        let mut route = Vec::new();
        let mut at = wy * nx + wx;
        while let Some((p, a)) = prev[at as usize] {
            route.push((at, a));
            at = p;
        }
        for &(cell, a) in route.iter().rev() {
            visited[cell as usize] = true;
            out.push(a);
        }
        (x, y) = (wx, wy);
    }
    out.truncate(n);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// A static nx × ny field with the lake's 2-D actions (stay, ±x, ±y).
    fn field(nx: u32, ny: u32) -> Grid {
        Grid {
            dims: [nx, ny, 1],
            origin: [0.0; 3],
            step: [1.0; 3],
            actions: vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]],
            blocked: None,
        }
    }

    fn visits(grid: &Grid, start: CellId, actions: &[usize]) -> HashMap<CellId, usize> {
        let mut cell = start;
        let mut seen = HashMap::from([(cell, 1)]);
        for &a in actions {
            let next = grid.transition(cell, a);
            assert_ne!(next, cell, "the lawnmower never stands still");
            cell = next;
            *seen.entry(cell).or_insert(0) += 1;
        }
        seen
    }

    #[test]
    fn lawnmower_from_a_corner_covers_every_cell_exactly_once() {
        for (nx, ny) in [(4, 3), (5, 5), (1, 6), (7, 1), (2, 2)] {
            let g = field(nx, ny);
            let n = (nx * ny - 1) as usize;
            for corner in [
                [0, 0, 0],
                [nx - 1, 0, 0],
                [0, ny - 1, 0],
                [nx - 1, ny - 1, 0],
            ] {
                let start = g.cell(corner);
                let seen = visits(&g, start, &lawnmower_actions(&g, start, n));
                assert_eq!(seen.len(), (nx * ny) as usize, "{nx}x{ny} from {corner:?}");
                assert!(seen.values().all(|&v| v == 1), "{nx}x{ny} from {corner:?}");
            }
        }
    }

    #[test]
    fn lawnmower_from_the_centre_goes_to_a_corner_then_covers_the_field() {
        let g = field(5, 4);
        let start = g.cell([2, 2, 0]);
        let acts = lawnmower_actions(&g, start, 60);
        // Transit: x to the nearer edge (x = 0: 2 steps), y to y = 3 (1 step).
        let mut cell = start;
        for &a in &acts[..3] {
            cell = g.transition(cell, a);
        }
        assert_eq!(g.coords(cell), [0, 3, 0]);
        // The sweep from that corner then visits all 20 cells once in 19 moves.
        let seen = visits(&g, cell, &acts[3..3 + 19]);
        assert_eq!(seen.len(), 20);
        assert!(seen.values().all(|&v| v == 1));
        // And keeps sweeping (back the other way) instead of stopping.
        assert!(acts.iter().all(|&a| a != 0));
    }

    #[test]
    fn lawnmower_keeps_the_third_axis_like_stay() {
        // The dynamic function's actions all advance time: the sweep's moves do too.
        let g = Grid {
            dims: [4, 4, 40],
            origin: [0.0; 3],
            step: [1.0; 3],
            blocked: None,
            actions: vec![[0, 0, 1], [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1]],
        };
        let start = g.cell([0, 0, 0]);
        let acts = lawnmower_actions(&g, start, 15);
        let mut cell = start;
        let mut xy = std::collections::HashSet::new();
        for (t, &a) in acts.iter().enumerate() {
            cell = g.transition(cell, a);
            let c = g.coords(cell);
            assert_eq!(c[2], t as u32 + 1);
            xy.insert((c[0], c[1]));
        }
        assert_eq!(
            xy.len(),
            15,
            "15 moves from a corner reach 15 new x-y cells"
        );
    }

    #[test]
    fn random_walk_stays_in_the_workspace_and_is_seeded() {
        let g = field(3, 3);
        let corner = g.cell([0, 0, 0]);
        assert_eq!(in_workspace_actions(&g, corner), vec![0, 1, 3]);
        assert_eq!(
            in_workspace_actions(&g, g.cell([1, 1, 0])),
            vec![0, 1, 2, 3, 4]
        );
        let walk = |seed| {
            (0..200)
                .map(|s| random_walk_action(&g, corner, seed, s))
                .collect::<Vec<_>>()
        };
        let a = walk(7);
        assert_eq!(a, walk(7), "same seed, same walk");
        assert_ne!(a, walk(8), "another seed, another walk");
        // From the corner only stay, +x and +y are allowed, each about a third of the time.
        for allowed in [0, 1, 3] {
            let k = a.iter().filter(|&&x| x == allowed).count();
            assert!((40..=95).contains(&k), "action {allowed}: {k} of 200");
        }
        assert!(a.iter().all(|x| [0, 1, 3].contains(x)));
    }

    #[test]
    fn greedy_asks_one_step_per_action_and_picks_the_argmax() {
        let g = field(3, 3);
        let centre = g.cell([1, 1, 0]);
        let mut gr = Greedy::new(&g, 4, centre);
        // Rewards by destination cell: the -y neighbour is best, +x ties it later.
        let reward = |c: CellId| match g.coords(c) {
            [1, 0, 0] => 5.0,
            [2, 1, 0] => 5.0,
            [1, 1, 0] => 1.0,
            _ => 2.0,
        };
        let mut asked = Vec::new();
        while let Some(r) = gr.next_request() {
            assert_eq!(r.belief, 4);
            assert_eq!(r.path[0], centre);
            assert_eq!(r.num_steps(), 1);
            asked.push(r.path[1]);
            gr.backup(&[reward(r.path[1])]);
        }
        assert_eq!(asked.len(), 5);
        assert_eq!(gr.simulations(), 5);
        // +x (action 1) reaches [2,1] with 5.0 first in action order; -y (action 4) ties.
        assert_eq!(gr.best_action(), 1);
        // From a corner only the three in-workspace actions are asked.
        let mut gr = Greedy::new(&g, 0, g.cell([0, 0, 0]));
        let mut n = 0;
        while let Some(r) = gr.next_request() {
            n += 1;
            let v = if g.coords(r.path[1]) == [0, 1, 0] {
                9.0
            } else {
                0.0
            };
            gr.backup(&[v]);
        }
        assert_eq!(n, 3);
        assert_eq!(gr.best_action(), 3);
    }

    #[test]
    fn argmax_takes_the_first_of_ties_and_skips_nan() {
        assert_eq!(argmax_first(&[1.0, 3.0, 3.0, 2.0]), Some(1));
        assert_eq!(argmax_first(&[f64::NAN, 0.5]), Some(1));
        assert_eq!(argmax_first(&[]), None);
    }
}
