//! `[fleet]`: how many robots, where they start, how their plans account for each other
//! ([`crate::fleet`]). Left out, one robot: today's episode, and the section is not
//! written back (a one-robot config's text, recorded in every summary, is unchanged).

use serde::{Deserialize, Serialize};

use crate::env::Environment;
use crate::fleet::spec::{Coordination, FleetSpec, MAX_ROBOTS};
use crate::fleet::starts;
use crate::limits::LimitError;

/// The config file's `[fleet]` section.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FleetConfig {
    /// Robots, 1 ..= [`MAX_ROBOTS`].
    pub robots: u32,
    /// Each robot's start `[ix, iy, iz]`; left out: spread around the environment's start
    /// ([`starts::default_starts`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub starts: Option<Vec<Vec<u32>>>,
    pub coordination: Coordination,
}

impl Default for FleetConfig {
    fn default() -> Self {
        Self {
            robots: 1,
            starts: None,
            coordination: Coordination::default(),
        }
    }
}

impl FleetConfig {
    /// Whether the section says nothing a config without it would not (not written back).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The checks that need no grid: the count within its range, one start of three
    /// coordinates per robot.
    pub fn validate(&self) -> Result<(), LimitError> {
        let n = self.robots;
        if !(1..=MAX_ROBOTS).contains(&n) {
            return Err(LimitError::new(
                "fleet.robots",
                format!("must be between 1 and {MAX_ROBOTS}, got {n}"),
            ));
        }
        if let Some(s) = &self.starts {
            if s.len() != n as usize {
                return Err(LimitError::new(
                    "fleet.starts",
                    format!(
                        "must give one [ix, iy, iz] per robot (fleet.robots = {n}), got {}",
                        s.len()
                    ),
                ));
            }
            if let Some((i, c)) = s.iter().enumerate().find(|(_, c)| c.len() != 3) {
                return Err(LimitError::new(
                    &format!("fleet.starts[{i}]"),
                    format!("must be [ix, iy, iz], got {} numbers", c.len()),
                ));
            }
        }
        Ok(())
    }

    /// The fleet on `env`'s grid: the named starts checked against it (on the grid, free,
    /// distinct, one time slice), or the default ones.
    pub fn spec(&self, env: &dyn Environment) -> Result<FleetSpec, LimitError> {
        let grid = env.grid();
        let starts = match &self.starts {
            Some(s) => starts::check_starts(grid, env.start(), s)
                .map_err(|(i, m)| LimitError::new(&format!("fleet.starts[{i}]"), m))?,
            None => starts::default_starts(grid, env.start(), self.robots)
                .map_err(|m| LimitError::new("fleet.robots", m))?,
        };
        Ok(FleetSpec {
            robots: self.robots,
            starts,
            coordination: self.coordination,
        })
    }
}
