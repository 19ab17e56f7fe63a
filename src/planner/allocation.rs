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

use crate::limits::LimitError;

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
        let floor = u32::try_from(num_actions.saturating_add(2)).unwrap_or(u32::MAX);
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

/// The schedule `gpomcp curves` prints ([`RolloutAllocation::schedule`] of the beta curve),
/// its inputs first checked against their limits: α and β within
/// [[`crate::limits::MIN_BETA_SHAPE`], [`crate::limits::MAX_BETA_SHAPE`]] (where the CDF
/// is accurate; past them it silently gave every call the floor), steps ≥ 2 and the
/// steps and budget within [`crate::limits::curve_size`]. Errors name the flag.
pub fn checked_schedule(
    alpha: f64,
    beta: f64,
    mode: AllocationMode,
    steps: u32,
    total: u32,
    actions: usize,
) -> Result<Vec<u32>, LimitError> {
    crate::limits::beta_shape("--alpha", alpha)?;
    crate::limits::beta_shape("--beta", beta)?;
    if steps < 2 {
        return Err(LimitError::new(
            "--steps",
            format!("must be >= 2 (one action needs two samples), got {steps}"),
        ));
    }
    crate::limits::curve_size(steps, total)?;
    Ok(RolloutAllocation::Beta { alpha, beta, mode }.schedule(steps, total, actions))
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

#[cfg(test)]
mod reference_tests {
    // Expected numbers come from the SciPy table in REFERENCE.md or from hand calculations
    // written out beside each check.
    // The Beta(6, 1) and Beta(4, 4) CDFs are polynomials, so the allocation checks use
    // closed forms rather than the crate's `beta_cdf`.
    use super::*;
    use crate::planner::testing::{assert_close, assert_close_rel};

    #[test]
    fn beta_cdf_matches_scipy() {
        // (α, β, x, F) from REFERENCE.md. (6, 1): F = x⁶, so 0.1⁶ = 1e-6, 0.5⁶ = 0.015625,
        // 0.9⁶ = 0.531441. (4, 4): F = Σ_{j=4..7} C(7,j) x^j (1−x)^{7−j}, e.g. at 0.1:
        // 35·1e-4·0.729 + 21·1e-5·0.81 + 7·1e-6·0.9 + 1e-7 = 0.002728.
        // (0.75, 0.75) has no closed form: the table's 10 decimals, and 40-digit mpmath
        // (betainc(0.75, 0.75, 0, x, regularized=True)) rounded to the nearest f64. The
        // tolerance is relative 1e-12 (the polynomial cases are exact; a wrong 10th
        // decimal of the table fails), the table itself to half a unit of its last decimal.
        let table = [
            (6.0, 1.0, [1e-6, 0.015625, 0.531441]),
            (4.0, 4.0, [0.002728, 0.5, 0.997272]),
            (0.75, 0.75, [0.1414940963720734, 0.5, 0.8585059036279266]),
        ];
        for (a, b, want) in table {
            for (x, f) in [0.1, 0.5, 0.9].into_iter().zip(want) {
                assert_close_rel(
                    beta_cdf(a, b, x),
                    f,
                    1e-12,
                    &format!("Beta({a}, {b}) at {x}"),
                );
            }
        }
        for (x, f) in [(0.1, 0.1414940964), (0.9, 0.8585059036)] {
            assert_close(beta_cdf(0.75, 0.75, x), f, 0.5e-10 + 1e-15, "vs table");
        }
    }

    const R: u32 = 30_000;
    const T: u32 = 200;
    const K: usize = 5;
    /// The reference episode: calls after u = 0..198 executed actions.
    const CALLS: u32 = 199;

    fn beta61(x: f64) -> f64 {
        x.powi(6)
    }

    /// I_x(4, 4) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷ (the binomial sum expanded).
    fn beta44(x: f64) -> f64 {
        35.0 * x.powi(4) - 84.0 * x.powi(5) + 70.0 * x.powi(6) - 20.0 * x.powi(7)
    }

    fn curve(alpha: f64, beta: f64, mode: AllocationMode) -> RolloutAllocation {
        RolloutAllocation::Beta { alpha, beta, mode }
    }

    /// Runs calls at the given u's, feeding back the simulations spent; returns allocations.
    fn run_episode(alloc: RolloutAllocation, calls: impl IntoIterator<Item = u32>) -> Vec<u32> {
        let mut used = 0u64;
        calls
            .into_iter()
            .map(|u| {
                let a = alloc.allocate(u, T, R, used, K);
                used += u64::from(a);
                a
            })
            .collect()
    }

    #[test]
    fn fixed_allocation_is_an_even_split() {
        // 30000 / 200 = 150 at every call, whatever has been used.
        for (u, used) in [(0, 0), (57, 12_345), (198, 40_000)] {
            assert_eq!(RolloutAllocation::Fixed.allocate(u, T, R, used, K), 150);
        }
        // 199 calls × 150 = 29,850.
        let total: u32 = run_episode(RolloutAllocation::Fixed, 0..CALLS).iter().sum();
        assert_eq!(total, 29_850);
        // A budget below K + 2 per step is raised to the floor: 1000 / 200 = 5 < 7.
        assert_eq!(RolloutAllocation::Fixed.allocate(0, T, 1000, 0, K), 7);
    }

    #[test]
    fn beta_allocation_per_step_by_hand() {
        let slice61 = curve(6.0, 1.0, AllocationMode::Slice);
        let carry61 = curve(6.0, 1.0, AllocationMode::CarryOver);
        let slice44 = curve(4.0, 4.0, AllocationMode::Slice);
        let carry44 = curve(4.0, 4.0, AllocationMode::CarryOver);

        // Beta(6, 1), F(x) = x⁶.
        // u = 0: F(1/200)·30000 = 0.005⁶·30000 = 1.5625e-14·30000 = 4.69e-10 → 0 → floor 7.
        assert_eq!(slice61.allocate(0, T, R, 0, K), 7);
        assert_eq!(carry61.allocate(0, T, R, 0, K), 7);
        // u = 100: 0.505² = 0.255025, 0.505³ = 0.128787625, 0.505⁶ = 0.016586252353140625;
        // 0.5⁶ = 0.015625. Slice: (0.016586252353 − 0.015625)·30000 = 28.8376 → 28.
        assert_eq!(slice61.allocate(100, T, R, 0, K), 28);
        // Carry-over: F(101/200)·30000 = 497.5876; with 400 used → 97.58 → 97; with 707 used
        // (101 floored calls of 7) it is negative → 0 → floor 7.
        assert_eq!(carry61.allocate(100, T, R, 400, K), 97);
        assert_eq!(carry61.allocate(100, T, R, 707, K), 7);
        // u = 198: 0.995² = 0.990025, 0.995³ = 0.985074875, 0.995⁶ = 0.970372509356265625;
        // 0.99⁶ = 0.970299² = 0.941480149401. Slice: 0.028892359955·30000 = 866.77 → 866.
        // Carry-over with 28000 used: 29111.175 − 28000 → 1111.
        assert_eq!(slice61.allocate(198, T, R, 0, K), 866);
        assert_eq!(carry61.allocate(198, T, R, 28_000, K), 1111);

        // Beta(4, 4), F(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷.
        // u = 0: F(0.005) = 2.1875e-8 − 2.625e-10 + 1.09e-12 − 1.6e-15 = 2.16136e-8;
        // ·30000 = 6.5e-4 → 0 → 7.
        assert_eq!(slice44.allocate(0, T, R, 0, K), 7);
        assert_eq!(carry44.allocate(0, T, R, 0, K), 7);
        // u = 100: x = 0.505, x⁴ = 0.065037750625, x⁵ = 0.032844064065625,
        // x⁶ = 0.016586252353140625, x⁷ = 0.008376057438336015625;
        // F = 2.276321271875 − 2.7589013815125 + 1.16103766471984 − 0.16752114876672
        //   = 0.51093640631562; F(0.5) = 0.5 (symmetry). Slice: 0.01093640631562·30000
        //   = 328.09 → 328; carry-over with 15000 used: 15328.09 − 15000 → 328.
        assert_eq!(slice44.allocate(100, T, R, 0, K), 328);
        assert_eq!(carry44.allocate(100, T, R, 15_000, K), 328);
        // u = 198: the curve is flat at the end; by symmetry F(0.995) − F(0.99) equals
        // F(0.01) − F(0.005) = 3.4167e-7 − 2.1614e-8 = 3.2006e-7; ·30000 = 0.0096 → 0 → 7.
        assert_eq!(slice44.allocate(198, T, R, 0, K), 7);
    }

    #[test]
    fn slice_episode_total_is_curve_plus_floor_excess() {
        // Documented: slice spends F(m/T)·R + Σ_{floored} (K + 2 − s_u) − (fractions dropped on
        // unfloored calls, < 1 each), with s_u = (F((u+1)/T) − F(u/T))·R and m = 199.
        for (alpha, beta, f) in [(6.0, 1.0, beta61 as fn(f64) -> f64), (4.0, 4.0, beta44)] {
            let total: u32 = run_episode(curve(alpha, beta, AllocationMode::Slice), 0..CALLS)
                .iter()
                .sum();
            let slice = |u: u32| (f(f64::from(u + 1) / 200.0) - f(f64::from(u) / 200.0)) * 30_000.0;
            let floored = (0..CALLS).filter(|&u| slice(u) < 7.0);
            let excess: f64 = floored.clone().map(|u| 7.0 - slice(u)).sum();
            let unfloored = CALLS as usize - floored.count();
            let ideal = f(199.0 / 200.0) * 30_000.0 + excess;
            let shortfall = ideal - f64::from(total);
            assert!(
                (0.0..unfloored as f64).contains(&shortfall),
                "Beta({alpha}, {beta}): total {total}, curve + floor excess {ideal}"
            );
        }
        // Exact rational arithmetic gives 29,494 (76 floored calls) and 30,061 (29).
        let total = |a, b| -> u32 {
            run_episode(curve(a, b, AllocationMode::Slice), 0..CALLS)
                .iter()
                .sum()
        };
        assert_eq!(total(6.0, 1.0), 29_494);
        assert_eq!(total(4.0, 4.0), 30_061);
    }

    #[test]
    fn carry_over_episode_total_repays_the_floor() {
        // Documented: carry-over spends max_{j = −1..m−1} ⌊F((j+1)/T)·R⌋ + (m−1−j)(K+2).
        for (alpha, beta, f) in [(6.0, 1.0, beta61 as fn(f64) -> f64), (4.0, 4.0, beta44)] {
            let total: u32 = run_episode(curve(alpha, beta, AllocationMode::CarryOver), 0..CALLS)
                .iter()
                .sum();
            let expected = (-1..CALLS as i64)
                .map(|j| {
                    let curve = (f((j + 1) as f64 / 200.0) * 30_000.0).floor() as i64;
                    curve + (CALLS as i64 - 1 - j) * 7
                })
                .max()
                .unwrap();
            assert_eq!(i64::from(total), expected, "Beta({alpha}, {beta})");
        }
        // Beta(6, 1): the floored early calls (u ≲ 77) are repaid and the last call is not
        // floored, so the episode spends exactly ⌊0.995⁶·30000⌋ = ⌊29111.175⌋ = 29,111.
        let total: u32 = run_episode(curve(6.0, 1.0, AllocationMode::CarryOver), 0..CALLS)
            .iter()
            .sum();
        assert_eq!(total, 29_111);
    }

    #[test]
    fn skipped_steps_carry_over_versus_slice() {
        // Plan commitment executes 3 actions after the call at u = 100: the calls at u = 101
        // and 102 never happen. Beta(4, 4), whose early floor excess is long repaid by u = 100.
        let skipping: Vec<u32> = (0..=100).chain(103..CALLS).collect();
        for mode in [AllocationMode::CarryOver, AllocationMode::Slice] {
            let alloc = curve(4.0, 4.0, mode);
            let full = run_episode(alloc, 0..CALLS);
            let skip = run_episode(alloc, skipping.iter().copied());
            let at_103 = skip[101];
            let full_total: u32 = full.iter().sum();
            let skip_total: u32 = skip.iter().sum();
            match mode {
                AllocationMode::CarryOver => {
                    // The next call gets the skipped slices back: what calls 101, 102, 103
                    // would have had together (327 + 328 + 327 = 982 in exact arithmetic),
                    // and the episode's total is unchanged.
                    assert_eq!(at_103, full[101] + full[102] + full[103]);
                    assert_eq!(at_103, 982);
                    assert_eq!(skip_total, full_total);
                }
                AllocationMode::Slice => {
                    // The next call gets only its own slice; the two skipped slices are lost.
                    assert_eq!(at_103, full[103]);
                    assert_eq!(skip_total, full_total - full[101] - full[102]);
                    assert_eq!(full_total - skip_total, 327 + 327);
                }
            }
        }
    }
}
