//! UCB1 (the tree policy of UCT): an unvisited child first, in action order; then
//! mean + C·sqrt(ln N_parent / n_child).

use super::tree::Tree;

/// The child of `node` that UCB1 with exploration constant `c` selects.
pub fn ucb1_select(tree: &Tree, node: u32, c: f64) -> u32 {
    let children = tree.children(node);
    debug_assert!(!children.is_empty(), "UCB1 needs an expanded node");
    if let Some(u) = children
        .clone()
        .find(|&ch| tree.stats[ch as usize].visits == 0)
    {
        return u;
    }
    let ln_n = (tree.stats[node as usize].visits as f64).ln();
    let mut best = children.start;
    let mut best_score = f64::NEG_INFINITY;
    for ch in children {
        let s = &tree.stats[ch as usize];
        let score = s.mean + c * (ln_n / s.visits as f64).sqrt();
        if score > best_score {
            best_score = score;
            best = ch;
        }
    }
    best
}
