//! What a fleet is, as an episode needs it: how many robots, where each starts, and how
//! their plans account for each other. The config's `[fleet]` section builds it
//! ([`crate::config::Config::build`]); it names no config type, so the scenario can hold
//! it without an import circle.

use serde::{Deserialize, Serialize};

use crate::env::CellId;

/// `[fleet] coordination = "sequential" | "independent"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Coordination {
    /// Robot i's search conditions on the cells the robots before it chose this step (and
    /// on every committed robot's next cells), fantasised at the posterior mean.
    #[default]
    Sequential,
    /// Each robot plans on the shared belief alone (the ablation).
    Independent,
}

impl Coordination {
    /// The config's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Coordination::Sequential => "sequential",
            Coordination::Independent => "independent",
        }
    }
}

/// The most robots a fleet may have: every robot's search is a member of the lockstep
/// wave, and the fantasy belief grows by a robot's horizon per robot.
pub const MAX_ROBOTS: u32 = 64;

/// The fleet of an episode. One robot (the default) is the single-robot episode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetSpec {
    /// Robots, ≥ 1.
    pub robots: u32,
    /// Each robot's start cell, distinct, free, `robots` of them.
    pub starts: Vec<CellId>,
    pub coordination: Coordination,
}

impl FleetSpec {
    /// The single robot starting at `start` (today's episode).
    pub fn single(start: CellId) -> Self {
        Self {
            robots: 1,
            starts: vec![start],
            coordination: Coordination::default(),
        }
    }

    /// Whether this is a fleet of several robots (one robot runs the single-robot loop).
    pub fn is_fleet(&self) -> bool {
        self.robots > 1
    }
}

/// Robot `robot`'s seed in an episode of seed `seed`: robot 0 keeps the episode's seed,
/// the others get a SplitMix64 mix of it, so their rollouts, random walks and sensor
/// noise are independent streams that depend only on (seed, robot).
pub fn robot_seed(seed: u64, robot: u32) -> u64 {
    if robot == 0 {
        return seed;
    }
    let mut z = seed ^ (u64::from(robot)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
