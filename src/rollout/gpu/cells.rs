//! A belief's device cell table, kept across planning calls: which cell each of its
//! `cap` slots holds, how many samples the slot's v was solved for, and which slots were
//! used least recently.
//!
//! The GPU solves only the cells a wave's simulations touch (the host knows them: tree
//! paths, and rollouts replayed from the keyed RNG by [`touched`]), and a cell solved for
//! an earlier n is *extended* by the samples since (one dot product each, the CPU's
//! `extend_v`) instead of solved again. Each entry of v is computed by the same
//! operations whether it is extended or solved from scratch, so neither changes a bit.
//! When the table is full, the slot used least recently — never one the current round
//! needs — takes the new cell, so a belief's table never outgrows `cap` cells.

use std::collections::{HashMap, HashSet};

use crate::env::{CellId, Grid};
use crate::rollout::{rng, SimRequest};

/// Walls a round may meet beyond its table's cap (one request meets at most two per
/// step: its move's and "stay"'s target), so a single request always fits a round.
pub const WALL_ROOM: u32 = 2 * super::layout::MAX_STEPS;

/// No slot (the end of the recency list).
const NONE: u32 = u32::MAX;

/// The solve a slot needs before a round's rollouts read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Job {
    pub slot: u32,
    pub cell: CellId,
    /// The first entry of v to compute (0: a cold solve; else an extension).
    pub from: u32,
}

/// The slots of one belief's table.
#[derive(Debug, Clone)]
pub struct CellSlots {
    cap: u32,
    slot_of: HashMap<CellId, u32>,
    cell: Vec<CellId>,
    /// Samples the slot's v, mean and variance were computed for.
    solved: Vec<u32>,
    /// The round that last used the slot.
    used: Vec<u64>,
    /// Doubly linked recency list, most recent at `head`.
    prev: Vec<u32>,
    next: Vec<u32>,
    head: u32,
    tail: u32,
}

impl CellSlots {
    /// An empty table of `cap` slots (≥ 1).
    pub fn new(cap: u32) -> Self {
        Self {
            cap: cap.max(1),
            slot_of: HashMap::new(),
            cell: Vec::new(),
            solved: Vec::new(),
            used: Vec::new(),
            prev: Vec::new(),
            next: Vec::new(),
            head: NONE,
            tail: NONE,
        }
    }

    /// Slots in the table.
    pub fn cap(&self) -> u32 {
        self.cap
    }

    /// The slot `cell` is in, if any.
    pub fn slot(&self, cell: CellId) -> Option<u32> {
        self.slot_of.get(&cell).copied()
    }

    fn unlink(&mut self, s: u32) {
        let (p, n) = (self.prev[s as usize], self.next[s as usize]);
        if p == NONE {
            self.head = n;
        } else {
            self.next[p as usize] = n;
        }
        if n == NONE {
            self.tail = p;
        } else {
            self.prev[n as usize] = p;
        }
    }

    fn push_front(&mut self, s: u32) {
        self.prev[s as usize] = NONE;
        self.next[s as usize] = self.head;
        if self.head != NONE {
            self.prev[self.head as usize] = s;
        }
        self.head = s;
        if self.tail == NONE {
            self.tail = s;
        }
    }

    /// Puts `cell` in the table for round `round` (a slot used by this round is never
    /// taken from it) and returns the solve it needs to be current for `n` samples, if
    /// any, or [`Full`] when every slot holds a cell of this round (the caller starts a
    /// new round).
    pub fn touch(&mut self, cell: CellId, round: u64, n: u32) -> Result<Option<Job>, Full> {
        let s = match self.slot_of.get(&cell) {
            Some(&s) => {
                self.unlink(s);
                s
            }
            None if (self.cell.len() as u32) < self.cap => {
                let s = self.cell.len() as u32;
                self.cell.push(cell);
                self.solved.push(0);
                self.used.push(0);
                self.prev.push(NONE);
                self.next.push(NONE);
                self.slot_of.insert(cell, s);
                s
            }
            None => {
                let s = self.tail;
                if self.used[s as usize] == round {
                    return Err(Full);
                }
                self.unlink(s);
                self.slot_of.remove(&self.cell[s as usize]);
                self.slot_of.insert(cell, s);
                self.cell[s as usize] = cell;
                self.solved[s as usize] = 0;
                s
            }
        };
        self.used[s as usize] = round;
        self.push_front(s);
        let from = self.solved[s as usize];
        if self.solved[s as usize] == n && n > 0 {
            return Ok(None);
        }
        self.solved[s as usize] = n;
        Ok(Some(Job {
            slot: s,
            cell,
            from: from.min(n),
        }))
    }
}

/// The table is full of the current round's cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Full;

/// The cells a request's simulation looks up on the device — its path, then its keyed
/// random walk as the shader's `step_to` takes it — into `cells`, and the blocked cells
/// the walk tries to enter (the shader must find them marked) into `walls`. `steps` caps
/// the walk as the shader's `MAX_STEPS` does.
pub fn touched(
    grid: &Grid,
    r: &SimRequest,
    steps: usize,
    cells: &mut Vec<CellId>,
    walls: &mut Vec<CellId>,
) {
    cells.extend_from_slice(&r.path);
    let tree = r.path.len() - 1;
    let k = grid.num_actions() as u32;
    let mut c = *r.path.last().expect("a request has its root cell");
    for step in 0..steps.saturating_sub(tree).min(r.rollout_depth as usize) {
        let a = rng::rollout_action(r.key, step as u32, k) as usize;
        // step_to: the move, else "stay", else keep the cell; each blocked target tried
        // is looked up, so it must be in the hash.
        let mut next = None;
        for a in [a, 0] {
            match grid.target(c, a) {
                Some(t) if grid.is_blocked(t) => walls.push(t),
                Some(t) => {
                    next = Some(t);
                    break;
                }
                None => {}
            }
        }
        c = next.unwrap_or(c);
        cells.push(c);
    }
}

/// One belief's part of a round: the solves its rollouts need first, and its hash
/// (the cells the round looks up with their slots, and the walls it meets).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoundBelief {
    pub belief: u32,
    pub jobs: Vec<Job>,
    pub entries: Vec<(CellId, u32)>,
    pub walls: Vec<CellId>,
}

/// Requests that run in one submission: every belief's cells they touch fit its table
/// together.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Round {
    pub requests: Vec<usize>,
    pub beliefs: Vec<RoundBelief>,
}

/// What [`plan_rounds`] needs of each belief: its grid, its table and its sample count.
pub trait Tables {
    fn table(&mut self, belief: u32) -> Option<(&Grid, &mut CellSlots, u32)>;
}

/// A belief's round being filled.
struct Open {
    round: usize,
    stamp: u64,
    /// Its place in `rounds[round].beliefs`.
    part: usize,
    seen: HashSet<CellId>,
    walls: HashSet<CellId>,
    fresh: bool,
}

/// Why requests could not be planned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlanError {
    UnknownBelief(u32),
    /// One request alone touches more cells than its belief's table holds.
    TooFewSlots {
        cells: usize,
        walls: usize,
        cap: u32,
    },
}

/// Splits `requests` into rounds, in order: a request goes in its belief's current round
/// if its cells fit the table next to the round's others, else it opens the next round.
/// Slots are assigned as it goes (`stamp` numbers rounds across calls, for the recency
/// rule), and each round lists the solves its requests need. A wave of a few simulations
/// per belief is one round; only waves touching more cells than a table holds are split.
pub fn plan_rounds(
    tables: &mut dyn Tables,
    requests: &[SimRequest],
    steps: usize,
    stamp: &mut u64,
) -> Result<Vec<Round>, PlanError> {
    let mut rounds: Vec<Round> = Vec::new();
    let mut open: HashMap<u32, Open> = HashMap::new();
    let (mut cells, mut walls) = (Vec::new(), Vec::new());
    for (i, r) in requests.iter().enumerate() {
        let (grid, slots, n) = tables
            .table(r.belief)
            .ok_or(PlanError::UnknownBelief(r.belief))?;
        cells.clear();
        walls.clear();
        touched(grid, r, steps, &mut cells, &mut walls);
        let cap = slots.cap();
        loop {
            let o = open.entry(r.belief).or_insert_with(|| Open {
                round: usize::MAX,
                stamp: 0,
                part: 0,
                seen: HashSet::new(),
                walls: HashSet::new(),
                fresh: true,
            });
            if o.round == usize::MAX {
                next_round(o, r.belief, &mut rounds, stamp);
            }
            let part = &mut rounds[o.round].beliefs[o.part];
            if place(o, part, slots, &cells, &walls, n).is_ok() {
                o.fresh = false;
                rounds[o.round].requests.push(i);
                break;
            }
            if o.fresh {
                return Err(PlanError::TooFewSlots {
                    cells: cells.len(),
                    walls: walls.len(),
                    cap,
                });
            }
            next_round(o, r.belief, &mut rounds, stamp);
        }
    }
    Ok(rounds)
}

/// Moves a belief's open round to the next one.
fn next_round(o: &mut Open, belief: u32, rounds: &mut Vec<Round>, stamp: &mut u64) {
    o.round = o.round.wrapping_add(1);
    *stamp += 1;
    o.stamp = *stamp;
    o.seen.clear();
    o.walls.clear();
    o.fresh = true;
    if rounds.len() <= o.round {
        rounds.push(Round::default());
    }
    o.part = rounds[o.round].beliefs.len();
    rounds[o.round].beliefs.push(RoundBelief {
        belief,
        ..RoundBelief::default()
    });
}

/// Puts one request's cells and walls in a belief's round.
fn place(
    o: &mut Open,
    part: &mut RoundBelief,
    slots: &mut CellSlots,
    cells: &[CellId],
    walls: &[CellId],
    n: u32,
) -> Result<(), Full> {
    for &c in cells {
        if o.seen.contains(&c) {
            continue;
        }
        if let Some(job) = slots.touch(c, o.stamp, n)? {
            part.jobs.push(job);
        }
        o.seen.insert(c);
        let slot = slots.slot(c).expect("just touched");
        part.entries.push((c, slot));
    }
    for &w in walls {
        if o.walls.insert(w) {
            part.walls.push(w);
        }
    }
    // The hash holds the round's cells and walls: at most 2 cap + WALL_ROOM entries,
    // under half its capacity (`PageDims::fit`).
    if o.walls.len() > slots.cap() as usize + WALL_ROOM as usize {
        return Err(Full);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_is_solved_cold_then_extended_then_kept() {
        let mut t = CellSlots::new(4);
        assert_eq!(
            t.touch(7, 1, 3),
            Ok(Some(Job {
                slot: 0,
                cell: 7,
                from: 0
            }))
        );
        // Same n: nothing to do.
        assert_eq!(t.touch(7, 2, 3), Ok(None));
        // Two new samples: extend from entry 3.
        assert_eq!(
            t.touch(7, 3, 5),
            Ok(Some(Job {
                slot: 0,
                cell: 7,
                from: 3
            }))
        );
    }

    #[test]
    fn the_least_recently_used_slot_is_evicted_never_one_of_this_round() {
        let mut t = CellSlots::new(3);
        for (round, cell) in [(1, 10), (2, 11), (3, 12)] {
            t.touch(cell, round, 1).unwrap();
        }
        // 10 is the oldest: 13 takes its slot and is solved cold.
        assert_eq!(t.touch(11, 4, 1), Ok(None));
        let j = t.touch(13, 4, 1).unwrap().unwrap();
        assert_eq!((j.slot, j.from), (0, 0));
        assert_eq!(t.slot(10), None);
        // 12 is now the least recent.
        let j = t.touch(14, 4, 1).unwrap().unwrap();
        assert_eq!(j.slot, 2);
        // Every slot is this round's: a fourth cell does not fit.
        assert_eq!(t.touch(15, 4, 1), Err(Full));
        assert_eq!(t.slot(15), None);
        // The next round may evict again: 11 (touched before 13 and 14) goes.
        let j = t.touch(15, 5, 1).unwrap().unwrap();
        assert_eq!(j.slot, 1);
    }

    #[test]
    fn the_walk_is_the_transition_rule_with_its_walls() {
        let grid0 = Grid {
            dims: [5, 5, 1],
            origin: [0.0; 3],
            step: [1.0; 3],
            actions: vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]],
            blocked: None,
        };
        // A wall along y = 3.
        let blocked = crate::env::obstacles::CellMask::from_fn(25, |c| c / 5 == 3);
        let grid = Grid {
            blocked: Some(std::sync::Arc::new(blocked)),
            ..grid0
        };
        let root = grid.cell([2, 2, 0]);
        let mut met = 0;
        for key in 0..200 {
            let r = SimRequest {
                belief: 0,
                path: vec![root, grid.transition(root, 1)],
                rollout_depth: 12,
                key,
            };
            let (mut cells, mut walls) = (Vec::new(), Vec::new());
            touched(&grid, &r, 32, &mut cells, &mut walls);
            let mut expect = Vec::new();
            crate::rollout::walk_cells(&grid, &r, &mut expect);
            assert_eq!(&cells[1..], &expect[..]);
            assert!(walls.iter().all(|&w| grid.is_blocked(w)));
            assert!(cells.iter().all(|&c| !grid.is_blocked(c)));
            met += walls.len();
        }
        // The walks do meet the wall (the test would not check walls otherwise).
        assert!(met > 50, "{met}");
    }
}
