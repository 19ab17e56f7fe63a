//! The rollout-allocation grid search (the paper's Fig. 2): beta curves (α, β) over a grid
//! × seeds, on any base configuration.
//!
//! ```toml
//! [grid_search]
//! base = "dynamic-beta-uct.toml"   # relative to this file
//! alpha = [0.75, 1, 2, 3, 4, 5, 6]
//! beta = [0.75, 1, 2, 3, 4, 5, 6]
//! seeds = [0, 1, 2, 3, 4]
//! mode = "carry_over"
//! ```
//!
//! Jobs are ordered alpha-major, then beta, then seed; `--shard I/N` keeps the jobs whose
//! index ≡ I (mod N), a deterministic split into N disjoint parts.

use std::path::Path;

use serde::Deserialize;

use super::jsonl::{fingerprint, Header};
use super::sweep::{Combo, LineStyle, Sweep, SweepJob};
use crate::config::file::{relative, value_error};
use crate::config::{AllocationConfig, Config, ConfigError};

pub use super::ranking::{rank_curves, top_table, CurveResult};
pub use super::spec::{GridSearchSpec, Shard, BASE_MARKER};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSearchFile {
    grid_search: GridSearchSpec,
}

/// A loaded grid search.
#[derive(Debug, Clone)]
pub struct GridSearch {
    pub spec: GridSearchSpec,
    pub base: Config,
}

impl GridSearch {
    /// Reads a grid-search file and its base configuration.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let file: GridSearchFile = crate::config::file::read(path)?;
        let spec = file.grid_search;
        let err = value_error(path);
        for (key, vals) in [
            ("grid_search.alpha", &spec.alpha),
            ("grid_search.beta", &spec.beta),
        ] {
            if vals.is_empty() {
                return Err(err(key, "must list at least one value".into()));
            }
            // The shapes the Beta CDF computes accurately (limits::beta_shape): past them
            // every call would silently get the floor.
            for v in vals {
                crate::limits::beta_shape(key, *v).map_err(|l| err(&l.key, l.message))?;
            }
        }
        if spec.seeds.is_empty() {
            return Err(err(
                "grid_search.seeds",
                "must list at least one seed".into(),
            ));
        }
        // A repeated value would make two jobs of one key, which no results file can hold.
        for (key, vals) in [
            ("grid_search.alpha", &spec.alpha),
            ("grid_search.beta", &spec.beta),
        ] {
            if let Some(v) = super::sweep::first_repeat(vals.iter().map(|v| format!("{v}"))) {
                return Err(err(key, format!("the value {v} appears twice")));
            }
        }
        if let Some(s) = super::sweep::first_repeat(spec.seeds.iter().map(u64::to_string)) {
            return Err(err("grid_search.seeds", format!("seed {s} appears twice")));
        }
        crate::limits::product_at_most(
            "grid_search",
            &[
                spec.alpha.len() as u64,
                spec.beta.len() as u64,
                spec.seeds.len() as u64,
            ],
            crate::limits::MAX_SWEEP_JOBS,
            "jobs (alpha × beta × seeds)",
        )
        .map_err(|l| err(&l.key, l.message))?;
        let base = Config::from_path(&relative(path, &spec.base))?;
        Ok(Self { spec, base })
    }

    /// Every job, in order (alpha-major, then beta, then seed).
    pub fn jobs(&self) -> Result<Vec<SweepJob>, ConfigError> {
        Ok(self.sweep()?.jobs())
    }

    /// The search as a sweep over the allocation's α and β: the same jobs, keys
    /// ("alpha=6,beta=1,seed=0"), header and result lines as before sweeps existed.
    pub fn sweep(&self) -> Result<Sweep, ConfigError> {
        let mut combos = Vec::new();
        for &alpha in &self.spec.alpha {
            for &beta in &self.spec.beta {
                combos.push(Combo::new(
                    vec![
                        ("alpha".to_string(), toml::Value::Float(alpha)),
                        ("beta".to_string(), toml::Value::Float(beta)),
                    ],
                    self.config_with(alpha, beta),
                )?);
            }
        }
        Ok(Sweep {
            base: self.base.clone(),
            keys: vec!["alpha".into(), "beta".into()],
            combos,
            seeds: self.spec.seeds.clone(),
            canonical: self.canonical(),
            style: LineStyle::AlphaBeta,
        })
    }

    /// The base with the beta curve (α, β).
    fn config_with(&self, alpha: f64, beta: f64) -> Config {
        let mut cfg = self.base.clone();
        cfg.episode.allocation = AllocationConfig::Beta {
            alpha,
            beta,
            mode: self.spec.mode,
        };
        cfg
    }

    /// The canonical text of the whole search (spec + base), which results files carry.
    pub fn canonical(&self) -> String {
        format!(
            "{}{BASE_MARKER}{}",
            toml::to_string(&self.spec).expect("specs serialise"),
            self.base.to_toml()
        )
    }

    /// The header of this search's results file for `shard`.
    pub fn header(&self, shard: Shard) -> Header {
        let config = self.canonical();
        Header {
            format: "gpomcp-results".into(),
            config_hash: fingerprint(&config),
            config,
            shard: shard.to_string(),
            backend: None,
            precision: None,
            jobs: Some(
                (self.spec.alpha.len() * self.spec.beta.len() * self.spec.seeds.len()) as u64,
            ),
        }
    }
}
