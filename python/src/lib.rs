//! `gpomcp._gpomcp`: the Python binding. Thin by design: it converts Python values to the
//! engine's types and back, releases the GIL around the engine's work, and raises every
//! engine error as a `ValueError` carrying the engine's message.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use numpy::ndarray::Dimension;
use numpy::prelude::*;
use numpy::{AllowTypeChange, PyArray1, PyArrayDyn, PyArrayLike1, PyArrayLike2, PyArrayLikeDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use gpomcp::config::{Config, EnvironmentConfig, InterpolationKind, LoadedField};
use gpomcp::env::field::{GridSize, Interpolation, StaticField};
use gpomcp::env::loaders::Samples;
use gpomcp::env::Environment;
use gpomcp::episode::EpisodeResult;
use gpomcp::gp::Hyperparams;
use gpomcp::rollout::BackendKind;
use gpomcp::runner::{run_episodes, Execution, Job, Overrides};

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A serde value as the Python object `json.loads` makes of it (floats round-trip).
fn to_py(py: Python<'_>, v: &impl serde::Serialize) -> PyResult<PyObject> {
    let text = serde_json::to_string(v).map_err(value_error)?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// A config from a path (str or os.PathLike), TOML text (a str with `=` or a newline) or
/// a dict (the TOML structure).
fn load_config(py: Python<'_>, config: &Bound<'_, PyAny>) -> PyResult<Config> {
    if let Ok(d) = config.downcast::<PyDict>() {
        let text: String = py.import("json")?.call_method1("dumps", (d,))?.extract()?;
        let name = Path::new("<config dict>");
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| value_error(format!("invalid config {}: {e}", name.display())))?;
        let toml_text = toml::to_string(&value)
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

/// A `backend=` argument; `None` (not passed) leaves the config's `backend` key in force.
fn backend_kind(name: Option<&str>) -> PyResult<Option<BackendKind>> {
    let Some(name) = name else {
        return Ok(None);
    };
    match name {
        "auto" => Ok(Some(BackendKind::Auto)),
        "cpu" => Ok(Some(BackendKind::Cpu)),
        "gpu" => Ok(Some(BackendKind::Gpu)),
        other => Err(value_error(format!(
            "backend {other:?}: expected \"auto\", \"cpu\" or \"gpu\""
        ))),
    }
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
    if seeds.is_empty() {
        return Err(value_error("seeds: need at least one seed"));
    }
    let over = Overrides {
        backend: backend_kind(backend)?,
        precision: None,
        threads,
    };
    let scenario = cfg.build().map_err(value_error)?;
    let exec = Execution::for_scenario(&scenario, over).map_err(value_error)?;
    let results: Vec<EpisodeResult> = py
        .allow_threads(|| -> Result<_, String> {
            let jobs: Vec<Job> = seeds
                .iter()
                .map(|&seed| Job {
                    scenario: &scenario,
                    seed,
                })
                .collect();
            run_episodes(&jobs, exec, |_, _| {}, |_, _| {})
                .map(|ran| ran.results)
                .map_err(|e| e.to_string())
        })
        .map_err(value_error)?;
    results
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

/// GP hyperparameters from a dict with the keys of a config's `[gp]` table.
fn hyperparams(gp: &Bound<'_, PyDict>) -> PyResult<Hyperparams> {
    let get = |k: &str| -> PyResult<Option<Bound<'_, PyAny>>> { gp.get_item(k) };
    for key in gp.keys() {
        let k: String = key.extract()?;
        if ![
            "mean",
            "outputscale",
            "lengthscale",
            "lengthscales",
            "noise",
        ]
        .contains(&k.as_str())
        {
            return Err(value_error(format!(
                "gp: unknown key `{k}` (expected mean, outputscale, lengthscale or lengthscales, noise)"
            )));
        }
    }
    let num = |k: &str| -> PyResult<f64> {
        get(k)?
            .ok_or_else(|| value_error(format!("gp: missing key `{k}`")))?
            .extract()
    };
    let lengthscales = match (get("lengthscale")?, get("lengthscales")?) {
        (Some(l), None) => [l.extract::<f64>()?; 3],
        (None, Some(l)) => l.extract::<[f64; 3]>()?,
        _ => {
            return Err(value_error(
                "gp: give exactly one of `lengthscale` and `lengthscales`",
            ))
        }
    };
    let h = Hyperparams {
        mean: num("mean")?,
        outputscale: num("outputscale")?,
        lengthscales,
        noise: num("noise")?,
    };
    h.validate().map_err(|e| value_error(format!("gp: {e}")))?;
    Ok(h)
}

/// A static ground-truth field built from NumPy data (an environment for `run` and
/// `Planner`).
#[pyclass(module = "gpomcp._gpomcp", frozen)]
struct Field {
    inner: Arc<StaticField>,
    /// What a config file would say about it (recorded in summaries).
    config: EnvironmentConfig,
}

/// Builds a field from samples with the engine's own field builder.
#[allow(clippy::too_many_arguments)]
fn build_field(
    py: Python<'_>,
    name: &str,
    samples: Samples,
    cell_size: f64,
    cells: Option<[u32; 3]>,
    start: Option<[u32; 3]>,
    interpolation: &str,
    k: usize,
    gp: Option<&Bound<'_, PyDict>>,
) -> PyResult<Field> {
    let (kind, how) = match (interpolation, gp) {
        ("knn", None) => (InterpolationKind::Knn, Interpolation::Knn { k }),
        ("knn", Some(_)) => {
            return Err(value_error(
                "gp: only used with interpolation=\"gp\" (knn takes k)",
            ))
        }
        ("gp", Some(g)) => (InterpolationKind::Gp, Interpolation::Gp(hyperparams(g)?)),
        ("gp", None) => {
            return Err(value_error(
                "interpolation=\"gp\" needs gp={mean, outputscale, lengthscale, noise} (see gpomcp.fit)",
            ))
        }
        (other, _) => {
            return Err(value_error(format!(
                "interpolation {other:?}: expected \"knn\" or \"gp\""
            )))
        }
    };
    let size = match cells {
        Some(c) => GridSize::Counts(c),
        None => GridSize::CellSize(cell_size),
    };
    let field = py
        .allow_threads(|| StaticField::new(name, &samples, size, start, how))
        .map_err(value_error)?;
    Ok(Field {
        inner: Arc::new(field),
        config: EnvironmentConfig::Field {
            data: PathBuf::from(format!("<{name}>")),
            cell_size,
            interpolation: kind,
            k,
            columns: Default::default(),
            format: Default::default(),
            nodata: None,
            npz_array: None,
            time_step: None,
            frame_interval: None,
            variable: None,
            mission_steps: None,
            raster_cell_size: None,
            cells,
            start,
        },
    })
}

#[pymethods]
impl Field {
    /// A field from a 2-D array `values[iy, ix]` or a 3-D array `values[iz, iy, ix]` with
    /// `cell_size` between array cells (NaN = no data), as the `.npy` loader reads a file.
    #[staticmethod]
    #[pyo3(signature = (values, cell_size, origin=None, interpolation="knn", k=10, gp=None, grid_cell_size=None, cells=None, start=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_array(
        py: Python<'_>,
        values: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        cell_size: f64,
        origin: Option<Vec<f64>>,
        interpolation: &str,
        k: usize,
        gp: Option<&Bound<'_, PyDict>>,
        grid_cell_size: Option<f64>,
        cells: Option<[u32; 3]>,
        start: Option<[u32; 3]>,
    ) -> PyResult<Self> {
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(value_error(format!(
                "cell_size must be finite and > 0, got {cell_size}"
            )));
        }
        let a = values.as_array();
        let shape = a.shape().to_vec();
        let three_d = match shape.len() {
            2 => false,
            3 => true,
            n => {
                return Err(value_error(format!(
                    "values: need a 2-D (y, x) or 3-D (z, y, x) array, got {n} dimensions {shape:?}"
                )))
            }
        };
        let origin = match origin {
            None => [0.0; 3],
            Some(o) if o.len() == shape.len() && o.iter().all(|v| v.is_finite()) => {
                let mut out = [0.0; 3];
                out[..o.len()].copy_from_slice(&o);
                out
            }
            Some(o) => {
                return Err(value_error(format!(
                    "origin: need {} finite coordinates (x, y{}), got {o:?}",
                    shape.len(),
                    if three_d { ", z" } else { "" }
                )))
            }
        };
        let (nz, ny, nx) = if three_d {
            (shape[0], shape[1], shape[2])
        } else {
            (1, shape[0], shape[1])
        };
        let mut points = Vec::new();
        let mut vals = Vec::new();
        for (idx, &v) in a.indexed_iter() {
            let (iz, iy, ix) = if three_d {
                (idx[0], idx[1], idx[2])
            } else {
                (0, idx[0], idx[1])
            };
            if v.is_nan() {
                continue;
            }
            if !v.is_finite() {
                return Err(value_error(format!(
                    "values{:?}: {v} is not finite (NaN marks no data)",
                    idx.slice()
                )));
            }
            points.push([
                origin[0] + ix as f64 * cell_size,
                origin[1] + iy as f64 * cell_size,
                origin[2] + iz as f64 * cell_size,
            ]);
            vals.push(v);
        }
        if vals.len() < 2 {
            return Err(value_error(format!(
                "values: need at least 2 cells with data (NaN is no data), found {} of {}",
                vals.len(),
                nx * ny * nz
            )));
        }
        let samples = Samples {
            points,
            values: vals,
            three_d,
        };
        let (lo, hi) = samples.bounds();
        if (0..3).all(|d| hi[d] == lo[d]) {
            return Err(value_error(
                "values: the cells with data are all at one point",
            ));
        }
        build_field(
            py,
            "array",
            samples,
            grid_cell_size.unwrap_or(cell_size),
            cells,
            start,
            interpolation,
            k,
            gp,
        )
    }

    /// A field from scattered samples: `X` of shape (n, 2) (x, y) or (n, 3) (x, y, depth)
    /// and `y` of shape (n,).
    #[staticmethod]
    #[pyo3(signature = (x, y, cell_size=3.0, interpolation="knn", k=10, gp=None, cells=None, start=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_samples(
        py: Python<'_>,
        x: PyArrayLike2<'_, f64, AllowTypeChange>,
        y: PyArrayLike1<'_, f64, AllowTypeChange>,
        cell_size: f64,
        interpolation: &str,
        k: usize,
        gp: Option<&Bound<'_, PyDict>>,
        cells: Option<[u32; 3]>,
        start: Option<[u32; 3]>,
    ) -> PyResult<Self> {
        let samples = samples_of(&x, &y)?;
        if samples.len() < 2 {
            return Err(value_error(format!(
                "need at least 2 samples, got {}",
                samples.len()
            )));
        }
        let (lo, hi) = samples.bounds();
        if (0..3).all(|d| hi[d] == lo[d]) {
            return Err(value_error("the samples are all at one point"));
        }
        build_field(
            py,
            "samples",
            samples,
            cell_size,
            cells,
            start,
            interpolation,
            k,
            gp,
        )
    }

    /// The field of a `kind = "field"` config.
    #[staticmethod]
    fn from_config(py: Python<'_>, config: &Bound<'_, PyAny>) -> PyResult<Self> {
        let cfg = load_config(py, config)?;
        match cfg.field {
            Some(LoadedField(f)) => Ok(Field {
                inner: f,
                config: cfg.environment,
            }),
            None => Err(value_error(
                "the config's environment is not a field (kind = \"field\")",
            )),
        }
    }

    /// Cells per axis (x, y, third axis).
    #[getter]
    fn dims(&self) -> [u32; 3] {
        self.inner.grid().dims
    }

    /// Coordinates of cell (0, 0, 0).
    #[getter]
    fn origin(&self) -> [f64; 3] {
        self.inner.grid().origin
    }

    /// Distance between neighbouring cells per axis.
    #[getter]
    fn step(&self) -> [f64; 3] {
        self.inner.grid().step
    }

    /// The start cell (ix, iy, iz).
    #[getter]
    fn start(&self) -> [u32; 3] {
        let g = self.inner.grid();
        g.coords(self.inner.start())
    }

    /// The ground truth of every cell: `[iy, ix]` for a 2-D field, `[iz, iy, ix]` for 3-D.
    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let g = self.inner.grid();
        let v: Vec<f64> = (0..g.num_cells() as u32)
            .map(|c| self.inner.truth(c))
            .collect();
        let [nx, ny, nz] = g.dims.map(|d| d as usize);
        let shape: Vec<usize> = if nz == 1 && g.actions.len() == 5 {
            vec![ny, nx]
        } else {
            vec![nz, ny, nx]
        };
        PyArray1::from_vec(py, v).reshape(shape)
    }

    fn __repr__(&self) -> String {
        let g = self.inner.grid();
        format!(
            "Field(dims={:?}, origin={:?}, step={:?})",
            g.dims, g.origin, g.step
        )
    }
}

fn samples_of(
    x: &PyArrayLike2<'_, f64, AllowTypeChange>,
    y: &PyArrayLike1<'_, f64, AllowTypeChange>,
) -> PyResult<Samples> {
    let x = x.as_array();
    let y = y.as_array();
    let (n, d) = x.dim();
    if d != 2 && d != 3 {
        return Err(value_error(format!(
            "X: need shape (n, 2) or (n, 3), got ({n}, {d})"
        )));
    }
    if y.len() != n {
        return Err(value_error(format!(
            "y: need {n} values (one per row of X), got {}",
            y.len()
        )));
    }
    let mut points = Vec::with_capacity(n);
    for (i, row) in x.outer_iter().enumerate() {
        if row.iter().any(|v| !v.is_finite()) || !y[i].is_finite() {
            return Err(value_error(format!("sample {i} is not finite")));
        }
        let mut p = [0.0; 3];
        for j in 0..d {
            p[j] = row[j];
        }
        points.push(p);
    }
    Ok(Samples {
        points,
        values: y.to_vec(),
        three_d: d == 3,
    })
}

/// Fits GP hyperparameters by maximum marginal likelihood; returns a dict to use as a
/// config's `gp` table.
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
    let h = r.hyperparams;
    let d = PyDict::new(py);
    d.set_item("mean", h.mean)?;
    d.set_item("outputscale", h.outputscale)?;
    if per_dimension {
        d.set_item("lengthscales", h.lengthscales.to_vec())?;
    } else {
        d.set_item("lengthscale", h.lengthscales[0])?;
    }
    d.set_item("noise", h.noise)?;
    Ok(d.into_any().unbind())
}

/// Posterior means and standard deviations.
type MeanStd<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A live planner: `plan()` → where to go, `observe(position, value)` → what was measured.
#[pyclass(module = "gpomcp._gpomcp", frozen)]
struct Planner {
    inner: Mutex<gpomcp::online::Planner>,
}

impl Planner {
    fn with<T>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut gpomcp::online::Planner) -> Result<T, gpomcp::online::OnlineError> + Send,
    ) -> PyResult<T>
    where
        T: Send,
    {
        py.allow_threads(|| {
            let mut p = self
                .inner
                .lock()
                .map_err(|_| "planner poisoned".to_string())?;
            f(&mut p).map_err(|e| e.to_string())
        })
        .map_err(value_error)
    }
}

#[pymethods]
impl Planner {
    #[new]
    #[pyo3(signature = (config, seed=None, field=None))]
    fn new(
        py: Python<'_>,
        config: &Bound<'_, PyAny>,
        seed: Option<u64>,
        field: Option<PyRef<'_, Field>>,
    ) -> PyResult<Self> {
        let cfg = with_field(load_config(py, config)?, field.as_deref());
        let seed = seed.unwrap_or(cfg.seed);
        let p = gpomcp::online::Planner::new(&cfg, seed).map_err(value_error)?;
        Ok(Self {
            inner: Mutex::new(p),
        })
    }

    /// The action to take now (a dict: action, offset, cell, position, committed_steps,
    /// replanned, planning_call, simulations, planning_seconds, root, commit_tests, step).
    fn plan(&self, py: Python<'_>) -> PyResult<PyObject> {
        let plan = self.with(py, |p| p.plan())?;
        to_py(py, &plan)
    }

    /// Conditions the belief on `value` measured at `position` (snapped to its cell).
    fn observe(&self, py: Python<'_>, position: Vec<f64>, value: f64) -> PyResult<PyObject> {
        let o = self.with(py, |p| p.observe(&position, value))?;
        to_py(py, &o)
    }

    /// Conditions the belief on `value` measured at grid cell (ix, iy, iz).
    fn observe_cell(&self, py: Python<'_>, cell: [u32; 3], value: f64) -> PyResult<PyObject> {
        let o = self.with(py, |p| {
            let c = p.cell_of(cell)?;
            p.observe_cell(c, value)
        })?;
        to_py(py, &o)
    }

    /// Posterior mean and predictive std at each position's cell: `positions` of shape
    /// (n, 3), or (n, 2) on a 2-D grid.
    fn belief<'py>(
        &self,
        py: Python<'py>,
        positions: PyArrayLike2<'py, f64, AllowTypeChange>,
    ) -> PyResult<MeanStd<'py>> {
        let rows: Vec<Vec<f64>> = positions
            .as_array()
            .outer_iter()
            .map(|r| r.to_vec())
            .collect();
        let (mean, std) = self.with(py, |p| p.belief(&rows))?;
        Ok((PyArray1::from_vec(py, mean), PyArray1::from_vec(py, std)))
    }

    /// Starts over with an empty belief (and optionally a new rollout seed).
    #[pyo3(signature = (seed=None))]
    fn reset(&self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        self.with(py, |p| {
            let s = seed.unwrap_or(p.seed());
            p.reset(s)
        })
    }

    /// The environment's ground truth at `position`'s cell (for simulated robots).
    fn truth(&self, py: Python<'_>, position: Vec<f64>) -> PyResult<f64> {
        self.with(py, |p| Ok(p.truth(p.cell_at(&position)?)))
    }

    /// Every sample so far, as the rows of steps.csv.
    fn records(&self, py: Python<'_>) -> PyResult<PyObject> {
        let r = self.with(py, |p| Ok(p.records().to_vec()))?;
        to_py(py, &r)
    }

    /// The environment's start position (centre of its start cell).
    #[getter]
    fn start_position(&self, py: Python<'_>) -> PyResult<[f64; 3]> {
        self.with(py, |p| Ok(p.grid().point(p.start_cell())))
    }

    /// The grid: dims, origin, step, actions.
    #[getter]
    fn grid(&self, py: Python<'_>) -> PyResult<PyObject> {
        let g = self.with(py, |p| Ok(p.grid().clone()))?;
        // Through a JSON value, whose keys are sorted: the dict's key order stays as it was.
        to_py(py, &serde_json::json!(g))
    }

    /// Steps of budget left (samples still to take, plus one).
    #[getter]
    fn budget(&self, py: Python<'_>) -> PyResult<u32> {
        self.with(py, |p| Ok(p.budget()))
    }

    /// The rollout seed.
    #[getter]
    fn seed(&self, py: Python<'_>) -> PyResult<u64> {
        self.with(py, |p| Ok(p.seed()))
    }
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
    let backend = backend_kind(backend)?;
    let search = gpomcp::experiment::sweep::Sweep::from_path(&config).map_err(value_error)?;
    let exec = Execution::resolve(
        search.base.backend,
        search.base.gpu_precision,
        Overrides {
            backend,
            precision: None,
            threads,
        },
    )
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
