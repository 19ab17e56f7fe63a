//! Sweeps over any config keys: every combination of the `[grid]` values × seeds, run
//! crash-safe through [`super::run::run_sweep`] (the grid search is a sweep too).
//!
//! ```toml
//! base = "dynamic-baseline.toml"   # relative to this file
//! seeds = [0, 1, 2, 3, 4]
//! [grid]
//! "reward.c" = [0.0, 1.0, 3.0, 10.0, 100.0]
//! "planner.gamma" = [0.5, 0.8]
//! ```
//!
//! Keys are dotted paths into the config TOML; values are any TOML values (inline tables
//! included: `"episode.allocation" = [{ kind = "fixed" }, { kind = "beta", alpha = 6.0,
//! beta = 1.0 }]`). Every combination's config is built and validated before anything
//! runs, so an unknown key or a wrong type is refused up front, naming the key. Two keys
//! of one subtree ("reward" and "reward.c") are refused, as are values the config takes
//! as equal (0.0 and -0.0, 1 and 1.0, also inside inline tables) and combinations that
//! build one configuration: each would be one run under two labels. Jobs are ordered by
//! combination (the keys in sorted order, the first varying slowest), then seed.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::jsonl::{fingerprint, EpisodeLine, Header};
use super::spec::BASE_MARKER;
use crate::config::file::{relative, value_error};
use crate::config::{Config, ConfigError};
use crate::episode::EpisodeResult;
use crate::scenario::Scenario;

pub use super::ranking::{marginal, rank_combos, sweep_table, ComboResult};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    base: PathBuf,
    seeds: Vec<u64>,
    grid: toml::map::Map<String, toml::Value>,
}

/// One combination of swept values and its config.
#[derive(Debug, Clone)]
pub struct Combo {
    /// (key, value) in key order.
    pub params: Vec<(String, toml::Value)>,
    pub config: Config,
    /// The config's scenario, built once for all its seeds.
    pub scenario: Scenario,
}

impl Combo {
    /// A combination and its built scenario.
    pub fn new(params: Vec<(String, toml::Value)>, config: Config) -> Result<Self, ConfigError> {
        let scenario = config.build()?;
        Ok(Self {
            params,
            config,
            scenario,
        })
    }
}

/// One episode of a sweep (its place in the job list; the runner's
/// [`crate::runner::Job`] is what runs it).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepJob {
    /// Position in the full job list (what `--shard` splits on).
    pub index: usize,
    /// Index into [`Sweep::combos`].
    pub combo: usize,
    pub seed: u64,
    /// Unique within the sweep: "reward.c=3,planner.gamma=0.5,seed=0".
    pub key: String,
}

/// How result lines name their parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineStyle {
    /// `"params": {"reward.c": 3.0, ...}`.
    Params,
    /// The grid search's `"alpha"` and `"beta"` fields (its files stay as they were).
    AlphaBeta,
}

/// A loaded sweep: the combinations, the seeds, and the text results files carry.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub base: Config,
    pub keys: Vec<String>,
    pub combos: Vec<Combo>,
    pub seeds: Vec<u64>,
    /// The canonical text of the sweep (its header's fingerprint is of this).
    pub canonical: String,
    pub style: LineStyle,
}

/// A value as it appears in job keys and tables: floats as Rust prints them (6, 0.75),
/// strings bare, anything else as inline TOML.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(f) => format!("{f}"),
        toml::Value::Integer(i) => format!("{i}"),
        toml::Value::String(s) => s.clone(),
        toml::Value::Boolean(b) => format!("{b}"),
        other => other.to_string(),
    }
}

impl Sweep {
    /// Reads a sweep file and its base config, and builds every combination's config.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let file: SweepFile = crate::config::file::read(path)?;
        let err = value_error(path);
        let axes = file.axes(&err)?;
        let base = Config::from_path(&relative(path, &file.base))?;
        let combos = combos(&base, &axes, &err)?;
        all_distinct(&combos, &err)?;
        Ok(Self {
            canonical: format!("{}{}{}", file.canonical(), BASE_MARKER, base.to_toml()),
            keys: axes.iter().map(|(k, _)| k.clone()).collect(),
            base,
            combos,
            seeds: file.seeds,
            style: LineStyle::Params,
        })
    }

    /// Every job, in order: combinations, then seeds.
    pub fn jobs(&self) -> Vec<SweepJob> {
        job_list(self.combos.iter().map(|c| c.params.as_slice()), &self.seeds)
    }

    /// The configuration of one job.
    pub fn config_for(&self, job: &SweepJob) -> &Config {
        &self.combos[job.combo].config
    }

    /// The scenario a job runs.
    pub fn scenario_for(&self, job: &SweepJob) -> &Scenario {
        &self.combos[job.combo].scenario
    }

    /// The header of this sweep's results file for `shard`.
    pub fn header(&self, shard: super::spec::Shard) -> Header {
        Header {
            format: "gpomcp-results".into(),
            config_hash: fingerprint(&self.canonical),
            config: self.canonical.clone(),
            shard: shard.to_string(),
            backend: None,
            precision: None,
            jobs: Some((self.combos.len() * self.seeds.len()) as u64),
        }
    }

    /// The results line of a finished job.
    pub fn episode_line(&self, job: &SweepJob, r: &EpisodeResult) -> EpisodeLine {
        let params = &self.combos[job.combo].params;
        let number = |name: &str| {
            params
                .iter()
                .find(|(k, _)| k == name)
                .and_then(|(_, v)| v.as_float())
        };
        let (alpha, beta, params) = match self.style {
            LineStyle::AlphaBeta => (number("alpha"), number("beta"), None),
            LineStyle::Params => (None, None, Some(params_json(params))),
        };
        EpisodeLine {
            key: job.key.clone(),
            alpha,
            beta,
            params,
            seed: job.seed,
            accumulated_reward: r.summary.accumulated_reward,
            total_simulations: r.summary.total_simulations,
            planning_calls: r.summary.planning_calls,
            steps: r.summary.steps,
            wall_seconds: r.summary.wall_seconds,
            map_rmse: r.summary.map_rmse,
            map_mae: r.summary.map_mae,
            max_found: r.summary.max_found,
            regret: r.summary.regret,
            reward_curve: r.records.iter().map(|s| s.accumulated_reward).collect(),
            simulation_curve: r.records.iter().map(|s| s.total_simulations).collect(),
        }
    }
}

/// A sweep file's `err(key, message)`.
type KeyError<'a> = dyn Fn(&str, String) -> ConfigError + 'a;

impl SweepFile {
    /// The swept keys and their values, checked: at least one seed and one key, no two
    /// keys of one subtree, non-empty arrays, no value or seed twice, and a job list
    /// within [`crate::limits::MAX_SWEEP_JOBS`].
    fn axes(&self, err: &KeyError) -> Result<Vec<(String, Vec<toml::Value>)>, ConfigError> {
        if self.seeds.is_empty() {
            return Err(err("seeds", "must list at least one seed".into()));
        }
        if self.grid.is_empty() {
            return Err(err("grid", "must name at least one key to sweep".into()));
        }
        // "reward" and "reward.c" both swept: the dotted key would silently override part
        // of the table in every combination (keys apply in sorted order), so two rows
        // would show one run's numbers. The same key spelled twice is TOML's own error.
        if let Some((first, second)) =
            crate::config::overlapping_keys(self.grid.keys().map(String::as_str))
        {
            return Err(err(
                &format!("grid.\"{second}\""),
                format!(
                    "overlaps grid.\"{first}\": one names a part of the other, which would be silently overridden in every combination; sweep the table or the keys inside it, not both"
                ),
            ));
        }
        let mut axes = Vec::new();
        for (key, values) in &self.grid {
            let values = match values {
                toml::Value::Array(v) if !v.is_empty() => v.clone(),
                // `reward.c = [...]` unquoted under [grid] is TOML for a table `reward`.
                toml::Value::Table(_) => return Err(err(
                    &format!("grid.\"{key}\""),
                    "is a table, not an array of values: quote a dotted key (\"reward.c\" = [...])"
                        .into(),
                )),
                _ => {
                    return Err(err(
                        &format!("grid.\"{key}\""),
                        "must be a non-empty array of values".into(),
                    ))
                }
            };
            axes.push((key.clone(), values));
        }
        no_repeats(&axes, &self.seeds, err)?;
        let mut sizes: Vec<u64> = axes.iter().map(|(_, v)| v.len() as u64).collect();
        sizes.push(self.seeds.len() as u64);
        crate::limits::product_at_most(
            "grid",
            &sizes,
            crate::limits::MAX_SWEEP_JOBS,
            "jobs (the values of every key × seeds)",
        )
        .map_err(|l| err(&l.key, l.message))?;
        Ok(axes)
    }

    /// The file's canonical text (before the base marker in a results header).
    fn canonical(&self) -> String {
        toml::to_string(&toml::Value::Table(
            [
                (
                    "base".to_string(),
                    toml::Value::String(self.base.display().to_string()),
                ),
                (
                    "seeds".to_string(),
                    toml::Value::Array(
                        self.seeds
                            .iter()
                            .map(|&s| toml::Value::Integer(s as i64))
                            .collect(),
                    ),
                ),
                ("grid".to_string(), toml::Value::Table(self.grid.clone())),
            ]
            .into_iter()
            .collect(),
        ))
        .expect("a sweep serialises")
    }
}

/// No value of a key and no seed twice. A repeated value or seed would make two jobs of
/// one key (1 and 1.0 print alike), which no results file can hold; values the config
/// takes as equal (-0.0 and 0.0, also inside an inline table) would run one configuration
/// twice under two labels.
fn no_repeats(
    axes: &[(String, Vec<toml::Value>)],
    seeds: &[u64],
    err: &KeyError,
) -> Result<(), ConfigError> {
    for (key, values) in axes {
        if let Some(v) = first_repeat(values.iter().map(value_text)) {
            return Err(err(
                &format!("grid.\"{key}\""),
                format!("the value {v} appears twice"),
            ));
        }
        if let Some((a, b)) = first_equal(values) {
            return Err(err(
                &format!("grid.\"{key}\""),
                format!(
                    "the values {} and {} are equal (a config takes -0.0 as 0.0 and 1 as 1.0): one configuration would run twice under two labels",
                    inline_text(a),
                    inline_text(b)
                ),
            ));
        }
    }
    if let Some(s) = first_repeat(seeds.iter().map(u64::to_string)) {
        return Err(err("seeds", format!("seed {s} appears twice")));
    }
    Ok(())
}

/// Every combination's config, built from `base` and validated.
fn combos(
    base: &Config,
    axes: &[(String, Vec<toml::Value>)],
    err: &KeyError,
) -> Result<Vec<Combo>, ConfigError> {
    let mut combos = Vec::new();
    for params in cartesian(axes) {
        let config = base.with_overrides(&params).map_err(|e| match e {
            // Name the sweep file too: the key is the sweep's, the base only its target.
            ConfigError::Value { key, message, .. } => err(&format!("grid.\"{key}\""), message),
            other => other,
        })?;
        combos.push(Combo::new(params, config)?);
    }
    Ok(combos)
}

/// Different values can still build one configuration (an inline table that spells out a
/// default another leaves out): two labels of one run, refused alike.
fn all_distinct(combos: &[Combo], err: &KeyError) -> Result<(), ConfigError> {
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    for (i, combo) in combos.iter().enumerate() {
        // A fingerprint per combination, not its text: a million combinations' texts
        // would hold gigabytes. A fingerprint match is confirmed on the texts.
        let identity = config_identity(&combo.config);
        match seen.entry(fingerprint(&identity)) {
            std::collections::hash_map::Entry::Vacant(v) => {
                v.insert(i);
            }
            std::collections::hash_map::Entry::Occupied(o) => {
                let other = &combos[*o.get()];
                if config_identity(&other.config) == identity {
                    return Err(err(
                        "grid",
                        format!(
                            "the combinations {} and {} give the same configuration; each must differ",
                            combo_text(&other.params),
                            combo_text(&combo.params)
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Every job of `combos` × `seeds`, in order: combinations, then seeds.
fn job_list<'a>(
    combos: impl Iterator<Item = &'a [(String, toml::Value)]>,
    seeds: &[u64],
) -> Vec<SweepJob> {
    let mut jobs = Vec::new();
    for (c, params) in combos.enumerate() {
        for &seed in seeds {
            let mut key: Vec<String> = params
                .iter()
                .map(|(k, v)| format!("{k}={}", value_text(v)))
                .collect();
            key.push(format!("seed={seed}"));
            jobs.push(SweepJob {
                index: jobs.len(),
                combo: c,
                seed,
                key: key.join(","),
            });
        }
    }
    jobs
}

/// A combination's parameters as a results line's `params`.
fn params_json(params: &[(String, toml::Value)]) -> serde_json::Map<String, serde_json::Value> {
    params
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                serde_json::to_value(v).expect("TOML values are JSON"),
            )
        })
        .collect()
}

/// A value as written in TOML (strings quoted), for messages.
fn inline_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(f) => format!("{f:?}"),
        other => other.to_string(),
    }
}

/// A combination as "reward.c=3, planner.gamma=0.5", for messages.
fn combo_text(params: &[(String, toml::Value)]) -> String {
    let parts: Vec<String> = params
        .iter()
        .map(|(k, v)| format!("{k}={}", inline_text(v)))
        .collect();
    parts.join(", ")
}

/// A value's text up to what a config cannot tell apart: numbers by value (-0.0 as 0.0,
/// 1.0 as 1, since an integer given for a float key is that float), strings quoted (so
/// "1" is not 1), tables in key order. Equal texts give equal configurations.
fn same_value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(f) => number_text(*f),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::String(s) => format!("{s:?}"),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::Datetime(d) => format!("datetime {d}"),
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(same_value_text).collect();
            format!("[{}]", items.join(","))
        }
        toml::Value::Table(t) => {
            let items: Vec<String> = t
                .iter()
                .map(|(k, v)| format!("{k:?}={}", same_value_text(v)))
                .collect();
            format!("{{{}}}", items.join(","))
        }
    }
}

/// A float as [`same_value_text`] writes it: integral values as the integer they equal
/// (within i64's range, where an integer could say the same), zero of either sign as 0.
fn number_text(f: f64) -> String {
    // 2^63: i64's range; every integral float below it converts exactly.
    const I64_RANGE: f64 = 9_223_372_036_854_775_808.0;
    if f == 0.0 {
        "0".into()
    } else if f.fract() == 0.0 && f.abs() < I64_RANGE {
        format!("{}", f as i64)
    } else {
        format!("{f:?}")
    }
}

/// The first two of `values` that a config takes as equal (see [`same_value_text`]).
fn first_equal(values: &[toml::Value]) -> Option<(&toml::Value, &toml::Value)> {
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    for (i, v) in values.iter().enumerate() {
        match seen.entry(same_value_text(v)) {
            std::collections::hash_map::Entry::Occupied(o) => return Some((&values[*o.get()], v)),
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(i);
            }
        }
    }
    None
}

/// A configuration's text up to the sign of zero (what [`first_equal`] treats alike), so
/// two combinations that build one configuration are found.
fn config_identity(config: &Config) -> String {
    same_value_text(&toml::Value::try_from(config).expect("a config serialises"))
}

/// What a job's results line says about its parameters, besides its key and seed.
#[derive(Debug, Clone, PartialEq)]
pub enum JobParams {
    /// A grid search's line: its `alpha` and `beta`.
    AlphaBeta(f64, f64),
    /// A sweep's line: its `params`.
    Params(serde_json::Map<String, serde_json::Value>),
}

/// The jobs of the search a results header's configuration text describes: what every
/// line of a results file must be one of.
#[derive(Debug, Clone)]
pub struct JobList {
    pub jobs: Vec<SweepJob>,
    /// Per combination (a job's `combo`).
    pub params: Vec<JobParams>,
    by_key: std::collections::HashMap<String, usize>,
}

impl JobList {
    /// The jobs of a sweep's or grid search's canonical text (a results header's
    /// `config`); `Ok(None)` for a text that is neither (a header written by another
    /// tool, whose jobs cannot be known), an error for one whose grid is malformed or
    /// too large.
    pub fn from_canonical(text: &str) -> Result<Option<Self>, String> {
        let spec = text
            .split_once(super::spec::BASE_MARKER)
            .map_or(text, |(s, _)| s);
        let (axes, seeds, grid_search) =
            if let Ok(g) = toml::from_str::<super::spec::GridSearchSpec>(spec) {
                let floats = |v: &[f64]| v.iter().map(|&x| toml::Value::Float(x)).collect();
                (
                    vec![
                        ("alpha".to_string(), floats(&g.alpha)),
                        ("beta".to_string(), floats(&g.beta)),
                    ],
                    g.seeds,
                    true,
                )
            } else if let Ok(f) = toml::from_str::<SweepFile>(spec) {
                let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
                for (key, values) in f.grid {
                    match values {
                        toml::Value::Array(v) if !v.is_empty() => axes.push((key, v)),
                        _ => return Err(format!("grid key {key:?} is not a non-empty array")),
                    }
                }
                (axes, f.seeds, false)
            } else {
                return Ok(None);
            };
        let mut sizes: Vec<u64> = axes.iter().map(|(_, v)| v.len() as u64).collect();
        sizes.push(seeds.len() as u64);
        crate::limits::product_at_most(
            "grid",
            &sizes,
            crate::limits::MAX_SWEEP_JOBS,
            "jobs (the values of every key × seeds)",
        )
        .map_err(|l| format!("its configuration's {}: {}", l.key, l.message))?;
        let combos = cartesian(&axes);
        let params = combos
            .iter()
            .map(|p| {
                if grid_search {
                    let f = |i: usize| p[i].1.as_float().expect("the axes are floats");
                    JobParams::AlphaBeta(f(0), f(1))
                } else {
                    JobParams::Params(params_json(p))
                }
            })
            .collect();
        let jobs = job_list(combos.iter().map(Vec::as_slice), &seeds);
        let by_key = jobs
            .iter()
            .enumerate()
            .map(|(i, j)| (j.key.clone(), i))
            .collect();
        Ok(Some(Self {
            jobs,
            params,
            by_key,
        }))
    }

    /// The job of a results line's key.
    pub fn find(&self, key: &str) -> Option<&SweepJob> {
        self.by_key.get(key).map(|&i| &self.jobs[i])
    }
}

/// The first item that appears twice in `items`.
pub fn first_repeat(items: impl Iterator<Item = String>) -> Option<String> {
    let mut seen = std::collections::HashSet::new();
    items.into_iter().find(|i| !seen.insert(i.clone()))
}

/// Every combination of the axes' values, the first axis varying slowest.
fn cartesian(axes: &[(String, Vec<toml::Value>)]) -> Vec<Vec<(String, toml::Value)>> {
    let mut out: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (key, values) in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push((key.clone(), v.clone()));
                    p
                })
            })
            .collect();
    }
    out
}
