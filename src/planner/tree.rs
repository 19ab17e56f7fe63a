//! The POMCP search tree as flat arrays indexed by node id.
//!
//! The fantasised observation of an action is deterministic (the posterior mean), so each
//! action has exactly one observation child and the tree is a tree over action
//! sequences: node = the history reached by the actions on its path from the root. The
//! children of a node are created together (all K at once) and stored contiguously.

use crate::env::CellId;

/// Sentinel for "no node".
pub const NONE: u32 = u32::MAX;

/// Running statistics of the returns backed up through one node (Welford's update, so
/// the variance for the commitment tests is numerically stable).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReturnStats {
    /// Number of returns.
    pub visits: u32,
    /// Mean return.
    pub mean: f64,
    /// Sum of squared deviations from the mean.
    pub m2: f64,
}

impl ReturnStats {
    /// Adds one return.
    pub fn push(&mut self, g: f64) {
        self.visits += 1;
        let d = g - self.mean;
        self.mean += d / self.visits as f64;
        self.m2 += d * (g - self.mean);
    }

    /// Unbiased sample variance (NaN below two returns).
    pub fn sample_var(&self) -> f64 {
        if self.visits < 2 {
            f64::NAN
        } else {
            self.m2 / (self.visits - 1) as f64
        }
    }
}

/// A search tree over action sequences, struct-of-arrays; node 0 is the root.
#[derive(Debug, Clone, Default)]
pub struct Tree {
    /// `parent[i]`: the node whose action led to i ([`NONE`] for the root).
    pub parent: Vec<u32>,
    /// `action[i]`: the action taken at the parent to reach i (0 for the root).
    pub action: Vec<u8>,
    /// `cell[i]`: the robot's cell at node i.
    pub cell: Vec<CellId>,
    /// `depth[i]`: number of actions from the root (root = 0).
    pub depth: Vec<u16>,
    /// `first_child[i]`: id of the first of i's K contiguous children ([`NONE`] until i
    /// is expanded).
    pub first_child: Vec<u32>,
    /// `stats[i]`: the discounted returns from node i onward (the reward of reaching i
    /// included) of every simulation that passed through i.
    pub stats: Vec<ReturnStats>,
    /// Actions per node K.
    pub num_actions: usize,
}

impl Tree {
    /// A tree holding only the root at `cell`.
    pub fn new(root_cell: CellId, num_actions: usize) -> Self {
        let mut t = Self {
            num_actions,
            ..Self::default()
        };
        t.push_node(NONE, 0, root_cell, 0);
        t
    }

    fn push_node(&mut self, parent: u32, action: u8, cell: CellId, depth: u16) -> u32 {
        self.parent.push(parent);
        self.action.push(action);
        self.cell.push(cell);
        self.depth.push(depth);
        self.first_child.push(NONE);
        self.stats.push(ReturnStats::default());
        (self.parent.len() - 1) as u32
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// Whether node i has children.
    pub fn is_expanded(&self, i: u32) -> bool {
        self.first_child[i as usize] != NONE
    }

    /// Ids of node i's children, in action order (empty if unexpanded).
    pub fn children(&self, i: u32) -> std::ops::Range<u32> {
        let f = self.first_child[i as usize];
        if f == NONE {
            0..0
        } else {
            f..f + self.num_actions as u32
        }
    }

    /// Creates all K children of node i; `next_cell(a)` is the cell action a leads to.
    pub fn expand(&mut self, i: u32, next_cell: impl Fn(usize) -> CellId) {
        debug_assert!(!self.is_expanded(i));
        let depth = self.depth[i as usize] + 1;
        let first = self.len() as u32;
        for a in 0..self.num_actions {
            self.push_node(i, a as u8, next_cell(a), depth);
        }
        self.first_child[i as usize] = first;
    }

    /// The child of i with the highest mean return among visited children (first in
    /// action order on ties); `None` if no child was visited.
    pub fn best_child_by_mean(&self, i: u32) -> Option<u32> {
        let mut best: Option<u32> = None;
        for c in self.children(i) {
            let s = &self.stats[c as usize];
            if s.visits == 0 {
                continue;
            }
            if best.is_none_or(|b| s.mean > self.stats[b as usize].mean) {
                best = Some(c);
            }
        }
        best
    }
}
