//! The `[planner]` table: which planner, the tree search's settings and the plan
//! commitment, with their defaults and checks in one place — a new knob is a field here,
//! its default in [`PlannerConfig::default`], its check in [`PlannerConfig::validate`] and
//! its line in [`PlannerConfig::search_settings`] (plus the field of
//! [`SearchSettings`] that the search reads).

use serde::{Deserialize, Serialize};

use crate::limits::{LimitError, MAX_ROLLOUTS_PER_LEAF, MAX_SIMULATIONS_PER_WAVE};
use crate::planner::baselines::PlannerKind;
use crate::planner::commit::PlanCommitment;
use crate::planner::{horizon_for, ExplorationConstant, Recommend, RootAlgorithm, SearchSettings};

/// `exploration = 3.5` or `exploration = "observed"`.
// The file's spelling of [`ExplorationConstant`]: a name other than "observed" is a value
// error naming `planner.exploration` (serde's own untagged error would name neither).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum ExplorationSpec {
    Fixed(f64),
    Named(String),
}

/// The tree search. Keys left out take [`PlannerConfig::default`]'s values.
// Not [`SearchSettings`] itself: the file gives a horizon or a threshold that derives it
// (and a written config must say which), and names the planner and its commitment, which
// the search does not hold.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Which planner: POMCP (default) or a baseline ([`crate::planner::baselines`]).
    #[serde(skip_serializing_if = "PlannerKind::is_pomcp")]
    pub kind: PlannerKind,
    /// Discount γ.
    pub gamma: f64,
    /// Steps per simulation; when absent, the smallest d with γ^d < `horizon_threshold`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub horizon: Option<u32>,
    pub horizon_threshold: f64,
    /// b of UCB1: a number, or "observed".
    pub exploration: ExplorationSpec,
    /// The root's arm-selection algorithm (b above is UCB1's constant, used below the
    /// root and at the root under `uct`).
    pub root_algorithm: RootAlgorithm,
    /// How the executed action is chosen: "mean" or "algorithm".
    pub recommend: Recommend,
    /// How many planned actions to execute before replanning.
    pub commitment: PlanCommitment,
    /// K: random rollouts per new leaf, their mean backed up (1 = the paper). Omitted from
    /// written configs at 1, so results of the paper's setting read as before.
    #[serde(skip_serializing_if = "is_one")]
    pub rollouts_per_leaf: u32,
    /// W: simulations per planning call handed out together with a virtual loss (1 = the
    /// paper's sequential search).
    #[serde(skip_serializing_if = "is_one")]
    pub simulations_per_wave: u32,
    /// A planning call's deadline in milliseconds: the search stops at the first wave
    /// boundary past it, after at least the allocation's floor (A + 2) and never beyond
    /// the allocation. `None` (the default): calls run their whole allocation, and results
    /// do not depend on the machine.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_budget_ms: Option<f64>,
}

fn is_one(v: &u32) -> bool {
    *v == 1
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            kind: PlannerKind::default(),
            gamma: 0.8,
            horizon: None,
            horizon_threshold: 0.005,
            exploration: ExplorationSpec::Named("observed".into()),
            root_algorithm: RootAlgorithm::default(),
            recommend: Recommend::default(),
            commitment: PlanCommitment::default(),
            rollouts_per_leaf: 1,
            simulations_per_wave: 1,
            time_budget_ms: None,
        }
    }
}

impl PlannerConfig {
    /// Checks every value; an error names its full key (`planner.gamma`).
    pub fn validate(&self) -> Result<(), LimitError> {
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(LimitError::new(
                "planner.gamma",
                format!("must lie in (0, 1), got {}", self.gamma),
            ));
        }
        let threshold = self.horizon_threshold;
        if !(threshold > 0.0 && threshold < 1.0) {
            return Err(LimitError::new(
                "planner.horizon_threshold",
                format!("must lie in (0, 1), got {threshold}"),
            ));
        }
        if self.horizon == Some(0) {
            return Err(LimitError::new("planner.horizon", "must be >= 1, got 0"));
        }
        for (key, v, max) in [
            (
                "planner.rollouts_per_leaf",
                self.rollouts_per_leaf,
                MAX_ROLLOUTS_PER_LEAF,
            ),
            (
                "planner.simulations_per_wave",
                self.simulations_per_wave,
                MAX_SIMULATIONS_PER_WAVE,
            ),
        ] {
            if !(1..=max).contains(&v) {
                return Err(LimitError::new(
                    key,
                    format!("must lie in 1..={max}, got {v}"),
                ));
            }
        }
        let bad_exploration = match &self.exploration {
            ExplorationSpec::Fixed(b) if !(b.is_finite() && *b >= 0.0) => Some(b.to_string()),
            ExplorationSpec::Named(s) if s != "observed" => Some(format!("\"{s}\"")),
            _ => None,
        };
        if let Some(got) = bad_exploration {
            return Err(LimitError::new(
                "planner.exploration",
                format!("must be a number >= 0 or \"observed\", got {got}"),
            ));
        }
        if let Some(ms) = self.time_budget_ms {
            crate::limits::time_budget_ms("planner.time_budget_ms", ms)?;
        }
        self.root_algorithm
            .validate("planner.root_algorithm")
            .and_then(|()| self.commitment.validate("planner.commitment"))
    }

    /// The tree-search settings (the horizon resolved).
    pub fn search_settings(&self) -> SearchSettings {
        SearchSettings {
            gamma: self.gamma,
            horizon: self
                .horizon
                .unwrap_or_else(|| horizon_for(self.gamma, self.horizon_threshold)),
            exploration: match self.exploration {
                ExplorationSpec::Fixed(b) => ExplorationConstant::Fixed(b),
                ExplorationSpec::Named(_) => ExplorationConstant::Observed,
            },
            root: self.root_algorithm,
            recommend: self.recommend,
            rollouts_per_leaf: self.rollouts_per_leaf,
            simulations_per_wave: self.simulations_per_wave,
            time_budget_ms: self.time_budget_ms,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, ConfigError};
    use crate::planner::commit::PlanCommitment;
    use crate::planner::{Recommend, RootAlgorithm};

    fn base() -> Config {
        crate::config::test_base()
    }

    /// The planner's strategy tables parse straight into the planner's own types, and a
    /// bad parameter is an error naming its full key.
    #[test]
    fn planner_tables_parse_into_domain_types_and_bad_values_name_their_key() {
        let with = |planner: &str| {
            Config::from_toml(
                &format!("{}[planner]\n{planner}\n", crate::config::TEST_BASE),
                "p.toml".as_ref(),
            )
        };
        let c = with("root_algorithm = { algorithm = \"ugapeb\", epsilon = 2.5 }\nrecommend = \"algorithm\"\ncommitment = { kind = \"ugapec\", epsilon = 5.0 }").unwrap();
        assert_eq!(
            c.planner.root_algorithm,
            RootAlgorithm::UGapEb { epsilon: 2.5 }
        );
        assert_eq!(
            c.search_settings().root,
            RootAlgorithm::UGapEb { epsilon: 2.5 }
        );
        assert_eq!(c.planner.recommend, Recommend::Algorithm);
        // delta defaults to 0.1 (UGapEc's confidence 90 %).
        assert_eq!(
            c.plan_commitment(),
            PlanCommitment::UGapEc {
                epsilon: 5.0,
                delta: 0.1
            }
        );
        let c = with("root_algorithm = { algorithm = \"successive_rejects\" }\ncommitment = { kind = \"ttest\", p = 0.05 }").unwrap();
        assert_eq!(
            c.planner.root_algorithm,
            RootAlgorithm::SuccessiveRejects {}
        );
        assert_eq!(c.plan_commitment(), PlanCommitment::TTest { p: 0.05 });
        let d = base();
        assert_eq!(
            (d.planner.root_algorithm, d.plan_commitment()),
            (RootAlgorithm::Uct {}, PlanCommitment::First {})
        );
        // A written config reads back as the same planner.
        let again = Config::from_toml(&c.to_toml(), "again.toml".as_ref()).unwrap();
        assert_eq!(again.planner, c.planner);
        for (planner, key) in [
            (
                "root_algorithm = { algorithm = \"ugapeb\", epsilon = 0.0 }",
                "planner.root_algorithm.epsilon",
            ),
            (
                "commitment = { kind = \"fixed\", k = 0 }",
                "planner.commitment.k",
            ),
            (
                "commitment = { kind = \"ttest\", p = 1.0 }",
                "planner.commitment.p",
            ),
            (
                "commitment = { kind = \"ugapec\", epsilon = -1.0 }",
                "planner.commitment.epsilon",
            ),
            (
                "commitment = { kind = \"ugapec\", epsilon = 1.0, delta = 0.0 }",
                "planner.commitment.delta",
            ),
        ] {
            match with(planner) {
                Err(ConfigError::Value { key: k, .. }) => assert_eq!(k, key, "{planner}"),
                other => panic!("{planner}: {other:?}"),
            }
        }
        for planner in [
            "root_algorithm = { algorithm = \"ucb\" }",
            "root_algorithm = { algorithm = \"uct\", epsilon = 1.0 }",
            "root_exploration = { algorithm = \"uct\" }",
            "commitment = { kind = \"ttest\" }",
            "recommend = \"best\"",
            "commitment = { kind = \"first\", k = 3 }",
            "root_algorithm = { algorithm = \"successive_rejects\", epsilon = 1.0 }",
        ] {
            assert!(
                matches!(with(planner), Err(ConfigError::Parse { .. })),
                "{planner}"
            );
        }
    }
}
