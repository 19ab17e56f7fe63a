//! The counter-based generator behind rollout actions.
//!
//! A rollout's random actions are a pure function of (episode seed, planning call,
//! simulation index, step), so a simulation is repeatable, independent of the order in
//! which simulations are evaluated, and computable identically in Rust and in a shader:
//! only 32-bit integer multiply, add, xor and shift are used (the PCG-RXS-M-XS hash).

/// One round of the PCG output hash (O'Neill's `pcg_hash`).
#[inline]
pub fn pcg_hash(input: u32) -> u32 {
    let state = input.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28).wrapping_add(4))) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The key of one simulation.
pub fn rollout_key(seed: u64, planning_call: u32, simulation: u32) -> u32 {
    let mut h = pcg_hash(seed as u32 ^ 0x9E37_79B9);
    h = pcg_hash(h ^ (seed >> 32) as u32);
    h = pcg_hash(h ^ planning_call);
    pcg_hash(h ^ simulation)
}

/// The random action of rollout step `step` (0 = the first step after the tree leaf).
#[inline]
pub fn rollout_action(key: u32, step: u32, num_actions: u32) -> u32 {
    pcg_hash(key ^ pcg_hash(step)) % num_actions
}
