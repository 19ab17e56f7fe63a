//! Fuzz generators for issue 25 (curves): extreme beta-curve parameters (α, β, steps,
//! total, actions: tiny, huge, denormal, non-finite, at and just past the limits) through
//! the function `gpomcp curves` calls. Each must be a schedule that follows the curve —
//! checked against Cantelli's bounds on the Beta distribution, computed from its mean and
//! variance alone, so an all-floor schedule of a curve that puts its mass early cannot
//! pass — or an error naming the first flag past its limit; never a panic.

use proptest::prelude::*;

use gpomcp::limits::{MAX_BETA_SHAPE, MAX_CURVE_STEPS, MAX_EPISODE_BUDGET, MIN_BETA_SHAPE};
use gpomcp::planner::allocation::{checked_schedule, AllocationMode};

fn shape() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => (-3.0f64..4.0).prop_map(|e| 10f64.powf(e)),
        1 => 0.5f64..10.0,
        1 => Just(MIN_BETA_SHAPE),
        1 => Just(MAX_BETA_SHAPE),
        1 => Just(f64::from_bits(MAX_BETA_SHAPE.to_bits() + 1)),
        1 => Just(f64::from_bits(MIN_BETA_SHAPE.to_bits() - 1)),
        1 => prop::sample::select(vec![
            0.0,
            -0.0,
            -1.0,
            5e-324,
            1e-310,
            1e-200,
            1e154,
            1e200,
            1e308,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ]),
    ]
}

fn steps() -> impl Strategy<Value = u32> {
    prop_oneof![
        6 => 2u32..400,
        1 => prop::sample::select(vec![0, 1, MAX_CURVE_STEPS + 1, u32::MAX]),
    ]
}

fn total() -> impl Strategy<Value = u32> {
    prop_oneof![
        4 => 0u32..100_000,
        1 => prop::sample::select(vec![
            0,
            1,
            (MAX_EPISODE_BUDGET / 200) as u32,
            (MAX_EPISODE_BUDGET / 200) as u32 + 1,
            u32::MAX,
        ]),
    ]
}

/// Cantelli's bounds on the Beta(α, β) CDF at x, from its mean μ and variance
/// σ² = μ(1 − μ)/(α + β + 1): F(x) ≤ σ²/(σ² + (μ − x)²) below the mean and
/// F(x) ≥ 1 − σ²/(σ² + (x − μ)²) above it.
fn cantelli(alpha: f64, beta: f64, x: f64) -> (f64, f64) {
    let mu = alpha / (alpha + beta);
    let var = mu * (1.0 - mu) / (alpha + beta + 1.0);
    let d2 = (x - mu) * (x - mu);
    if x < mu {
        (0.0, var / (var + d2))
    } else if x > mu {
        (1.0 - var / (var + d2), 1.0)
    } else {
        (0.0, 1.0)
    }
}

#[test]
fn extreme_curve_parameters_give_a_sane_schedule_or_name_the_flag() {
    let modes = prop_oneof![Just(AllocationMode::CarryOver), Just(AllocationMode::Slice)];
    let case = (shape(), shape(), steps(), total(), 0usize..30, modes);
    crate::fuzz::runner(96)
        .run(&case, |(alpha, beta, steps, total, actions, mode)| {
            let result = checked_schedule(alpha, beta, mode, steps, total, actions);
            // Which flag, if any, is past its limit (checked in the command's order).
            let in_range = |v: f64| (MIN_BETA_SHAPE..=MAX_BETA_SHAPE).contains(&v);
            let refused = if !in_range(alpha) {
                Some("--alpha")
            } else if !in_range(beta) {
                Some("--beta")
            } else if !(2..=MAX_CURVE_STEPS).contains(&steps) {
                Some("--steps")
            } else if u64::from(steps) * u64::from(total) > MAX_EPISODE_BUDGET {
                Some("--total")
            } else {
                None
            };
            let schedule = match (result, refused) {
                (Err(e), Some(flag)) => {
                    prop_assert_eq!(&e.key, flag);
                    prop_assert!(e.to_string().contains("limit") || e.to_string().contains("must"), "{}", e);
                    return Ok(());
                }
                (Ok(s), None) => s,
                (r, flag) => {
                    return Err(TestCaseError::fail(format!(
                        "α {alpha:e}, β {beta:e}, steps {steps}, total {total}: {r:?}, expected refusal by {flag:?}"
                    )))
                }
            };
            let floor = actions as u32 + 2;
            prop_assert_eq!(schedule.len(), steps as usize - 1);
            prop_assert!(schedule.iter().all(|&n| n >= floor));
            // The cumulative allocation after call u follows the curve at x = (u+1)/T:
            // at least ⌊F·R⌋ (carry-over) or F·R less one dropped fraction per call
            // (slice), at most F·R plus the floor's excess; F within Cantelli's bounds,
            // 2 rollouts of slack for the CDF's ~1e-10 error at R up to 4·10^9.
            let r = f64::from(total);
            let mut cum = 0.0;
            for (u, &n) in schedule.iter().enumerate() {
                cum += f64::from(n);
                let calls = (u + 1) as f64;
                let (lo, hi) = cantelli(alpha, beta, calls / f64::from(steps));
                let dropped = match mode {
                    AllocationMode::CarryOver => 1.0,
                    AllocationMode::Slice => calls,
                };
                prop_assert!(
                    cum >= lo * r - dropped - 2.0,
                    "α {alpha:e} β {beta:e} T {steps} R {total} {mode:?}: {cum} rollouts after call {u}, below the curve's {}",
                    lo * r
                );
                prop_assert!(
                    cum <= hi * r + calls * f64::from(floor) + 2.0,
                    "α {alpha:e} β {beta:e} T {steps} R {total} {mode:?}: {cum} rollouts after call {u}, above the curve's {}",
                    hi * r
                );
            }
            Ok(())
        })
        .unwrap();
}
