//! UCB1 (the tree policy of UCT): an unvisited child first, in action order; then
//! mean + C·sqrt(ln N_parent / n_child). The logarithm is `libm`'s, not the platform's:
//! glibc's picks FMA variants at run time, and a tie decided by a last bit would then
//! depend on the CPU.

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
    let ln_n = libm::log(tree.stats[node as usize].visits as f64);
    let arms = children.clone().map(|ch| {
        let s = &tree.stats[ch as usize];
        (s.visits, s.mean)
    });
    children.start + ucb1_best(arms, ln_n, c) as u32
}

/// The index of the arm (pulls n ≥ 1, mean) of largest mean + c·sqrt(ln_n / n), the first
/// of equals: UCB1's score, in the one form every UCB1 of the planner uses (the tree's,
/// its virtual-loss variant and the root's [`super::arms::Ucb1`]), so they choose alike.
pub fn ucb1_best(arms: impl Iterator<Item = (u32, f64)>, ln_n: f64, c: f64) -> usize {
    let mut best = 0;
    let mut best_score = f64::NEG_INFINITY;
    for (i, (n, mean)) in arms.enumerate() {
        let score = mean + c * (ln_n / n as f64).sqrt();
        if score > best_score {
            best_score = score;
            best = i;
        }
    }
    best
}

/// The virtual loss of a node's children while simulations are in flight: each in-flight
/// simulation through a child counts as one visit whose return is the lowest mean among
/// the node's visited children (a loss on the node's own return scale, whatever the
/// field's units). Returns per child (visits + in-flight, mean with the virtual returns);
/// a child with no real visits gets the loss as its mean.
pub fn virtual_means(tree: &Tree, pending: &[u32], node: u32) -> (Vec<u32>, Vec<f64>) {
    let pend = |c: u32| pending.get(c as usize).copied().unwrap_or(0);
    let loss = tree
        .children(node)
        .filter(|&c| tree.stats[c as usize].visits > 0)
        .map(|c| tree.stats[c as usize].mean)
        .fold(f64::INFINITY, f64::min);
    let loss = if loss.is_finite() { loss } else { 0.0 };
    tree.children(node)
        .map(|c| {
            let s = &tree.stats[c as usize];
            let (n, v) = (s.visits, pend(c));
            let mean = match (n, v) {
                (_, 0) => s.mean,
                (0, _) => loss,
                _ => (n as f64 * s.mean + v as f64 * loss) / (n + v) as f64,
            };
            (n + v, mean)
        })
        .unzip()
}

/// UCB1 with in-flight simulations counted by the virtual loss ([`virtual_means`]): a
/// child neither visited nor in flight first (action order); then, among children that
/// have only in-flight visits, none is preferred to a visited one by its (virtual) mean
/// alone — all are scored with mean + C·sqrt(ln(N + V) / (n + v)). With nothing in flight
/// below `node` this is exactly [`ucb1_select`].
pub fn ucb1_select_virtual(tree: &Tree, pending: &[u32], node: u32, c: f64) -> u32 {
    let in_flight = pending.get(node as usize).copied().unwrap_or(0);
    if in_flight == 0 {
        return ucb1_select(tree, node, c);
    }
    let children = tree.children(node);
    debug_assert!(!children.is_empty(), "UCB1 needs an expanded node");
    let pend = |ch: u32| pending.get(ch as usize).copied().unwrap_or(0);
    if let Some(u) = children
        .clone()
        .find(|&ch| tree.stats[ch as usize].visits == 0 && pend(ch) == 0)
    {
        return u;
    }
    let (counts, means) = virtual_means(tree, pending, node);
    let ln_n = libm::log((tree.stats[node as usize].visits + in_flight) as f64);
    let arms = counts.iter().copied().zip(means.iter().copied());
    children.start + ucb1_best(arms, ln_n, c) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A root with three children whose returns are given.
    fn tree(returns: &[&[f64]]) -> Tree {
        let mut t = Tree::new(0, returns.len());
        t.expand(0, |a| a as u32 + 1);
        for (a, rs) in returns.iter().enumerate() {
            for &g in rs.iter() {
                t.stats[1 + a].push(g);
                t.stats[0].push(g);
            }
        }
        t
    }

    #[test]
    fn ucb1_takes_unvisited_children_first_then_the_bound() {
        let t = tree(&[&[1.0], &[], &[3.0]]);
        assert_eq!(ucb1_select(&t, 0, 1.0), 2);
        // All visited: mean + C sqrt(ln 3 / 1) → the largest mean with equal counts.
        let t = tree(&[&[1.0], &[2.0], &[3.0]]);
        assert_eq!(ucb1_select(&t, 0, 1.0), 3);
        // C large: the least-visited child. ln 4 = 1.386; child 1 (2 visits, mean 5):
        // 5 + 10·0.832 = 13.3; child 2 (1 visit, mean 0): 0 + 10·1.177 = 11.8; child 3
        // (1, mean 2): 2 + 11.77 = 13.77 → child 3.
        let t = tree(&[&[5.0, 5.0], &[0.0], &[2.0]]);
        assert_eq!(ucb1_select(&t, 0, 10.0), 3);
    }

    #[test]
    fn virtual_loss_spreads_in_flight_simulations() {
        // Child 1 has one visit (mean 4); 2 and 3 none. One simulation in flight through
        // child 2: the next goes to child 3 (unvisited and not in flight).
        let t = tree(&[&[4.0], &[], &[]]);
        let mut pending = vec![0; t.len()];
        pending[0] = 1;
        pending[2] = 1;
        assert_eq!(ucb1_select_virtual(&t, &pending, 0, 1.0), 3);
        // Nothing in flight: exactly UCB1 (child 2, the first unvisited).
        assert_eq!(ucb1_select_virtual(&t, &vec![0; t.len()], 0, 1.0), 2);
    }

    #[test]
    fn virtual_loss_uses_the_lowest_sibling_mean() {
        // Means 1 and 3 (one visit each); two simulations in flight through the better
        // child: its virtual mean is (1·3 + 2·1) / 3 = 5/3 (the loss is the lowest sibling
        // mean, 1).
        let t = tree(&[&[1.0], &[3.0]]);
        let mut pending = vec![0; t.len()];
        pending[0] = 2;
        pending[2] = 2;
        let (counts, means) = virtual_means(&t, &pending, 0);
        assert_eq!(counts, vec![1, 3]);
        assert!((means[1] - 5.0 / 3.0).abs() < 1e-15);
        assert_eq!(means[0], 1.0);
        // With C = 1: child 1: 1 + sqrt(ln 4 / 1) = 2.177; child 2: 1.667 + sqrt(ln 4 / 3)
        // = 2.346 → child 2; with 6 in flight: (3 + 6)/7 = 1.286 + sqrt(ln 8 / 7) = 1.83
        // vs 1 + sqrt(ln 8) = 2.44 → child 1.
        assert_eq!(ucb1_select_virtual(&t, &pending, 0, 1.0), 2);
        pending[0] = 6;
        pending[2] = 6;
        assert_eq!(ucb1_select_virtual(&t, &pending, 0, 1.0), 1);
    }
}
