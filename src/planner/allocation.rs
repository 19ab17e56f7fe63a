//! Rollout allocation: how many simulations each planning call gets.
//!
//! The paper's first improvement (section "Rollout Allocation"): instead of splitting the
//! episode's budget R evenly over its T steps, follow a cumulative Beta(α, β) curve F, so
//! that few rollouts are spent while the belief knows little (cold start) and more once
//! there is information to plan on, without starving the end of the episode.
//!
//! # Rounding, the floor, and what an episode spends
//!
//! Every allocation is the round-down of a real number, then raised to the floor K + 2
//! (K = actions: enough for the root's K children plus a couple more, so a call can
//! always expand the root and compare its arms). Over the calls u = 0..m−1 of an episode
//! (m = 199 for the reference episode of T = 200 steps), with `used` the sum of the
//! previous allocations:
//!
//! * [`RolloutAllocation::Fixed`] spends m · max(⌊R/T⌋, K + 2).
//! * Carry-over spends exactly max over j ∈ {−1, 0, …, m−1} of
//!   ⌊F((j+1)/T)·R⌋ + (m−1−j)·(K+2) (the j = −1 term is m·(K+2)). Because `used` is an
//!   integer, ⌊F·R − used⌋ = ⌊F·R⌋ − used, so each call brings the total to
//!   max(⌊F((u+1)/T)·R⌋, previous total + K + 2). The floor's excess is therefore *repaid*:
//!   once the curve outgrows it, the total is back to ⌊F((u+1)/T)·R⌋, and the only
//!   rounding loss of the whole episode is the final fraction (< 1). In particular, when
//!   the last call is not floored the episode spends exactly ⌊F(m/T)·R⌋.
//! * Slice spends Σ_u max(⌊s_u⌋, K + 2) with s_u = (F((u+1)/T) − F(u/T))·R, i.e.
//!   F(m/T)·R plus Σ over floored calls of (K + 2 − s_u), minus the fractions ⌊s_u⌋ drops
//!   on unfloored calls (< 1 each). The floor's excess is never repaid.
//!
//! The episode's own budget is F(1)·R = R; when the last executed action is number m < T
//! (the reference loop stops at m = T − 1) the slice F(1) − F(m/T) is never planned for.

use serde::{Deserialize, Serialize};
use statrs::distribution::{Beta, ContinuousCDF};

/// What happens to the rollouts of steps skipped by plan commitment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AllocationMode {
    /// Allocate F((u+1)/T)·R − used: anything not spent so far (skipped steps' slices,
    /// rounding) is available to the next call.
    CarryOver,
    /// Allocate (F((u+1)/T) − F(u/T))·R: each call gets its own step's slice, and the
    /// slices of skipped steps are lost (the mode of the paper's combined experiment).
    Slice,
}

/// How a planning call's simulation budget is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RolloutAllocation {
    /// ⌊R/T⌋ per call, the usual even split (the baseline).
    Fixed,
    /// Follow the cumulative Beta(α, β) curve.
    Beta {
        alpha: f64,
        beta: f64,
        mode: AllocationMode,
    },
    /// Stop each call when a rule says the root's choice is settled, re-spreading what is
    /// left over the remaining steps ([`super::adaptive`]).
    Adaptive(super::adaptive::AdaptiveAllocation),
}

impl RolloutAllocation {
    /// Simulations for the planning call made after `executed` actions (u), in an episode
    /// of `steps` steps (T) with total budget `total` (R), `used` simulations spent so
    /// far, and `num_actions` = K.
    ///
    /// (Adaptive: the call's cap, [`super::adaptive::AdaptiveAllocation::call_budget`].)
    /// The result is the round-down of the mode's value (carry-over saturates at 0 when
    /// `used` is already past the curve), raised to the floor K + 2; see the module docs
    /// for what this makes an episode spend. Panics if `steps` is 0, or (Beta) if α or β
    /// is not a positive finite number.
    pub fn allocate(
        &self,
        executed: u32,
        steps: u32,
        total: u32,
        used: u64,
        num_actions: usize,
    ) -> u32 {
        let floor = u32::try_from(num_actions + 2).unwrap_or(u32::MAX);
        let raw = match *self {
            Self::Fixed => total / steps,
            // The call's cap; its stopping rule may end it earlier. Actions still to
            // execute: the episode's T − 1 less those executed.
            Self::Adaptive(a) => {
                let remaining = steps.saturating_sub(executed + 1);
                a.call_budget(remaining, steps, total, used, num_actions)
                    .cap
            }
            Self::Beta { alpha, beta, mode } => {
                let curve = |u: u32| beta_cdf(alpha, beta, f64::from(u) / f64::from(steps));
                let r = f64::from(total);
                let value = match mode {
                    AllocationMode::CarryOver => curve(executed + 1) * r - used as f64,
                    AllocationMode::Slice => (curve(executed + 1) - curve(executed)) * r,
                };
                // The CDF is computed to ~1e-12, so a value that is an integer in exact
                // arithmetic (beta(1, 1): 150 per call) can come out a hair below it;
                // ROUNDING_SLACK keeps such values from losing a whole rollout.
                // `as` saturates: negative (used past the curve) becomes 0.
                (value + ROUNDING_SLACK).floor() as u32
            }
        };
        raw.max(floor)
    }

    /// Each planning call's allocation over a whole episode without plan commitment (one
    /// call per step, calls u = 0..T−2): what `gpomcp curves` prints and Fig. 2a draws.
    pub fn schedule(&self, steps: u32, total: u32, num_actions: usize) -> Vec<u32> {
        let mut used = 0u64;
        (0..steps.saturating_sub(1))
            .map(|u| {
                let n = self.allocate(u, steps, total, used, num_actions);
                used += u64::from(n);
                n
            })
            .collect()
    }
}

/// Added before rounding down an allocation: far above the CDF's error, far below one
/// rollout.
const ROUNDING_SLACK: f64 = 1e-6;

/// Cumulative Beta(α, β) distribution at x (0 below 0, 1 from 1 on, so a call past the
/// end of the episode sees the whole budget). Panics if α or β is not positive and finite.
pub fn beta_cdf(alpha: f64, beta: f64, x: f64) -> f64 {
    Beta::new(alpha, beta)
        .expect("Beta curve parameters must be positive and finite")
        .cdf(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixed_schedule_is_the_even_split_with_its_floor() {
        // R/T = 30000/200 = 150 per call, 199 calls.
        let s = RolloutAllocation::Fixed.schedule(200, 30000, 5);
        assert_eq!(s.len(), 199);
        assert!(s.iter().all(|&n| n == 150));
        // Below the floor K + 2 = 7 every call gets 7.
        assert!(RolloutAllocation::Fixed
            .schedule(10, 20, 5)
            .iter()
            .all(|&n| n == 7));
    }

    #[test]
    fn a_carry_over_schedule_spends_the_curve_up_to_the_last_call() {
        // beta(1, 1) is the identity CDF: each call brings the total to floor(u+1)/T * R.
        let a = RolloutAllocation::Beta {
            alpha: 1.0,
            beta: 1.0,
            mode: AllocationMode::CarryOver,
        };
        let s = a.schedule(200, 30000, 5);
        assert!(s.iter().all(|&n| n == 150), "{s:?}");
        // beta(6, 1): F(x) = x^6, so the first calls are floored at K + 2 and the total
        // after the last call (u = 198) is floor((199/200)^6 * 30000).
        let a = RolloutAllocation::Beta {
            alpha: 6.0,
            beta: 1.0,
            mode: AllocationMode::CarryOver,
        };
        let s = a.schedule(200, 30000, 5);
        assert_eq!(s[0], 7);
        let want = ((199.0f64 / 200.0).powi(6) * 30000.0).floor() as u64;
        assert_eq!(s.iter().map(|&n| u64::from(n)).sum::<u64>(), want);
    }
}
