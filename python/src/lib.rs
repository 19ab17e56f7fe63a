//! `gpomcp._gpomcp`: the Python binding. Thin by design: it converts Python values to the
//! engine's types and back (`convert.rs`), releases the GIL around the engine's work, and
//! raises every engine error as a `ValueError` carrying the engine's message. What it
//! checks, the engine checks: configs, `[gp]` tables and argument names are parsed by the
//! config's own types, arrays become samples through the loaders (`field.rs`), and runs go
//! through the library's seed runner and execution settings.

mod convert;
mod field;
mod planner;

use std::path::{Path, PathBuf};

use numpy::{AllowTypeChange, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use gpomcp::config::{Config, GpConfig, LoadedField};
use gpomcp::experiment::seeds::{run_seeds, Layout};
use gpomcp::rollout::BackendKind;
use gpomcp::runner::{Execution, Overrides};

use convert::{parse_arg, to_py, toml_value, value_error};
use field::{samples_of, Field};
use planner::Planner;

/// A config from a path (str or os.PathLike), TOML text (a str with `=` or a newline) or
/// a dict (the TOML structure).
fn load_config(py: Python<'_>, config: &Bound<'_, PyAny>) -> PyResult<Config> {
    if let Ok(d) = config.downcast::<PyDict>() {
        let name = Path::new("<config dict>");
        let toml_text = toml::to_string(&toml_value(d.as_any(), "")?)
            .map_err(|e| value_error(format!("invalid config {}: {e}", name.display())))?;
        return py
            .allow_threads(|| Config::from_toml(&toml_text, name))
            .map_err(value_error);
    }
    if let Ok(s) = config.downcast::<PyString>() {
        let s = s.to_cow()?.into_owned();
        if s.contains('=') || s.contains('\n') {
            return py
                .allow_threads(|| Config::from_toml(&s, Path::new("<config string>")))
                .map_err(value_error);
        }
        return py
            .allow_threads(|| Config::from_path(Path::new(&s)))
            .map_err(value_error);
    }
    match config.extract::<PathBuf>() {
        Ok(p) => py
            .allow_threads(|| Config::from_path(&p))
            .map_err(value_error),
        Err(_) => Err(value_error(format!(
            "config must be a path, TOML text or a dict, got {}",
            config.get_type().name()?
        ))),
    }
}

/// The config with `field` as its environment.
fn with_field(mut cfg: Config, field: Option<&Field>) -> Config {
    if let Some(f) = field {
        cfg.environment = f.config.clone();
        cfg.field = Some(LoadedField(f.inner.clone()));
    }
    cfg
}

/// The caller's choices: `backend=` by [`BackendKind`]'s own names (`None`, not passed,
/// leaves the config's `backend` key in force) and `threads=`, which
/// [`Execution::resolve`] checks against the limit as for `--threads`.
fn overrides(backend: Option<&str>, threads: usize) -> PyResult<Overrides> {
    Ok(Overrides {
        backend: backend
            .map(|b| parse_arg::<BackendKind>("backend", b))
            .transpose()?,
        precision: None,
        threads,
    })
}

/// Runs one episode per seed, as `gpomcp run` does (CPU: independent episodes in
/// parallel, one single-thread backend each; GPU: all seeds in lockstep), and returns each
/// episode's summary.json as a dict (with its per-step records when `records=True`).
#[pyfunction]
#[pyo3(signature = (config, seeds=None, backend=None, threads=0, field=None, records=false))]
fn run(
    py: Python<'_>,
    config: &Bound<'_, PyAny>,
    seeds: Option<Vec<u64>>,
    backend: Option<&str>,
    threads: usize,
    field: Option<PyRef<'_, Field>>,
    records: bool,
) -> PyResult<Vec<PyObject>> {
    let cfg = with_field(load_config(py, config)?, field.as_deref());
    let seeds = seeds.unwrap_or_else(|| (0..5).collect());
    // The engine runs an empty list as no episodes; the CLI's `--seeds` refuses an empty
    // range, and so does this argument.
    if seeds.is_empty() {
        return Err(value_error("seeds: need at least one seed"));
    }
    let over = overrides(backend, threads)?;
    let scenario = cfg.build().map_err(value_error)?;
    let exec = Execution::for_scenario(&scenario, over).map_err(value_error)?;
    let outcome = py
        .allow_threads(|| {
            run_seeds(
                &scenario,
                &seeds,
                Vec::new(),
                exec,
                Layout::InMemory,
                |_| {},
            )
            .map_err(|e| e.to_string())
        })
        .map_err(value_error)?;
    outcome
        .results
        .iter()
        .map(|r| {
            let d = to_py(py, &r.summary)?;
            if records {
                d.bind(py).set_item("records", to_py(py, &r.records)?)?;
            }
            Ok(d)
        })
        .collect()
}

/// Fits GP hyperparameters by maximum marginal likelihood; returns the `[gp]` table
/// `gpomcp fit` prints, as a dict to use as a config's `gp` table.
#[pyfunction]
#[pyo3(signature = (x, y, per_dimension=false))]
fn fit(
    py: Python<'_>,
    x: PyArrayLike2<'_, f64, AllowTypeChange>,
    y: PyArrayLike1<'_, f64, AllowTypeChange>,
    per_dimension: bool,
) -> PyResult<PyObject> {
    let s = samples_of(&x, &y)?;
    let opts = gpomcp::gp::fit::FitOptions {
        per_dimension,
        ..Default::default()
    };
    let r = py
        .allow_threads(|| gpomcp::gp::fit::fit(&s.points, &s.values, opts))
        .map_err(value_error)?;
    to_py(
        py,
        &GpConfig::from_hyperparams(&r.hyperparams, per_dimension),
    )
}

/// Runs a sweep file (`gpomcp sweep`: a `base` config, `seeds` and a `[grid]` of dotted
/// keys) into `out` — the same crash-safe `results.jsonl`, resumable and shardable — and
/// returns every finished episode's result line (the shard's, earlier runs' included) as
/// a dict, in job order.
#[pyfunction]
#[pyo3(signature = (config, out, resume=false, shard=None, backend=None, threads=0))]
fn sweep(
    py: Python<'_>,
    config: PathBuf,
    out: PathBuf,
    resume: bool,
    shard: Option<String>,
    backend: Option<&str>,
    threads: usize,
) -> PyResult<Vec<PyObject>> {
    use gpomcp::experiment::grid::Shard;
    let over = overrides(backend, threads)?;
    let search = gpomcp::experiment::sweep::Sweep::from_path(&config).map_err(value_error)?;
    let exec = Execution::resolve(search.base.backend, search.base.gpu_precision, over)
        .map_err(value_error)?;
    let shard = match shard {
        Some(s) => Shard::parse(&s).map_err(value_error)?,
        None => Shard::ALL,
    };
    let outcome = py
        .allow_threads(|| {
            gpomcp::experiment::run::run_sweep(&search, shard, &out, resume, exec, || {})
        })
        .map_err(value_error)?;
    outcome.episodes.iter().map(|e| to_py(py, e)).collect()
}

#[pymodule]
fn _gpomcp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_class::<Planner>()?;
    m.add_class::<Field>()?;
    Ok(())
}
