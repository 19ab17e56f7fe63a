//! What an episode produces: one [`StepRecord`] per executed sample (`steps.csv`), the
//! [`EpisodeSummary`] (`summary.json`) and both together. The types only; the episode
//! loop that fills them is `episode.rs`.

use std::collections::BTreeMap;

use serde::Serialize;

/// What happened at one step of an episode (step 0 is the start sample).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StepRecord {
    pub step: u32,
    /// Action executed to reach this cell (empty for step 0).
    pub action: Option<u32>,
    /// Grid coordinates of the sampled cell.
    pub ix: u32,
    pub iy: u32,
    pub iz: u32,
    /// The value measured there, which the belief took: the ground truth plus the sensor's
    /// noise (`environment.sensor_noise`, 0 by default), or a live caller's measurement.
    pub value: f64,
    /// Sum of the ground truth (live: of the measurements) so far, the first included.
    pub accumulated_reward: f64,
    /// The planning call that chose this step's action (empty for step 0).
    pub planning_call: Option<u32>,
    /// Simulations of the planning call made before this step (0 for a committed step,
    /// which runs without replanning).
    pub simulations: u32,
    /// Simulations so far in the episode.
    pub total_simulations: u64,
    /// On the first step of a planning call: how many steps that call committed to.
    pub committed_steps: Option<u32>,
    /// On the first step of a planning call: the commitment statistic at each level it
    /// tested (t-test p-values or UGapEc bounds), `;`-separated.
    pub commit_tests: String,
    /// Wall time of the planning call made before this step, seconds (0 if none).
    pub planning_seconds: f64,
    /// The ground truth there; empty for a live caller's measurement. Last, so that the
    /// columns scripts read by position before it existed keep their places.
    pub truth: Option<f64>,
    /// The robot of a fleet that took the sample (`[fleet] robots` > 1); no column at all
    /// for a single robot, so its files stay as they were.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<u32>,
}

/// The outcome of an episode.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct EpisodeSummary {
    pub environment: String,
    pub seed: u64,
    /// Actions executed.
    pub steps: u32,
    pub planning_calls: u32,
    /// Simulations run (tree descents, each with `rollouts_per_leaf` rollouts). Results
    /// written before the rename spell it `total_rollouts`.
    #[serde(alias = "total_rollouts")]
    pub total_simulations: u64,
    /// Random rollouts run: `rollouts_per_leaf` × simulations (= `total_simulations` at K = 1).
    pub leaf_rollouts: u64,
    /// How many planning calls committed to each number of steps.
    pub commitment_counts: BTreeMap<u32, u32>,
    /// Sum of the ground truth at the visited cells (the paper's score).
    pub accumulated_reward: f64,
    /// Sum of the measured values (steps.csv's `value`), what the planner saw; absent from
    /// summaries written before it.
    #[serde(default)]
    pub accumulated_measured: Option<f64>,
    /// RMSE and MAE of the final GP posterior mean against the ground truth over every
    /// cell of the environment's grid ([`crate::metrics`]); null if the GP cannot be built.
    pub map_rmse: Option<f64>,
    pub map_mae: Option<f64>,
    /// The cells the map metrics compare where obstacles leave fewer than the grid's
    /// (the free cells only); absent without obstacles (every cell).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_cells: Option<u64>,
    // What the objectives that hunt the maximum are scored by (issue 27); absent in
    // summaries written before them.
    /// The highest ground-truth value sampled.
    #[serde(default)]
    pub max_found: Option<f64>,
    /// The field's maximum over the grid's cells minus `max_found`.
    #[serde(default)]
    pub regret: Option<f64>,
    pub wall_seconds: f64,
    pub backend: String,
    /// `planner.time_budget_ms` where one was set: the calls stopped at a deadline, so
    /// this result depends on the machine that ran it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_budget_ms: Option<f64>,
    /// The full configuration, as TOML.
    pub config: String,
    /// A fleet's robots one by one (`[fleet] robots` > 1; absent for one robot). The
    /// fields above are the fleet's totals then: `accumulated_reward` is the fleet's sum,
    /// `steps` each robot's, the map metrics over every robot's samples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fleet: Option<FleetSummary>,
}

/// A fleet's part of `summary.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct FleetSummary {
    pub robots: u32,
    /// "sequential" or "independent".
    pub coordination: String,
    pub per_robot: Vec<RobotSummary>,
}

/// One robot's totals in a fleet.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct RobotSummary {
    pub robot: u32,
    pub start: [u32; 3],
    pub planning_calls: u32,
    pub total_simulations: u64,
    pub accumulated_reward: f64,
    pub accumulated_measured: f64,
    /// Moves that became "stay" because a teammate had the cell ([`crate::fleet`]).
    pub yielded_moves: u32,
}

/// Records and summary of one episode.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    pub records: Vec<StepRecord>,
    pub summary: EpisodeSummary,
}

/// What a fleet member hands its fleet when the episode ends (the fleet sums the totals
/// into its summary; the map metrics are the fleet's, over every robot's samples).
pub(crate) struct MemberTotals {
    pub records: Vec<StepRecord>,
    pub steps: u32,
    pub calls: u32,
    pub total: u64,
    pub commitment_counts: BTreeMap<u32, u32>,
    pub accumulated: f64,
    pub measured: f64,
}

#[cfg(test)]
mod tests {
    use super::EpisodeSummary;

    /// A summary.json as written before `total_rollouts` became `total_simulations`
    /// (results directories being resumed or merged) still reads, into the new field; the
    /// new spelling reads too, and is what is written.
    #[test]
    fn summaries_read_the_old_and_the_new_spelling() {
        let text = |key: &str| {
            format!(
                r#"{{"environment":"dynamic","seed":3,"steps":9,"planning_calls":9,"{key}":1234,
                "leaf_rollouts":1234,"commitment_counts":{{"1":9}},"accumulated_reward":1.5,
                "map_rmse":null,"map_mae":null,"wall_seconds":0.1,"backend":"cpu","config":""}}"#
            )
        };
        for key in ["total_rollouts", "total_simulations"] {
            let s: EpisodeSummary = serde_json::from_str(&text(key)).unwrap();
            assert_eq!(s.total_simulations, 1234, "{key}");
            let written = serde_json::to_string(&s).unwrap();
            assert!(written.contains("\"total_simulations\":1234"), "{written}");
            assert!(!written.contains("total_rollouts"), "{written}");
        }
        let both = text("total_rollouts").replace(
            "\"leaf_rollouts\"",
            "\"total_simulations\":1,\"leaf_rollouts\"",
        );
        assert!(
            serde_json::from_str::<EpisodeSummary>(&both).is_err(),
            "a duplicate field is an error"
        );
    }
}
