//! The figures of an output directory (`gpomcp plot DIR`): a grid search's allocation
//! curves and ranked results (Fig. 2), a sweep's metric-vs-key plots, and an experiment's
//! reward, rollouts and trajectories (Figs. 3–4).

use std::path::{Path, PathBuf};

use super::jsonl::EpisodeLine;
use super::plot::PlotError;
use super::results_file::{load, ResultsError};
use super::seeds::seed_dir;
use crate::config::{Config, ConfigError};

/// Errors of drawing a directory's figures.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("{path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error(
        "{0}: neither a grid search (results.jsonl) nor an experiment (CONFIG/seed-0/steps.csv)"
    )]
    Nothing(PathBuf),
    #[error("{0}: a sweep with no numeric key to plot against")]
    NoNumericKey(PathBuf),
}

fn read_error(path: &Path, message: impl std::fmt::Display) -> FigureError {
    FigureError::Read {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Reads one column of a CSV file as numbers.
pub fn csv_column(path: &Path, column: &str) -> Result<Vec<f64>, FigureError> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| read_error(path, e))?;
    let idx = rdr
        .headers()
        .map_err(|e| read_error(path, e))?
        .iter()
        .position(|h| h == column)
        .ok_or_else(|| read_error(path, format!("no column {column:?}")))?;
    let mut out = Vec::new();
    for (line, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| read_error(path, format!("line {}: {e}", line + 2)))?;
        // "inf" and "NaN" parse, but no figure can draw them.
        let v = rec
            .get(idx)
            .and_then(|t| t.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                read_error(
                    path,
                    format!(
                        "line {}: column {column:?} is not a finite number",
                        line + 2
                    ),
                )
            })?;
        out.push(v);
    }
    Ok(out)
}

/// Draws every figure `dir` holds data for and returns the files written.
pub fn plot_dir(dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let mut made = Vec::new();
    let results = dir.join("results.jsonl");
    if results.exists() {
        let loaded = load(&results)?;
        // A sweep's figures need no base config (whose field data, for a lake, lies
        // relative to the sweep file, not to the results).
        if loaded.episodes.iter().any(|e| e.params.is_some()) {
            return plot_sweep(dir, &loaded.episodes);
        }
        let base_text = loaded
            .header
            .config
            .split_once(super::grid::BASE_MARKER)
            .map(|(_, b)| b.to_string())
            .ok_or_else(|| {
                read_error(&results, "the results header holds no base configuration")
            })?;
        let base = Config::from_toml(&base_text, &results)?;
        let steps = base.episode.steps;
        let total = base.episode.total_simulations;
        let actions = base.build()?.env.grid().num_actions();
        let mut curves: Vec<(f64, f64)> = Vec::new();
        for e in &loaded.episodes {
            let curve = (e.alpha.unwrap_or(f64::NAN), e.beta.unwrap_or(f64::NAN));
            if !curves.contains(&curve) {
                curves.push(curve);
            }
        }
        let p = dir.join("fig2a-curves.svg");
        super::plot::allocation_curves(&p, &curves, steps, total, actions)?;
        made.push(p);
        let ranked = super::grid::rank_curves(&loaded.episodes);
        let p = dir.join("fig2b-grid.svg");
        super::plot::grid_results(&p, &ranked, 3, steps, total, actions)?;
        made.push(p);
    }
    made.extend(plot_experiment(dir)?);
    if made.is_empty() {
        return Err(FigureError::Nothing(dir.to_path_buf()));
    }
    Ok(made)
}

/// An experiment directory's figures: one subdirectory per config with seed-N/steps.csv.
fn plot_experiment(dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let mut made = Vec::new();
    let mut methods: Vec<(String, PathBuf)> = std::fs::read_dir(dir)
        .map_err(|e| read_error(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| seed_dir(p, 0).join("steps.csv").exists())
        .map(|p| {
            (
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned(),
                p,
            )
        })
        .collect();
    methods.sort();
    if methods.is_empty() {
        return Ok(made);
    }
    let mut reward = Vec::new();
    let mut rollouts = Vec::new();
    for (name, p) in &methods {
        let mut rs = Vec::new();
        let mut ro = Vec::new();
        let mut seeds: Vec<PathBuf> = std::fs::read_dir(p)
            .map_err(|e| read_error(p, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.path().join("steps.csv"))
            .filter(|p| p.exists())
            .collect();
        seeds.sort();
        for s in seeds {
            rs.push(fleet_total(&s, csv_column(&s, "accumulated_reward")?)?);
            ro.push(fleet_total(&s, csv_column(&s, "total_simulations")?)?);
        }
        reward.push((name.clone(), rs));
        rollouts.push((name.clone(), ro));
    }
    let p = dir.join("reward.svg");
    super::plot::band(
        &p,
        "Accumulated reward (mean ± std over seeds)",
        "accumulated reward",
        &reward,
    )?;
    made.push(p);
    // The file keeps its first name; what it plots is the `total_simulations` column.
    let p = dir.join("rollouts.svg");
    super::plot::band(
        &p,
        "Simulations used (mean ± std over seeds)",
        "simulations",
        &rollouts,
    )?;
    made.push(p);
    // Trajectories of seed 0 over the field's maximum over time (the bump's track):
    // drawn for the dynamic function only, whose field is known without its data.
    let summary0 = seed_dir(&methods[0].1, 0).join("summary.json");
    if environment_of(&summary0)?.as_deref() == Some("dynamic") {
        let env = dynamic_of(&summary0);
        let field = crate::env::dynamic::max_over_time(&*env);
        let g = env.grid();
        let blocked: Vec<Vec<bool>> = (0..g.dims[1])
            .map(|iy| {
                (0..g.dims[0])
                    .map(|ix| g.is_blocked(g.cell([ix, iy, 0])))
                    .collect()
            })
            .collect();
        let mut panels = Vec::new();
        for (name, p) in &methods {
            let steps = seed_dir(p, 0).join("steps.csv");
            let xs = csv_column(&steps, "ix")?;
            let ys = csv_column(&steps, "iy")?;
            // A fleet's rows (a `robot` column): one path per robot.
            let robots = robot_column(&steps)?.unwrap_or_else(|| vec![0.0; xs.len()]);
            let mut paths: Vec<Vec<(u32, u32)>> = Vec::new();
            for ((&x, &y), &r) in xs.iter().zip(&ys).zip(&robots) {
                let r = r as usize;
                if paths.len() <= r {
                    paths.resize_with(r + 1, Vec::new);
                }
                paths[r].push((x as u32, y as u32));
            }
            panels.push((format!("{name}, seed 0"), paths));
        }
        let p = dir.join("trajectories.svg");
        super::plot::trajectories(&p, &field, &blocked, &panels)?;
        made.push(p);
    }
    Ok(made)
}

/// A steps.csv's `robot` column, if it has one (a fleet's).
fn robot_column(path: &Path) -> Result<Option<Vec<f64>>, FigureError> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| read_error(path, e))?;
    let has = rdr
        .headers()
        .map_err(|e| read_error(path, e))?
        .iter()
        .any(|h| h == "robot");
    has.then(|| csv_column(path, "robot")).transpose()
}

/// A per-row column of `path` as one value per step: as it is for one robot; for a fleet
/// (one row per robot per step, robot order) the sum over the robots of each step.
fn fleet_total(path: &Path, values: Vec<f64>) -> Result<Vec<f64>, FigureError> {
    let Some(robots) = robot_column(path)? else {
        return Ok(values);
    };
    let n = robots.iter().fold(0.0f64, |a, &b| a.max(b)) as usize + 1;
    Ok(values.chunks(n).map(|c| c.iter().sum()).collect())
}

/// The dynamic function as the episode of `summary` (a summary.json) ran it: with the
/// obstacles its config names (recorded as an absolute path), or without any where that
/// config no longer loads (a file since moved), so the figure is still drawn.
fn dynamic_of(summary: &Path) -> std::sync::Arc<dyn crate::env::Environment> {
    let cfg = std::fs::read_to_string(summary)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("config")?.as_str().map(str::to_string))
        .and_then(|c| Config::from_toml(&c, summary).ok());
    match cfg.and_then(|c| c.environment()) {
        Some(env) => env,
        None => std::sync::Arc::new(crate::env::dynamic::DynamicFunction::new()),
    }
}

/// The `environment` an episode's summary.json names (`None` without the file).
fn environment_of(summary: &Path) -> Result<Option<String>, FigureError> {
    let text = match std::fs::read_to_string(summary) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(read_error(summary, e)),
    };
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| read_error(summary, e))?;
    Ok(v.get("environment")
        .and_then(|e| e.as_str())
        .map(str::to_string))
}

/// A per-episode figure of a results line.
type Metric = fn(&EpisodeLine) -> Option<f64>;

/// A sweep's figures: the final accumulated reward and the map RMSE against each swept
/// key with a numeric value (mean ± std over seeds and the other keys' values).
fn plot_sweep(dir: &Path, episodes: &[EpisodeLine]) -> Result<Vec<PathBuf>, FigureError> {
    use super::sweep::marginal;
    let keys: Vec<String> = episodes
        .iter()
        .find_map(|e| e.params.as_ref())
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    let mut made = Vec::new();
    for key in &keys {
        let slug: String = key
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        let metrics: [(&str, &str, Metric); 2] = [
            ("reward", "accumulated reward", |e| {
                Some(e.accumulated_reward)
            }),
            ("map-rmse", "map RMSE", |e| e.map_rmse),
        ];
        for (name, desc, metric) in metrics {
            let points = marginal(episodes, key, metric);
            if points.len() < 2 {
                continue; // non-numeric values, or nothing to draw a line through
            }
            let p = dir.join(format!("sweep-{slug}-{name}.svg"));
            super::plot::metric_vs_key(&p, key, desc, &points)?;
            made.push(p);
        }
    }
    if made.is_empty() {
        return Err(FigureError::NoNumericKey(dir.to_path_buf()));
    }
    Ok(made)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_column_reads_numbers_and_names_bad_lines() {
        let dir = std::env::temp_dir().join(format!("gpomcp-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        std::fs::write(&p, "step,x\n0,1.5\n1,-2\n").unwrap();
        assert_eq!(csv_column(&p, "x").unwrap(), vec![1.5, -2.0]);
        let e = csv_column(&p, "y").unwrap_err().to_string();
        assert!(e.contains("no column \"y\""), "{e}");
        std::fs::write(&p, "step,x\n0,1.5\n1,abc\n").unwrap();
        let e = csv_column(&p, "x").unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
        std::fs::write(dir.join("summary.json"), r#"{"environment": "dynamic"}"#).unwrap();
        assert_eq!(
            environment_of(&dir.join("summary.json"))
                .unwrap()
                .as_deref(),
            Some("dynamic")
        );
        assert_eq!(environment_of(&dir.join("none.json")).unwrap(), None);
        let e = plot_dir(&dir).unwrap_err();
        assert!(matches!(e, FigureError::Nothing(_)), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
