//! The paper's three improvements as pure algorithms: rollout allocation, root
//! exploration (UGapEb, Successive Rejects) and the plan-commitment statistics.
//!
//! Expected numbers come from the SciPy table in REFERENCE.md or from hand calculations
//! written out beside each check (the Beta(6, 1) and Beta(4, 4) CDFs are polynomials, so
//! the allocation checks use closed forms rather than the crate's `beta_cdf`).

use gpomcp::planner::allocation::{beta_cdf, AllocationMode, RolloutAllocation};
use gpomcp::planner::commit_stats::{ugapec_beta, ugapec_check, welch_ttest};
use gpomcp::planner::successive_rejects::{phase_lengths, SuccessiveRejects};
use gpomcp::planner::ugapeb::{exploration_a, UGapEb};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (tolerance {tol})"
    );
}

/// Mean and unbiased sample variance of a raw sample.
fn summary(xs: &[f64]) -> (f64, f64, u32) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var, xs.len() as u32)
}

// ---------------------------------------------------------------- commitment statistics

#[test]
fn welch_ttest_matches_scipy() {
    // (a, b, t, df, p) from REFERENCE.md (scipy.stats.ttest_ind(a, b, equal_var=False)).
    type Case<'a> = (&'a [f64], &'a [f64], f64, f64, f64);
    let cases: [Case; 2] = [
        (
            &[12.1, 14.3, 13.8, 15.2, 12.9, 14.7],
            &[11.0, 12.2, 11.7, 13.1, 10.9, 12.5, 11.8, 12.0],
            3.5844248166,
            7.9399810963,
            0.0072316409,
        ),
        (
            &[5.0, 5.1, 4.9],
            &[5.05, 4.95, 5.0, 5.1],
            -0.3779644730,
            3.2347188265,
            0.7289110484,
        ),
    ];
    for (a, b, t, df, p) in cases {
        let (m1, v1, n1) = summary(a);
        let (m2, v2, n2) = summary(b);
        let w = welch_ttest(m1, v1, n1, m2, v2, n2);
        assert_close(w.t, t, 1e-8, "t");
        assert_close(w.df, df, 1e-8, "df");
        assert_close(w.p, p, 1e-8, "p");
        // The test is symmetric: swapping the samples flips t only.
        let s = welch_ttest(m2, v2, n2, m1, v1, n1);
        assert_close(s.t, -t, 1e-8, "swapped t");
        assert_close(s.p, p, 1e-8, "swapped p");
    }
}

#[test]
fn welch_ttest_degenerate_inputs_give_nan_p() {
    // Both variances zero: t = ±inf / NaN and df = 0/0.
    assert!(welch_ttest(1.0, 0.0, 5, 0.0, 0.0, 5).p.is_nan());
    // A single sample on one side: N − 1 = 0 in the df denominator.
    assert!(welch_ttest(1.0, 0.0, 1, 0.0, 1.0, 5).p.is_nan());
    // NaN statistics (what ReturnStats::sample_var gives below two returns).
    assert!(welch_ttest(1.0, f64::NAN, 1, 0.0, 1.0, 5).p.is_nan());
    assert!(welch_ttest(f64::NAN, 1.0, 5, 0.0, 1.0, 5).p.is_nan());
    // One variance zero is fine: df = N₂ − 1 = 4 exactly, since s₁ = 0 drops out.
    let w = welch_ttest(1.0, 0.0, 5, 0.0, 1.0, 5);
    assert_close(w.df, 4.0, 1e-12, "df with one zero variance");
    assert!(w.p > 0.0 && w.p < 1.0);
}

#[test]
fn welch_ttest_p_has_no_cancellation_for_large_t() {
    // t = 100 / √(2/10) = 223.6 with df = 18: 1 − cdf would round to exactly 0; the
    // survival function keeps a tiny positive p.
    let w = welch_ttest(100.0, 1.0, 10, 0.0, 1.0, 10);
    assert_close(w.df, 18.0, 1e-9, "df of equal samples = 2(N − 1)");
    assert!(w.p > 0.0 && w.p < 1e-30, "p = {}", w.p);
}

#[test]
fn ugapec_beta_by_hand() {
    // b = 2, K = 5, t = 100, δ = 0.1, T_k = 20:
    // ln(4·5·100³/0.1) = ln(2e8) = 19.1138279245; ½·19.1138279245/20 = 0.4778456981;
    // √ = 0.6912638412; ×2 = 1.3825276823.
    assert_close(
        ugapec_beta(2.0, 5, 100, 0.1, 20),
        1.3825276823,
        1e-9,
        "beta",
    );
    assert_eq!(ugapec_beta(2.0, 5, 100, 0.1, 0), f64::INFINITY);
}

#[test]
fn ugapec_check_by_hand() {
    // Three arms, pulls [40, 30, 30] (t = 100), means [1.0, 0.2, 0.0], b = 1, δ = 0.1:
    // ln(4·3·100³/0.1) = ln(1.2e8) = 18.6030023007;
    // β₀ = √(½·18.6030023/40) = √0.2325375288 = 0.4822214520,
    // β₁ = β₂ = √(½·18.6030023/30) = √0.3100500383 = 0.5568213702.
    // U = [1.4822214520, 0.7568213702, 0.5568213702], L = [0.5177785480, −0.3568213702,
    // −0.5568213702]; B₀ = U₁ − L₀ = 0.2390428222, B₁ = U₀ − L₁ = 1.8390428222,
    // B₂ = U₀ − L₂ = 2.0390428222; J = 0.
    let pulls = [40, 30, 30];
    let means = [1.0, 0.2, 0.0];
    let (b_j, confident) = ugapec_check(&pulls, &means, 1.0, 0.1, 0.25);
    assert_close(b_j, 0.2390428222, 1e-9, "B_J");
    assert!(confident, "B_J = 0.239 < ε = 0.25");
    let (_, confident) = ugapec_check(&pulls, &means, 1.0, 0.1, 0.2);
    assert!(!confident, "B_J = 0.239 ≥ ε = 0.2");

    // Two arms, 50 pulls each (t = 100), means [0.0, 0.5], b = 1:
    // ln(4·2·100³/0.1) = ln(8e7) = 18.1975371926; β = √(½·18.1975371926/50) = 0.4265857146;
    // B₀ = (0.5 + β) − (0 − β) = 0.5 + 2β, B₁ = (0 + β) − (0.5 − β) = 2β − 0.5 = 0.3531714293.
    let (b_j, confident) = ugapec_check(&[50, 50], &[0.0, 0.5], 1.0, 0.1, 0.5);
    assert_close(b_j, 0.3531714293, 1e-9, "B_J two arms");
    assert!(confident);

    // An unpulled arm: not confident whatever the means.
    assert_eq!(
        ugapec_check(&[50, 0], &[10.0, 0.0], 1.0, 0.1, 100.0),
        (f64::INFINITY, false)
    );
}

// ------------------------------------------------------------------- rollout allocation

#[test]
fn beta_cdf_matches_scipy() {
    // (α, β, x, F) from REFERENCE.md. (6, 1): F = x⁶, so 0.1⁶ = 1e-6, 0.5⁶ = 0.015625,
    // 0.9⁶ = 0.531441. (4, 4): F = Σ_{j=4..7} C(7,j) x^j (1−x)^{7−j}, e.g. at 0.1:
    // 35·1e-4·0.729 + 21·1e-5·0.81 + 7·1e-6·0.9 + 1e-7 = 0.002728.
    let table = [
        (6.0, 1.0, [1e-6, 0.015625, 0.531441]),
        (4.0, 4.0, [0.002728, 0.5, 0.997272]),
        (0.75, 0.75, [0.1414940964, 0.5, 0.8585059036]),
    ];
    for (a, b, want) in table {
        for (x, f) in [0.1, 0.5, 0.9].into_iter().zip(want) {
            assert_close(
                beta_cdf(a, b, x),
                f,
                1e-8,
                &format!("Beta({a}, {b}) at {x}"),
            );
        }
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

// ------------------------------------------------------------------- Successive Rejects

/// Per-arm pull counts and running means, as the tree keeps them for the root's children.
struct Arms {
    pulls: Vec<u32>,
    sums: Vec<f64>,
}

impl Arms {
    fn new(k: usize) -> Self {
        Self {
            pulls: vec![0; k],
            sums: vec![0.0; k],
        }
    }

    fn means(&self) -> Vec<f64> {
        self.pulls
            .iter()
            .zip(&self.sums)
            .map(|(&n, &s)| if n == 0 { 0.0 } else { s / f64::from(n) })
            .collect()
    }

    fn push(&mut self, k: usize, reward: f64) {
        self.pulls[k] += 1;
        self.sums[k] += reward;
    }
}

#[test]
fn sr_phase_lengths_by_hand() {
    // logbar(5) = 1/2 + 1/2 + 1/3 + 1/4 + 1/5 = 107/60 = 1.78333…; n − K = 145.
    // n_1 = ⌈145 / (1.78333·5)⌉ = ⌈145 / 8.91667⌉ = ⌈16.262⌉ = 17
    // n_2 = ⌈145 / (1.78333·4)⌉ = ⌈145 / 7.13333⌉ = ⌈20.327⌉ = 21
    // n_3 = ⌈145 / (1.78333·3)⌉ = ⌈145 / 5.35⌉    = ⌈27.103⌉ = 28
    // n_4 = ⌈145 / (1.78333·2)⌉ = ⌈145 / 3.56667⌉ = ⌈40.654⌉ = 41
    assert_eq!(phase_lengths(5, 150), vec![17, 21, 28, 41]);
    // Schedule cost n_1 + n_2 + n_3 + n_4 + n_4 = 17 + 21 + 28 + 41 + 41 = 148 ≤ 150.
    // logbar(3) = 1/2 + 1/2 + 1/3 = 4/3; n = 30: ⌈27/4⌉ = 7, ⌈27/(8/3)⌉ = ⌈10.125⌉ = 11.
    assert_eq!(phase_lengths(3, 30), vec![7, 11]);
    // No spare pulls: zero-length phases.
    assert_eq!(phase_lengths(5, 5), vec![0, 0, 0, 0]);
}

#[test]
fn sr_full_run_rejects_worst_first_and_keeps_best() {
    // Deterministic arms with means [0.5, 0.1, 0.9, 0.3, 0.7], each reward jittered by
    // ±0.05 (alternating), so running means stay within 0.05 of the truth and the order
    // (gaps 0.2) never changes: rejection order must be 1, 3, 0, 4; survivor 2.
    let truth = [0.5, 0.1, 0.9, 0.3, 0.7];
    let n = 150;
    let mut sr = SuccessiveRejects::new(5, n);
    let mut arms = Arms::new(5);
    let mut last_rejection_after = None;
    for pulled in 0..n {
        let k = sr.select(&arms.pulls, &arms.means());
        if sr.rejected().len() == 4 && last_rejection_after.is_none() {
            last_rejection_after = Some(pulled);
        }
        let jitter = if arms.pulls[k].is_multiple_of(2) {
            0.05
        } else {
            -0.05
        };
        arms.push(k, truth[k] + jitter);
    }
    assert_eq!(sr.rejected(), &[1, 3, 0, 4]);
    assert_eq!(sr.recommend(&arms.means()), 2);
    // Each rejected arm stopped at its phase's length; the survivor got n_4 = 41 plus the
    // 150 − 148 = 2 pulls left after the schedule.
    assert_eq!(arms.pulls, vec![28, 17, 43, 21, 41]);
    // The schedule's pulls (all phases, up to the last rejection) are 148 ≤ n.
    assert_eq!(last_rejection_after, Some(148));
    // A budget that outlasts the schedule keeps pulling the survivor.
    assert_eq!(sr.select(&arms.pulls, &arms.means()), 2);
}

#[test]
fn sr_ties_reject_the_highest_index() {
    // K = 3, n = 30: phases [7, 11] (see sr_phase_lengths_by_hand), equal constant rewards:
    // every rejection is a tie, so arm 2 goes first, then arm 1.
    let mut sr = SuccessiveRejects::new(3, 30);
    let mut arms = Arms::new(3);
    for _ in 0..30 {
        let k = sr.select(&arms.pulls, &arms.means());
        arms.push(k, 1.0);
    }
    assert_eq!(sr.rejected(), &[2, 1]);
    // 7 + 11 + 11 = 29 schedule pulls, one extra to the survivor.
    assert_eq!(arms.pulls, vec![12, 11, 7]);
}

#[test]
fn sr_small_budget_pulls_each_once_then_the_best() {
    // n = K + 2 = 7: each arm once (in order), then the best by mean twice.
    let truth = [0.3, 0.8, 0.1, 0.5, 0.2];
    let mut sr = SuccessiveRejects::new(5, 7);
    let mut arms = Arms::new(5);
    let mut order = Vec::new();
    for _ in 0..7 {
        let k = sr.select(&arms.pulls, &arms.means());
        order.push(k);
        arms.push(k, truth[k]);
    }
    assert_eq!(order, vec![0, 1, 2, 3, 4, 1, 1]);
    assert!(sr.rejected().is_empty());
    assert_eq!(sr.recommend(&arms.means()), 1);
}

// ------------------------------------------------------------------------------ UGapEb

#[test]
fn ugapeb_exploration_a_by_hand() {
    // n = 150, K = 5, b = 4, ε = 0.5: H_ε = 5·16/0.25 = 320, a = 145/(4·320) = 0.11328125.
    assert_close(exploration_a(150, 5, 4.0, 0.5), 0.11328125, 1e-15, "a");
    assert_eq!(exploration_a(5, 5, 4.0, 0.5), 0.0);
    assert_eq!(exploration_a(3, 5, 4.0, 0.5), 0.0);
}

#[test]
fn ugapeb_select_one_round_by_hand() {
    let mut g = UGapEb::new();
    // Unpulled arms first; no full round yet, so no recommendation.
    assert_eq!(g.select(&[3, 0, 0], &[1.0, 0.0, 0.0], 1.0, 0.4), 1);
    assert_eq!(g.recommend(), None);

    // pulls [10, 10, 40], means [0.0, 0.5, 0.6], b = 1, a = 0.4:
    // β = [√0.04, √0.04, √0.01] = [0.2, 0.2, 0.1]; U = [0.2, 0.7, 0.7]; L = [−0.2, 0.3, 0.5];
    // B₀ = 0.7 + 0.2 = 0.9, B₁ = 0.7 − 0.3 = 0.4, B₂ = 0.7 − 0.5 = 0.2 → J = 2;
    // u = argmax_{j≠2} U = 1; β₁ = 0.2 > β₂ = 0.1 → pull u = 1.
    assert_eq!(g.select(&[10, 10, 40], &[0.0, 0.5, 0.6], 1.0, 0.4), 1);
    assert_eq!(g.recommend(), Some(2));

    // pulls [10, 40], means [0.6, 0.0]: β = [0.2, 0.1]; U = [0.8, 0.1]; L = [0.4, −0.1];
    // B₀ = 0.1 − 0.4 = −0.3, B₁ = 0.8 + 0.1 = 0.9 → J = 0, u = 1; β₀ > β₁ → pull J = 0.
    // B_J = −0.3 < 0.2: the recommendation moves to this round's J = 0.
    assert_eq!(g.select(&[10, 40], &[0.6, 0.0], 1.0, 0.4), 0);
    assert_eq!(g.recommend(), Some(0));

    // A later round with a larger B_J (J = 2, B = 0.2 as above) leaves it at 0.
    g.select(&[10, 10, 40], &[0.0, 0.5, 0.6], 1.0, 0.4);
    assert_eq!(g.recommend(), Some(0));
}

#[test]
fn ugapeb_identifies_the_best_gaussian_arm() {
    // Means [0, 0.2, 1.0, 0.1, 0.3], sd 0.5, n = 150. b = 4: rewards fall in about
    // [−1.5, 2.5] (mean ± 3 sd). ε = 0.5, below the best gap 0.7, so a = 0.11328125
    // (β_k ≈ 1.35/√T_k: wide at first, ≈ 0.25 at 30 pulls).
    let truth = [0.0, 0.2, 1.0, 0.1, 0.3];
    let (n, b, eps) = (150, 4.0, 0.5);
    let a = exploration_a(n, truth.len(), b, eps);
    let mut by_mean = 0;
    let mut by_recommend = 0;
    for seed in 0..100 {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut g = UGapEb::new();
        let mut arms = Arms::new(truth.len());
        for _ in 0..n {
            let k = g.select(&arms.pulls, &arms.means(), b, a);
            let reward = Normal::new(truth[k], 0.5).unwrap().sample(&mut rng);
            arms.push(k, reward);
        }
        assert_eq!(arms.pulls.iter().sum::<u32>(), n);
        let means = arms.means();
        let argmax = (0..truth.len())
            .max_by(|&i, &j| means[i].total_cmp(&means[j]))
            .unwrap();
        by_mean += usize::from(argmax == 2);
        by_recommend += usize::from(g.recommend() == Some(2));
    }
    assert!(by_mean >= 95, "argmax of means right in {by_mean}/100");
    assert!(by_recommend >= 95, "recommend right in {by_recommend}/100");
}

#[test]
fn ugapeb_equal_arms_are_pulled_evenly() {
    // All arms return 0.5 exactly (sd 0; sums of 0.5 are exact, so equal pull counts give
    // bitwise-equal means). Claim: max − min pulls ≤ 1 at every step. Induction: after the
    // K initial pulls all counts are equal. If all are equal, everything ties, J = 0 and
    // u = 1 with equal β → pull J. Otherwise the counts are T (β_lo) and T + 1 (β_hi < β_lo):
    // a most-pulled arm has B = β_hi + β_lo, a least-pulled arm has B = β_lo + max of the
    // others ≥ β_lo + β_hi, with equality only when it is the only least-pulled arm. So J
    // is a most-pulled arm — then u is a least-pulled arm with β_u > β_J and u is pulled —
    // or J is the only least-pulled arm, whose β beats u's, and J is pulled. Either way a
    // least-pulled arm is pulled. Lowest indices win ties, so this is round robin
    // 0, 1, 2, 3, 4, 0, …: n = 152 ends at [31, 31, 30, 30, 30].
    let n = 152;
    let a = exploration_a(n, 5, 1.0, 0.5);
    let mut g = UGapEb::new();
    let mut arms = Arms::new(5);
    for i in 0..n {
        let k = g.select(&arms.pulls, &arms.means(), 1.0, a);
        assert_eq!(k, i as usize % 5, "round robin at pull {i}");
        arms.push(k, 0.5);
        let spread = arms.pulls.iter().max().unwrap() - arms.pulls.iter().min().unwrap();
        assert!(spread <= 1, "pulls {:?}", arms.pulls);
    }
    assert_eq!(arms.pulls, vec![31, 31, 30, 30, 30]);
}
