//! Adaptive rollout allocation: a planning call simulates until a stopping rule says the
//! root's choice is settled or the call's cap is reached, and the episode's remaining budget
//! is re-spread over the remaining steps at every call (the paper's future work: the
//! rollout curve determined online instead of by an offline grid search).
//!
//! # The budget rule
//!
//! With R = `total_simulations`, T = `steps`, K = actions, `used` = simulations spent by the
//! earlier calls and m = actions the episode still has to execute (T − 1 at the first call;
//! at most m calls are left, this one included, because every call executes at least one
//! action):
//!
//! * floor f = K + 2 (as for the other allocations): no stopping rule is checked before a
//!   call has run f simulations, so every call runs at least f;
//! * guarantee g = max(f, ⌊ρ · R / (T − 1)⌋), ρ = `min_share`: what every later call is
//!   kept able to take, so the last steps are never starved;
//! * left = R − used; share = left / m (the even split of what is left);
//! * cap = min(max(g, ⌊c · share⌋), left − g · (m − 1)), c = `cap_factor`.
//!
//! A call runs between f and cap simulations. The cap keeps g for each of the m − 1 calls
//! that may follow, so by induction left ≥ g · m at every call, cap ≥ g ≥ f, and the
//! episode spends at most R (the config refuses R < (T − 1) · (K + 2), where even the
//! floors would not fit). Simulations a call does not need stay in `left` and raise the
//! share of every later call: budget saved while the root's choice is easy is spent where
//! it is hard.
//!
//! # The stopping rules
//!
//! Checked on the root's arms at f simulations and then every `check_every` simulations
//! (a wave-based search — `planner.simulations_per_wave` W > 1, the GPU's lockstep — checks
//! between waves, the first time at least `check_every` simulations have been backed up
//! since the last check, so a call may overshoot a check point by up to W − 1). b is the
//! search's exploration constant (the episode's observed return range by default), which
//! puts the thresholds in units of the return scale, so one default suits environments
//! whose rewards differ by orders of magnitude.
//!
//! * [`StopRule::UGapEc`]: UGapEc's fixed-confidence stopping rule at the root — stop once
//!   B_J < ε·b at confidence δ ([`ugapec_check`]).
//! * [`StopRule::TTest`]: the two-sided Welch t-test between the two best root arms by
//!   mean — stop once p < `p`. (Checking repeatedly makes the real error rate larger than
//!   `p`: the rule is a heuristic, as the paper's t-test commitment is.)
//! * [`StopRule::Voi`]: value of information — keep simulating while the expected
//!   opportunity cost of executing the current best arm, Σ_{j≠best} σ_j Ψ(d_j / σ_j) with
//!   d_j the gap of arm j's mean to the best, σ_j = √(se_best² + se_j²) from the arms'
//!   standard errors and Ψ(z) = φ(z) − z (1 − Φ(z)) (the normal expected loss; Chick &
//!   Inoue's Bonferroni bound on the expected loss of selecting the best mean), exceeds
//!   `threshold`·b.
//!
//! The t-test and VOI need a variance for each arm they use: an arm with fewer than two
//! visits keeps the call going. Zero standard errors (identical returns, e.g. a last step
//! whose simulations are deterministic) mean more simulations cannot change anything, so
//! they stop.

use statrs::distribution::{Continuous, ContinuousCDF, Normal};

use super::commit_stats::{ugapec_check, welch_ttest};
use super::tree::ReturnStats;

/// Default `check_every`: see the README's "Adaptive rollout allocation" for why.
pub const DEFAULT_CHECK_EVERY: u32 = 10;
/// Default `cap_factor` c.
pub const DEFAULT_CAP_FACTOR: f64 = 3.0;
/// Default `min_share` ρ.
pub const DEFAULT_MIN_SHARE: f64 = 0.5;
/// Default `p` of the t-test rule.
pub const DEFAULT_P: f64 = 0.05;
/// Default `epsilon` of the UGapEc rule (in units of b).
pub const DEFAULT_EPSILON: f64 = 0.1;
/// Default `delta` of the UGapEc rule.
pub const DEFAULT_DELTA: f64 = 0.05;
/// Default `threshold` of the VOI rule (in units of b).
pub const DEFAULT_THRESHOLD: f64 = 0.01;

/// Which rule ends a planning call early.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopRule {
    /// UGapEc's bound at the root: stop once B_J < `epsilon`·b with confidence 1 − `delta`.
    UGapEc { epsilon: f64, delta: f64 },
    /// Welch t-test between the two best root arms: stop once p < `p`.
    TTest { p: f64 },
    /// Value of information: stop once the expected opportunity cost ≤ `threshold`·b.
    Voi { threshold: f64 },
}

/// The adaptive allocation's parameters (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveAllocation {
    pub rule: StopRule,
    /// Simulations between two checks of the rule.
    pub check_every: u32,
    /// c: a call may take up to c times the even split of what is left.
    pub cap_factor: f64,
    /// ρ: every call is kept able to take ρ · R / (T − 1) simulations.
    pub min_share: f64,
}

/// What one planning call may spend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CallBudget {
    /// Simulations before the first check (K + 2).
    pub floor: u32,
    /// At most this many.
    pub cap: u32,
}

impl AdaptiveAllocation {
    /// The guarantee g = max(K + 2, ⌊ρ · R / (T − 1)⌋) of an episode of `steps` steps
    /// (T ≥ 2) and `total` simulations (R).
    pub fn guarantee(&self, steps: u32, total: u32, num_actions: usize) -> u32 {
        let floor = floor(num_actions);
        let share = self.min_share * f64::from(total) / f64::from(steps.saturating_sub(1).max(1));
        // `as` saturates; the floor keeps it ≥ K + 2.
        (share.floor() as u32).max(floor)
    }

    /// The budget of the call made with `remaining_actions` (m) actions still to execute,
    /// `used` simulations spent so far, in an episode of `steps` steps and `total`
    /// simulations; see the module docs. Where even the floors do not fit (R < m · g — the
    /// config refuses such episodes) the cap falls back to the floor.
    pub fn call_budget(
        &self,
        remaining_actions: u32,
        steps: u32,
        total: u32,
        used: u64,
        num_actions: usize,
    ) -> CallBudget {
        let f = floor(num_actions);
        let g = u64::from(self.guarantee(steps, total, num_actions));
        let m = u64::from(remaining_actions.max(1));
        let left = u64::from(total).saturating_sub(used);
        let share = left as f64 / m as f64;
        let wanted = ((self.cap_factor * share).floor() as u64).max(g);
        let room = left.saturating_sub(g * (m - 1));
        let cap = wanted.min(room).max(u64::from(f));
        CallBudget {
            floor: f,
            cap: u32::try_from(cap).unwrap_or(u32::MAX),
        }
    }
}

/// K + 2: every root arm once, plus two more, before any rule is checked.
fn floor(num_actions: usize) -> u32 {
    u32::try_from(num_actions + 2).unwrap_or(u32::MAX)
}

/// When a call checks its rule: at the floor, then every `check_every` simulations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CallStop {
    rule: StopRule,
    check_every: u32,
    next_check: u32,
}

impl CallStop {
    pub fn new(adaptive: &AdaptiveAllocation, budget: CallBudget) -> Self {
        Self {
            rule: adaptive.rule,
            check_every: adaptive.check_every.max(1),
            next_check: budget.floor,
        }
    }

    /// Whether `done` simulations reach the next check point (cheap: the episode gathers
    /// the root's statistics for [`Self::should_stop`] only then).
    pub fn is_due(&self, done: u32) -> bool {
        done >= self.next_check
    }

    /// Whether the call should stop after `done` simulations backed up, given the root
    /// arms' statistics and the exploration constant b. Checks the rule only at the check
    /// points (the first `done` ≥ each of floor, floor + check_every, ...).
    pub fn should_stop(&mut self, done: u32, arms: &[ReturnStats], b: f64) -> bool {
        if done < self.next_check {
            return false;
        }
        // Check points count from this check, so a wave that overshoots one does not
        // bunch the next checks together.
        self.next_check = done.saturating_add(self.check_every);
        settled(self.rule, arms, b)
    }
}

/// Whether `rule` says the root's choice is settled on these root arms' statistics.
pub fn settled(rule: StopRule, arms: &[ReturnStats], b: f64) -> bool {
    match rule {
        StopRule::UGapEc { epsilon, delta } => {
            let pulls: Vec<u32> = arms.iter().map(|a| a.visits).collect();
            let means: Vec<f64> = arms.iter().map(|a| a.mean).collect();
            ugapec_check(&pulls, &means, b, delta, epsilon * b).1
        }
        StopRule::TTest { p } => match two_best(arms) {
            Some((best, second)) => {
                let (x, y) = (&arms[best], &arms[second]);
                if x.visits < 2 || y.visits < 2 {
                    return false;
                }
                let (vx, vy) = (x.sample_var(), y.sample_var());
                if vx == 0.0 && vy == 0.0 {
                    return true;
                }
                let pv = welch_ttest(x.mean, vx, x.visits, y.mean, vy, y.visits).p;
                pv < p // false for NaN
            }
            None => true, // a single arm: nothing to choose
        },
        StopRule::Voi { threshold } => match expected_opportunity_cost(arms) {
            Some(eoc) => eoc <= threshold * b,
            None => false,
        },
    }
}

/// The two arms with the highest means (lowest index on ties); `None` below two arms.
fn two_best(arms: &[ReturnStats]) -> Option<(usize, usize)> {
    let mut order: Vec<usize> = (0..arms.len()).collect();
    // Stable sort by descending mean keeps the lowest index first on ties.
    order.sort_by(|&i, &j| arms[j].mean.total_cmp(&arms[i].mean));
    (order.len() >= 2).then(|| (order[0], order[1]))
}

/// Σ_{j≠best} σ_j Ψ(d_j/σ_j) over the root arms (see the module docs); `None` while an
/// arm has fewer than two visits.
pub fn expected_opportunity_cost(arms: &[ReturnStats]) -> Option<f64> {
    if arms.iter().any(|a| a.visits < 2) {
        return None;
    }
    let (best, _) = two_best(arms)?;
    let se2 = |a: &ReturnStats| a.sample_var() / f64::from(a.visits);
    let normal = Normal::new(0.0, 1.0).expect("the standard normal");
    let mut eoc = 0.0;
    for (j, a) in arms.iter().enumerate() {
        if j == best {
            continue;
        }
        let d = arms[best].mean - a.mean;
        let sigma = (se2(&arms[best]) + se2(a)).sqrt();
        if sigma == 0.0 {
            continue; // known exactly: no loss to expect
        }
        let z = d / sigma;
        eoc += sigma * (normal.pdf(z) - z * normal.sf(z));
    }
    Some(eoc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Statistics of an arm with `n` returns of mean `mean` and sample variance `var`
    /// (m2 = var · (n − 1), as Welford's update leaves it).
    fn arm(n: u32, mean: f64, var: f64) -> ReturnStats {
        ReturnStats {
            visits: n,
            mean,
            m2: var * f64::from(n - 1),
        }
    }

    fn adaptive(rule: StopRule) -> AdaptiveAllocation {
        AdaptiveAllocation {
            rule,
            check_every: 10,
            cap_factor: 3.0,
            min_share: 0.5,
        }
    }

    #[test]
    fn budget_rule_matches_its_formula() {
        let a = adaptive(StopRule::TTest { p: 0.05 });
        // R = 30000, T = 200, K = 5: g = max(7, ⌊0.5 · 30000 / 199⌋) = 75.
        assert_eq!(a.guarantee(200, 30_000, 5), 75);
        // First call: left 30000, m 199, share 150.75..., c·share = 452.26 → 452;
        // room = 30000 − 75 · 198 = 15150.
        assert_eq!(
            a.call_budget(199, 200, 30_000, 0, 5),
            CallBudget { floor: 7, cap: 452 }
        );
        // Last call: all that is left (c·share = 3·left > left, no later call to keep).
        assert_eq!(a.call_budget(1, 200, 30_000, 29_000, 5).cap, 1000);
        // Two calls left with 200 left: share 100, 3·100 = 300, room = 200 − 75 = 125.
        assert_eq!(a.call_budget(2, 200, 30_000, 29_800, 5).cap, 125);
        // Spent past the budget (impossible under the rule): the floor.
        assert_eq!(a.call_budget(5, 200, 30_000, 31_000, 5).cap, 7);
    }

    /// The property: over random episodes (random R, T, K, c, ρ, calls that stop
    /// anywhere between the floor and the cap and commit to a random number of steps) the
    /// episode spends ≤ R, every call may take ≥ g ≥ floor and takes ≥ floor, and the last
    /// call is not starved (its cap ≥ g).
    #[test]
    fn budget_rule_never_overspends_or_starves() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(15);
        for _ in 0..3000 {
            let k: usize = rng.gen_range(1..10);
            let steps: u32 = rng.gen_range(2..300);
            let min_total = (steps - 1) * (k as u32 + 2);
            let total: u32 = rng.gen_range(min_total..min_total * 20 + 1);
            let a = AdaptiveAllocation {
                rule: StopRule::Voi { threshold: 0.01 },
                check_every: 10,
                cap_factor: rng.gen_range(1.0..6.0),
                min_share: rng.gen_range(0.0..=1.0),
            };
            let g = a.guarantee(steps, total, k);
            let mut used = 0u64;
            let mut remaining = steps - 1;
            let mut last_cap = None;
            while remaining > 0 {
                let b = a.call_budget(remaining, steps, total, used, k);
                assert_eq!(b.floor, k as u32 + 2);
                assert!(b.cap >= g, "cap {} below the guarantee {g}", b.cap);
                assert!(g >= b.floor);
                // Calls that run to the cap are the worst case for the later ones.
                let spent = if rng.gen_bool(0.5) {
                    b.cap
                } else {
                    rng.gen_range(b.floor..=b.cap)
                };
                used += u64::from(spent);
                assert!(used <= u64::from(total), "spent {used} > R = {total}");
                let committed = rng.gen_range(1..=remaining.min(4));
                remaining -= committed;
                last_cap = Some(b.cap);
            }
            assert!(last_cap.expect("at least one call") >= g);
        }
    }

    #[test]
    fn checks_at_the_floor_then_every_check_every() {
        let a = adaptive(StopRule::Voi {
            threshold: f64::INFINITY,
        });
        let mut stop = CallStop::new(&a, CallBudget { floor: 7, cap: 100 });
        let arms = [arm(4, 1.0, 0.1), arm(4, 0.0, 0.1)];
        // Settled from the start (infinite threshold), but only checked at 7, 17, 27.
        let stops: Vec<u32> = (0..30)
            .filter(|&d| stop.should_stop(d, &arms, 1.0))
            .collect();
        assert_eq!(stops, vec![7, 17, 27]);
        // A wave-based search overshoots: checks count from where they happened.
        let mut stop = CallStop::new(&a, CallBudget { floor: 7, cap: 100 });
        let stops: Vec<u32> = [4, 8, 12, 16, 20, 24, 28]
            .into_iter()
            .filter(|&d| stop.should_stop(d, &arms, 1.0))
            .collect();
        assert_eq!(stops, vec![8, 20]);
    }

    #[test]
    fn ttest_stops_exactly_below_p() {
        // Two best arms: means 1.0 and 0.8, variance 0.25, n each. Welch's t with equal n
        // and variances: t = 0.2 / √(2 · 0.25 / n), df = 2 (n − 1). Independently, with
        // statrs' Student t: find the n where p crosses 0.05.
        let t_dist = |df: f64| statrs::distribution::StudentsT::new(0.0, 1.0, df).unwrap();
        let p_of = |n: u32| {
            let t = 0.2 / (2.0 * 0.25 / f64::from(n)).sqrt();
            2.0 * t_dist(2.0 * f64::from(n - 1)).sf(t)
        };
        let first_n = (2..1000).find(|&n| p_of(n) < 0.05).unwrap();
        // 1.96·√(0.5/n) < 0.2 ⇒ n > 48 for the normal; the t needs a little more.
        assert!((49..=52).contains(&first_n), "{first_n}");
        let rule = StopRule::TTest { p: 0.05 };
        for n in [first_n - 1, first_n] {
            let arms = [arm(n, 0.8, 0.25), arm(n, 1.0, 0.25), arm(n, 0.1, 0.25)];
            assert_eq!(settled(rule, &arms, 1.0), n == first_n, "n = {n}");
        }
        // An arm with one visit has no variance: keep going.
        let arms = [arm(1, 0.8, 0.0), arm(100, 1.0, 0.25)];
        assert!(!settled(rule, &arms, 1.0));
        // Identical returns on both: nothing to learn.
        assert!(settled(rule, &[arm(5, 0.8, 0.0), arm(5, 1.0, 0.0)], 1.0));
    }

    #[test]
    fn ugapec_stops_exactly_below_epsilon_b() {
        // Two arms, n pulls each, means 1 and 0: β = b √(½ ln(4 · 2 · (2n)³ / δ) / n),
        // B_J = (0 + β) − (1 − β) = 2β − 1, so the rule stops once 2β − 1 < ε b.
        let (b, delta, eps) = (2.0, 0.05, 0.1);
        let beta = |n: u32| {
            let t = f64::from(2 * n);
            b * (0.5 * libm::log(8.0 * t.powi(3) / delta) / f64::from(n)).sqrt()
        };
        let first_n = (1..100_000)
            .find(|&n| 2.0 * beta(n) - 1.0 < eps * b)
            .unwrap();
        let rule = StopRule::UGapEc {
            epsilon: eps,
            delta,
        };
        for n in [first_n - 1, first_n] {
            let arms = [arm(n, 1.0, 0.3), arm(n, 0.0, 0.3)];
            assert_eq!(settled(rule, &arms, b), n == first_n, "n = {n}");
        }
        // An unpulled arm: never.
        let arms = [ReturnStats::default(), arm(10_000, 0.0, 0.3)];
        assert!(!settled(rule, &arms, b));
    }

    #[test]
    fn voi_is_the_normal_expected_loss_and_stops_at_its_threshold() {
        // Two arms, gap d = 0.1, standard error of the difference σ = √(2 · 0.04 / n).
        // Ψ(z) = φ(z) − z (1 − Φ(z)) computed here from erfc, independently of statrs'
        // Normal: Φ̄(z) = ½ erfc(z/√2).
        let psi = |z: f64| {
            let phi = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
            phi - z * 0.5 * statrs::function::erf::erfc(z / std::f64::consts::SQRT_2)
        };
        let eoc = |n: u32| {
            let sigma = (2.0 * 0.04 / f64::from(n)).sqrt();
            sigma * psi(0.1 / sigma)
        };
        let got = expected_opportunity_cost(&[arm(20, 0.5, 0.04), arm(20, 0.6, 0.04)]).unwrap();
        assert!((got - eoc(20)).abs() < 1e-12, "{got} vs {}", eoc(20));
        // Stops at the first n with EOC ≤ threshold · b.
        let (threshold, b) = (1e-4, 0.5);
        let first_n = (2..100_000).find(|&n| eoc(n) <= threshold * b).unwrap();
        assert!(first_n > 2);
        let rule = StopRule::Voi { threshold };
        for n in [first_n - 1, first_n] {
            let arms = [arm(n, 0.5, 0.04), arm(n, 0.6, 0.04)];
            assert_eq!(settled(rule, &arms, b), n == first_n, "n = {n}");
        }
        // The losses of several arms add up (the Bonferroni bound).
        let three = [arm(20, 0.5, 0.04), arm(20, 0.6, 0.04), arm(20, 0.5, 0.04)];
        let e3 = expected_opportunity_cost(&three).unwrap();
        assert!((e3 - 2.0 * eoc(20)).abs() < 1e-12);
        // Fewer than two visits on any arm: no estimate, keep going.
        assert_eq!(
            expected_opportunity_cost(&[arm(1, 0.5, 0.0), arm(20, 0.6, 0.04)]),
            None
        );
        assert!(!settled(rule, &[arm(1, 0.5, 0.0), arm(20, 0.6, 0.04)], b));
    }
}
