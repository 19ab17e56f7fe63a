//! Every size limit the engine enforces on user input, in one place (the README's
//! "Reliability" section lists them).
//!
//! Sizes computed from user input (cells, bytes, seeds, threads, jobs, budgets) are
//! checked here before anything is allocated or run, so a hostile or careless input is a
//! clear error naming the key and the limit — never an overflow, a panic or an abort.
//! Where a limit only bounds cost (not memory or an index type), a config key raises it.

/// Cells of one field grid (the planner's cell ids and the GPU's tables are 32-bit, and a
/// 2^24-cell grid is already 128 MiB of ground truth).
pub const MAX_FIELD_CELLS: u64 = 1 << 24;

/// Seeds of one `run --seeds A..B` (each one writes a directory).
pub const MAX_SEEDS: u64 = 100_000;

/// `--threads` (a rayon pool of more threads than this only costs stacks).
pub const MAX_THREADS: usize = 1024;

/// Jobs (combinations × seeds) of one sweep or grid search: the job list is built in
/// memory before anything runs.
pub const MAX_SWEEP_JOBS: u64 = 1_000_000;

/// The largest `planner.rollouts_per_leaf` (K) and `planner.simulations_per_wave` (W)
/// accepted: a lockstep wave holds episodes × W × K rollouts, and beyond these the tree
/// sees too few waves per call to be a search at all.
pub const MAX_ROLLOUTS_PER_LEAF: u32 = 1024;
pub const MAX_SIMULATIONS_PER_WAVE: u32 = 1024;

/// Default bound on an episode's budget, `episode.steps × episode.total_simulations`
/// (every rollout of every step is a GP rollout; the paper's 200 × 30,000 = 6·10^6 runs
/// in about half a second). Raised by `limits.max_episode_budget`.
pub const MAX_EPISODE_BUDGET: u64 = 100_000_000_000;

/// Default bound on a field's ground-truth cost: cells × samples² for GP interpolation
/// (a triangular solve per cell), cells × samples for kNN. About 10^11 is minutes on
/// one core. Raised by `limits.max_truth_cost`.
pub const MAX_TRUTH_COST: f64 = 2e11;

/// The config's `[limits]` table: cost limits raised above their defaults (absent keys
/// keep the defaults; the table is left out of a config's TOML when empty, so configs
/// without it keep their fingerprints).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Bound on `episode.steps × episode.total_simulations` (default [`MAX_EPISODE_BUDGET`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_budget: Option<u64>,
    /// Bound on a field's ground-truth cost (default [`MAX_TRUTH_COST`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_truth_cost: Option<f64>,
}

impl LimitsConfig {
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    pub fn episode_budget(&self) -> u64 {
        self.max_episode_budget.unwrap_or(MAX_EPISODE_BUDGET)
    }

    pub fn truth_cost(&self) -> f64 {
        self.max_truth_cost.unwrap_or(MAX_TRUTH_COST)
    }

    /// The raised limits must themselves be sane.
    pub fn validate(&self) -> Result<(), LimitError> {
        if let Some(c) = self.max_truth_cost {
            if !(c.is_finite() && c > 0.0) {
                return Err(LimitError::new(
                    "limits.max_truth_cost",
                    format!("must be finite and > 0, got {c}"),
                ));
            }
        }
        if self.max_episode_budget == Some(0) {
            return Err(LimitError::new(
                "limits.max_episode_budget",
                "must be > 0, got 0",
            ));
        }
        Ok(())
    }
}

/// Deserialises an optional fixed-size array, refusing a list of any other length
/// (serde's own arrays read the first N values and ignore the rest).
pub fn exact_array<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    use serde::de::Error;
    let v: Option<Vec<T>> = serde::Deserialize::deserialize(d)?;
    match v {
        None => Ok(None),
        Some(v) => {
            let n = v.len();
            v.try_into()
                .map(Some)
                .map_err(|_| D::Error::invalid_length(n, &format!("exactly {N} values").as_str()))
        }
    }
}

/// A limit that a size from user input exceeds (or an overflow while computing one).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("{key}: {message}")]
pub struct LimitError {
    /// The key, flag or file field the size came from.
    pub key: String,
    pub message: String,
}

impl LimitError {
    pub fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// `value` must be at most `limit`; `what` says what is counted and, where one exists,
/// how to raise the limit.
pub fn at_most(key: &str, value: u64, limit: u64, what: &str) -> Result<u64, LimitError> {
    if value > limit {
        Err(LimitError::new(
            key,
            format!("{value} {what} exceeds the limit of {limit}"),
        ))
    } else {
        Ok(value)
    }
}

/// The product of `factors`, or an error naming `key` if it overflows u64 or exceeds
/// `limit`.
pub fn product_at_most(
    key: &str,
    factors: &[u64],
    limit: u64,
    what: &str,
) -> Result<u64, LimitError> {
    let p = factors
        .iter()
        .try_fold(1u64, |a, &f| a.checked_mul(f))
        .ok_or_else(|| {
            LimitError::new(
                key,
                format!("{factors:?} {what}: the product overflows (limit {limit})"),
            )
        })?;
    at_most(key, p, limit, what)
}

/// Cells along one axis of `extent` metres at `cell` metres apart (floor(extent / cell) +
/// 1), computed in f64 and refused past [`MAX_FIELD_CELLS`] before any integer cast, so a
/// tiny cell or a far-away sample cannot wrap the count.
pub fn cells_along(key: &str, extent: f64, cell: f64) -> Result<u32, LimitError> {
    let n = (extent / cell).floor() + 1.0;
    if !n.is_finite() || n > MAX_FIELD_CELLS as f64 {
        return Err(LimitError::new(
            key,
            format!(
                "a {extent} m extent at {cell} m per cell gives more than {MAX_FIELD_CELLS} cells (the grid's limit); use a larger cell size"
            ),
        ));
    }
    Ok(n as u32)
}

/// The threads a `--threads` value may ask for.
pub fn threads(value: usize) -> Result<usize, LimitError> {
    if value > MAX_THREADS {
        return Err(LimitError::new(
            "--threads",
            format!("{value} exceeds the limit of {MAX_THREADS} (0 = all cores)"),
        ));
    }
    Ok(value)
}

/// The seeds `a..b` (b excluded), at most [`MAX_SEEDS`] of them.
pub fn seed_range(flag: &str, a: u64, b: u64) -> Result<std::ops::Range<u64>, LimitError> {
    if b <= a {
        return Err(LimitError::new(
            flag,
            format!("{a}..{b}: the range is empty (the end is excluded)"),
        ));
    }
    at_most(flag, b - a, MAX_SEEDS, "seeds")?;
    Ok(a..b)
}

/// `steps × total_simulations` against `limit` (the default [`MAX_EPISODE_BUDGET`] or the
/// config's `limits.max_episode_budget`).
pub fn episode_budget(steps: u32, total_simulations: u32, limit: u64) -> Result<u64, LimitError> {
    let budget = steps as u64 * total_simulations as u64;
    if budget > limit {
        return Err(LimitError::new(
            "episode.total_simulations",
            format!(
                "steps × total_simulations = {steps} × {total_simulations} = {budget} exceeds the budget limit of {limit}; set limits.max_episode_budget to raise it"
            ),
        ));
    }
    Ok(budget)
}

/// A field's ground-truth cost (cells × samples² for GP, cells × samples for kNN)
/// against `limit` (the default [`MAX_TRUTH_COST`] or `limits.max_truth_cost`).
pub fn truth_cost(cells: u64, samples: u64, gp: bool, limit: f64) -> Result<f64, LimitError> {
    let n = samples as f64;
    let cost = cells as f64 * if gp { n * n } else { n };
    if cost > limit {
        let formula = if gp {
            "cells × samples²"
        } else {
            "cells × samples"
        };
        return Err(LimitError::new(
            "environment",
            format!(
                "the ground truth's cost {formula} = {cells} × {samples}{} = {cost:.3e} exceeds the limit of {limit:.3e}; use fewer cells (cell_size, cells), kNN interpolation, or set limits.max_truth_cost to raise it",
                if gp { "²" } else { "" }
            ),
        ));
    }
    Ok(cost)
}

/// Largest magnitude of a value observed live (`serve`, `live::planner::Planner`) and of a value
/// in a field's data file (so a field `run` takes can be replayed live). The belief's
/// mean is a weighted sum of the samples (weights at most 10^4 √n, the noise being at
/// least 10^-8 × outputscale) and the planner squares returns in its commitment tests:
/// values up to 10^100 keep means near 10^110 and their squares near 10^220 at worst, far
/// from f64's 1.8·10^308, while no measured quantity comes near the bound.
pub const MAX_OBSERVED_VALUE: f64 = 1e100;

/// Bytes of one `serve` request line (its newline excluded). A request is a few hundred
/// bytes; 1 MiB holds a belief query of tens of thousands of positions. A longer line is
/// answered with an error and skipped without being held in memory.
pub const MAX_SERVE_REQUEST_BYTES: usize = 1 << 20;

/// Longest planning deadline (`planner.time_budget_ms`, serve's `plan.time_budget_ms`), in
/// milliseconds: an hour. A robot's control period is milliseconds to seconds; a longer
/// "deadline" is a typo (seconds given as milliseconds times 1000, say).
pub const MAX_TIME_BUDGET_MS: f64 = 3_600_000.0;

/// A planning deadline in milliseconds: finite, > 0 and at most [`MAX_TIME_BUDGET_MS`].
pub fn time_budget_ms(key: &str, ms: f64) -> Result<f64, LimitError> {
    if ms.is_finite() && ms > 0.0 && ms <= MAX_TIME_BUDGET_MS {
        Ok(ms)
    } else {
        Err(LimitError::new(
            key,
            format!("must be a number of milliseconds in (0, {MAX_TIME_BUDGET_MS}], got {ms}"),
        ))
    }
}

/// Bytes of a `.npy` header (format 2 and 3 declare its length in 32 bits, up to 4 GiB).
/// NumPy writes a few hundred bytes and itself refuses to read more than 10,000 by
/// default; 1 MiB leaves room for any real header and bounds what a hostile one costs.
pub const MAX_NPY_HEADER_BYTES: usize = 1 << 20;

/// Planning calls `gpomcp curves --steps` prints (one CSV line each, ~20 bytes): a
/// million is ~20 MB of output; past it the command is a memory and output hazard (2^32
/// steps once tried to allocate 17 GB). An episode a config accepts by default has fewer
/// (steps ≤ total_simulations and steps × total_simulations ≤ [`MAX_EPISODE_BUDGET`]
/// give steps ≤ 316,227).
pub const MAX_CURVE_STEPS: u32 = 1_000_000;

/// Largest shape α or β of a beta allocation curve. The Beta CDF ([`statrs`]'s regularised
/// incomplete beta: a continued fraction cut at 140 terms, which needs about
/// √max(α, β) of them, times a ln Γ difference that cancels) was measured against
/// SciPy's `betainc` at 1,300 points of (0, 1) over shape pairs of every ratio: its error
/// is at most 2.4e-10 up to 10^4 (a rollout in 4·10^9), 4e-8 at 5·10^4, 1e-2 at 10^6,
/// and from 10^8 on it leaves [0, 1] or returns 0 everywhere (every call then got the
/// floor without a word). The grid search's values are 0.75 to 6.
pub const MAX_BETA_SHAPE: f64 = 1e4;

/// Smallest shape α or β of a beta allocation curve: the CDF's normaliser
/// Γ(α+β)/(Γ(α)Γ(β)) ≈ αβ/(α+β) is subnormal below about 2e-308 (measured error 0.5 at
/// α = β = 1e-308, and a CDF of 1 for 5e-324), while from 1e-300 on the measured error
/// stays below 1.2e-13; the bound leaves those eight decades of margin.
pub const MIN_BETA_SHAPE: f64 = 1e-300;

/// `v` (the flag or key `key`) as a beta curve's shape: finite and within
/// [[`MIN_BETA_SHAPE`], [`MAX_BETA_SHAPE`]], where the CDF is computed to ~1e-10.
pub fn beta_shape(key: &str, v: f64) -> Result<f64, LimitError> {
    if !(MIN_BETA_SHAPE..=MAX_BETA_SHAPE).contains(&v) {
        return Err(LimitError::new(
            key,
            format!(
                "must lie in [{MIN_BETA_SHAPE:e}, {MAX_BETA_SHAPE}] (where the Beta CDF is computed to ~1e-10; past it the allocation silently degrades to the floor), got {v:?}"
            ),
        ));
    }
    Ok(v)
}

/// `gpomcp curves --steps` and `--total`: at most [`MAX_CURVE_STEPS`] steps, and
/// steps × total within [`MAX_EPISODE_BUDGET`] (the bound a config's episode has unless
/// its `[limits]` raise it).
pub fn curve_size(steps: u32, total: u32) -> Result<(), LimitError> {
    at_most("--steps", steps.into(), MAX_CURVE_STEPS.into(), "steps")?;
    let budget = u64::from(steps) * u64::from(total);
    if budget > MAX_EPISODE_BUDGET {
        return Err(LimitError::new(
            "--total",
            format!(
                "steps × total = {steps} × {total} = {budget} exceeds the limit of {MAX_EPISODE_BUDGET} (an episode's budget)"
            ),
        ));
    }
    Ok(())
}

/// Largest magnitude of the GP's prior mean, outputscale and noise variance (and the
/// smallest outputscale). The map metrics square errors about as large as the prior mean
/// (and the posterior's excursions, of the outputscale's order) and sum them over up to
/// [`MAX_FIELD_CELLS`] cells: 1e100² · 2^24 ≈ 1.7e207 leaves a hundred decades below
/// f64::MAX (1.8e308), where `gp.mean = 1e308` made `map_rmse` infinite (written as
/// null). An outputscale of 1e-100 keeps its products with noise (≥ 1e-8 × it) normal.
/// No physical quantity in any unit comes near either end.
pub const MAX_GP_MAGNITUDE: f64 = 1e100;

/// Smallest `gp.outputscale` (see [`MAX_GP_MAGNITUDE`]).
pub const MIN_GP_OUTPUTSCALE: f64 = 1e-100;

/// Requests of one `gpomcp bench --batches` size: the requests and their outputs take
/// ~300 bytes each (~0.3 GB here), 16 times the default's largest batch (65,536); past
/// 2^32 the request count wrapped and a batch that never ran was timed.
pub const MAX_BENCH_BATCH: usize = 1 << 20;

/// Real samples per belief of `gpomcp bench --n`: an episode's beliefs hold one sample per
/// step (200 in the paper); a batch spreads over up to 64 beliefs, whose factors at 1,024
/// samples are ~0.3 GB and take seconds to build (n = 100,000 grew without bound).
pub const MAX_BENCH_SAMPLES: usize = 1024;

/// Episodes (beliefs of 100 samples each) of `gpomcp bench --wave` and
/// `--breakdown-episodes`: 16 times the default lockstep wave (245).
pub const MAX_BENCH_EPISODES: usize = 4096;

/// `--min-seconds` of `gpomcp bench`: an hour per cell of the table.
pub const MAX_BENCH_SECONDS: f64 = 3600.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_along_refuses_before_the_cast_wraps() {
        assert_eq!(cells_along("k", 10.0, 3.0).unwrap(), 4);
        assert_eq!(cells_along("k", 0.0, 3.0).unwrap(), 1);
        // 1e-8 m cells over 10 m: 1e9 + 1 cells, past u32's reach after +1 in some
        // layouts and far past the grid's limit.
        let e = cells_along("environment.cell_size", 10.0, 1e-8).unwrap_err();
        assert_eq!(e.key, "environment.cell_size");
        assert!(e.message.contains("16777216"), "{e}");
        assert!(cells_along("k", 1e300, 3.0).is_err());
        assert!(cells_along("k", f64::INFINITY, 3.0).is_err());
        // Exactly at the limit: 2^24 cells.
        assert_eq!(
            cells_along("k", (MAX_FIELD_CELLS - 1) as f64, 1.0).unwrap() as u64,
            MAX_FIELD_CELLS
        );
    }

    #[test]
    fn products_overflow_into_errors() {
        assert_eq!(product_at_most("k", &[3, 4, 5], 60, "cells").unwrap(), 60);
        assert!(product_at_most("k", &[3, 4, 5], 59, "cells").is_err());
        let e = product_at_most("k", &[u64::MAX, 2], u64::MAX, "bytes").unwrap_err();
        assert!(e.message.contains("overflows"), "{e}");
    }

    #[test]
    fn seeds_threads_and_budgets() {
        assert_eq!(seed_range("--seeds", 0, 5).unwrap(), 0..5);
        assert!(seed_range("--seeds", 5, 5).is_err());
        assert!(seed_range("--seeds", 0, 10_000_000_000).is_err());
        assert!(seed_range("--seeds", 0, u64::MAX).is_err());
        assert_eq!(
            seed_range("--seeds", 7, 7 + MAX_SEEDS).unwrap().count() as u64,
            MAX_SEEDS
        );
        assert_eq!(threads(0).unwrap(), 0);
        assert!(threads(100_000).is_err());
        // 200 × 30,000 = 6e6, the paper's budget, is well inside.
        assert_eq!(
            episode_budget(200, 30_000, MAX_EPISODE_BUDGET).unwrap(),
            6_000_000
        );
        let e = episode_budget(u32::MAX, u32::MAX, MAX_EPISODE_BUDGET).unwrap_err();
        assert!(e.message.contains("18446744065119617025"), "{e}");
        assert!(episode_budget(u32::MAX, u32::MAX, u64::MAX).is_ok());
    }

    #[test]
    fn truth_cost_counts_squares_for_gp() {
        // 4096 × 4096 cells × 1500² samples = 3.77e13.
        let e = truth_cost(4096 * 4096, 1500, true, MAX_TRUTH_COST).unwrap_err();
        assert!(e.message.contains("3.775e13"), "{e}");
        assert_eq!(truth_cost(100, 10, true, 1e4).unwrap(), 1e4);
        assert_eq!(truth_cost(100, 10, false, 1e3).unwrap(), 1e3);
        assert!(truth_cost(100, 11, false, 1e3).is_err());
    }
}
