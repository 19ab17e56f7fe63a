//! Statistics over episodes: mean and spread, the aggregate over seeds (`summary.json` of
//! a multi-seed run) and paired differences with their confidence interval.

use serde::Serialize;

use crate::episode::EpisodeSummary;

/// Mean and sample standard deviation (n − 1; 0 for fewer than two values).
pub fn mean_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = if n > 1.0 {
        values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Mean and spread over several seeds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Aggregate {
    pub runs: usize,
    pub seeds: Vec<u64>,
    pub mean_accumulated_reward: f64,
    /// Sample standard deviation (n − 1); 0 for a single run.
    pub std_accumulated_reward: f64,
    pub mean_total_simulations: f64,
    pub mean_wall_seconds: f64,
    /// Mean and sample standard deviation of the runs' `map_rmse` and `map_mae` (over the
    /// runs that have one; null if none does).
    pub mean_map_rmse: Option<f64>,
    pub std_map_rmse: Option<f64>,
    pub mean_map_mae: Option<f64>,
    pub std_map_mae: Option<f64>,
    /// Mean and sample standard deviation of `max_found` and `regret` (null for summaries
    /// written before them).
    pub mean_max_found: Option<f64>,
    pub std_max_found: Option<f64>,
    pub mean_regret: Option<f64>,
    pub std_regret: Option<f64>,
    pub config: String,
}

impl Aggregate {
    pub fn of(summaries: &[EpisodeSummary]) -> Self {
        let n = summaries.len() as f64;
        let mean = |f: &dyn Fn(&EpisodeSummary) -> f64| summaries.iter().map(f).sum::<f64>() / n;
        let (m, std) = mean_std(summaries.iter().map(|s| s.accumulated_reward));
        let spread = |f: fn(&EpisodeSummary) -> Option<f64>| {
            let v: Vec<f64> = summaries.iter().filter_map(f).collect();
            if v.is_empty() {
                (None, None)
            } else {
                let (m, s) = mean_std(v.iter().copied());
                (Some(m), Some(s))
            }
        };
        let (mean_map_rmse, std_map_rmse) = spread(|s| s.map_rmse);
        let (mean_map_mae, std_map_mae) = spread(|s| s.map_mae);
        let (mean_max_found, std_max_found) = spread(|s| s.max_found);
        let (mean_regret, std_regret) = spread(|s| s.regret);
        Self {
            runs: summaries.len(),
            seeds: summaries.iter().map(|s| s.seed).collect(),
            mean_accumulated_reward: m,
            std_accumulated_reward: std,
            mean_total_simulations: mean(&|s| s.total_simulations as f64),
            mean_wall_seconds: mean(&|s| s.wall_seconds),
            mean_map_rmse,
            std_map_rmse,
            mean_map_mae,
            std_map_mae,
            mean_max_found,
            std_max_found,
            mean_regret,
            std_regret,
            config: summaries
                .first()
                .map(|s| s.config.clone())
                .unwrap_or_default(),
        }
    }
}

/// The mean difference of paired samples (method − reference, matched by seed) with its
/// 95 % confidence interval from the t distribution with n − 1 degrees of freedom.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PairedDiff {
    pub n: usize,
    pub mean: f64,
    /// The interval's ends; `None` for fewer than two pairs (no spread to estimate).
    pub ci95: Option<(f64, f64)>,
}

impl PairedDiff {
    /// `pairs` = (method, reference) per seed.
    pub fn of(pairs: &[(f64, f64)]) -> Option<Self> {
        if pairs.is_empty() {
            return None;
        }
        let d = pairs.iter().map(|(x, r)| x - r);
        let (mean, sd) = mean_std(d);
        let n = pairs.len();
        let ci95 = (n >= 2).then(|| {
            use statrs::distribution::{ContinuousCDF, StudentsT};
            let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
                .expect("n - 1 >= 1 degrees of freedom")
                .inverse_cdf(0.975);
            let half = t * sd / (n as f64).sqrt();
            (mean - half, mean + half)
        });
        Some(Self { n, mean, ci95 })
    }

    /// "+1.80 [+0.18, +3.42]", or "+1.80 (n = 1)".
    pub fn display(&self) -> String {
        match self.ci95 {
            Some((lo, hi)) => format!("{:+.2} [{lo:+.2}, {hi:+.2}]", self.mean),
            None => format!("{:+.2} (n = {})", self.mean, self.n),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_ci_matches_a_hand_computation() {
        // d = [1, 2, 3, 0, 3]: mean 1.8, s = sqrt(6.8 / 4) = 1.303840, se = s / sqrt(5)
        // = 0.583095; t(0.975, 4) = 2.776445 (tables) -> half-width 1.618932.
        let x = [5.0, 7.0, 9.0, 6.0, 8.0];
        let r = [4.0, 5.0, 6.0, 6.0, 5.0];
        let pairs: Vec<_> = x.iter().copied().zip(r.iter().copied()).collect();
        let p = PairedDiff::of(&pairs).unwrap();
        assert_eq!(p.n, 5);
        assert!((p.mean - 1.8).abs() < 1e-12);
        let (lo, hi) = p.ci95.unwrap();
        assert!((lo - (1.8 - 1.618932)).abs() < 1e-5, "{lo}");
        assert!((hi - (1.8 + 1.618932)).abs() < 1e-5, "{hi}");
        assert_eq!(p.display(), "+1.80 [+0.18, +3.42]");
        // Pairing matters: the unpaired spread of x (std 1.58) would give a wider interval;
        // a constant shift has zero paired spread.
        let shifted: Vec<_> = r.iter().map(|&v| (v + 2.0, v)).collect();
        let p = PairedDiff::of(&shifted).unwrap();
        assert_eq!(p.ci95, Some((2.0, 2.0)));
        let one = PairedDiff::of(&[(3.0, 1.0)]).unwrap();
        assert_eq!(one.ci95, None);
        assert_eq!(one.display(), "+2.00 (n = 1)");
        assert!(PairedDiff::of(&[]).is_none());
    }
}
