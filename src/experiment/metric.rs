//! What a suite, a sweep or `top.md` ranks by (`--metric`): each episode metric with the
//! direction that is better, so that an objective is judged by what it is for (a map by
//! its RMSE, a hunt for the maximum by `max_found` or `regret`).

use super::jsonl::EpisodeLine;
use crate::episode::EpisodeSummary;

/// An episode metric to rank by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Metric {
    /// The sum of the ground truth at the sampled cells (default).
    #[default]
    AccumulatedReward,
    /// The final posterior mean's RMSE against the ground truth (lower is better).
    MapRmse,
    /// The highest ground-truth value sampled.
    MaxFound,
    /// The field's maximum minus `max_found` (lower is better).
    Regret,
}

impl Metric {
    pub const ALL: [Metric; 4] = [
        Metric::AccumulatedReward,
        Metric::MapRmse,
        Metric::MaxFound,
        Metric::Regret,
    ];

    /// The name on the command line and in the results' fields.
    pub fn name(self) -> &'static str {
        match self {
            Metric::AccumulatedReward => "accumulated_reward",
            Metric::MapRmse => "map_rmse",
            Metric::MaxFound => "max_found",
            Metric::Regret => "regret",
        }
    }

    /// The name in a table's heading.
    pub fn label(self) -> &'static str {
        match self {
            Metric::AccumulatedReward => "accumulated reward",
            Metric::MapRmse => "map RMSE",
            Metric::MaxFound => "max found",
            Metric::Regret => "regret",
        }
    }

    pub fn lower_is_better(self) -> bool {
        matches!(self, Metric::MapRmse | Metric::Regret)
    }

    /// The metric of an episode summary (`None` where the summary has none: a map metric
    /// of a GP that could not be built, or a summary written before the metric existed).
    pub fn of_summary(self, s: &EpisodeSummary) -> Option<f64> {
        match self {
            Metric::AccumulatedReward => Some(s.accumulated_reward),
            Metric::MapRmse => s.map_rmse,
            Metric::MaxFound => s.max_found,
            Metric::Regret => s.regret,
        }
    }

    /// The metric of a search's episode line.
    pub fn of_line(self, e: &EpisodeLine) -> Option<f64> {
        match self {
            Metric::AccumulatedReward => Some(e.accumulated_reward),
            Metric::MapRmse => e.map_rmse,
            Metric::MaxFound => e.max_found,
            Metric::Regret => e.regret,
        }
    }

    /// Orders two means best first (NaN, a metric no episode had, last).
    pub fn best_first(self, a: f64, b: f64) -> std::cmp::Ordering {
        let key = |x: f64| {
            if x.is_nan() {
                f64::NEG_INFINITY
            } else if self.lower_is_better() {
                -x
            } else {
                x
            }
        };
        key(b).total_cmp(&key(a))
    }
}

impl std::str::FromStr for Metric {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let known: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
                format!("unknown metric {s:?} (known: {})", known.join(", "))
            })
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_an_unknown_one_lists_the_known() {
        for m in Metric::ALL {
            assert_eq!(m.name().parse::<Metric>().unwrap(), m);
        }
        let e = "rmse".parse::<Metric>().unwrap_err();
        assert!(
            e.contains("known: accumulated_reward, map_rmse, max_found, regret"),
            "{e}"
        );
    }

    #[test]
    fn best_first_follows_the_direction_and_puts_nan_last() {
        let mut v = [2.0, f64::NAN, 1.0, 3.0];
        v.sort_by(|a, b| Metric::MaxFound.best_first(*a, *b));
        assert_eq!(&v[..3], [3.0, 2.0, 1.0]);
        assert!(v[3].is_nan());
        v.sort_by(|a, b| Metric::Regret.best_first(*a, *b));
        assert_eq!(&v[..3], [1.0, 2.0, 3.0]);
        assert!(v[3].is_nan());
    }
}
