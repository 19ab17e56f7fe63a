//! `gpomcp.Planner`: the engine's live planner behind a mutex, each call run with the
//! GIL released and its result handed back as the engine serialises it.

use std::sync::Mutex;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike2};
use pyo3::prelude::*;

use crate::convert::{to_py, value_error};
use crate::field::Field;
use crate::{load_config, with_field};

/// Posterior means and standard deviations.
type MeanStd<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A live planner: `plan()` → where to go, `observe(position, value)` → what was measured.
#[pyclass(module = "gpomcp._gpomcp", frozen)]
pub struct Planner {
    inner: Mutex<gpomcp::live::planner::Planner>,
}

impl Planner {
    fn with<T>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(
                &mut gpomcp::live::planner::Planner,
            ) -> Result<T, gpomcp::live::planner::OnlineError>
            + Send,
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
        let p = gpomcp::live::planner::Planner::new(&cfg, seed).map_err(value_error)?;
        Ok(Self {
            inner: Mutex::new(p),
        })
    }

    /// The action to take now (a dict: action, offset, cell, position, committed_steps,
    /// replanned, planning_call, simulations, planning_seconds, root, commit_tests, step).
    /// `time_budget_ms`: a new planning call's deadline (the engine checks it; `None`: the
    /// config's `planner.time_budget_ms`, if any). `robot`: a fleet's robot (required
    /// there; its teammates' latest plans are its fantasies), 0 or `None` for one robot.
    #[pyo3(signature = (time_budget_ms=None, robot=None))]
    fn plan(
        &self,
        py: Python<'_>,
        time_budget_ms: Option<f64>,
        robot: Option<u32>,
    ) -> PyResult<PyObject> {
        let plan = self.with(py, |p| p.plan_robot(robot, time_budget_ms))?;
        to_py(py, &plan)
    }

    /// Conditions the belief on `value` measured at `position` (snapped to its cell), by
    /// `robot` of a fleet (required there).
    #[pyo3(signature = (position, value, robot=None))]
    fn observe(
        &self,
        py: Python<'_>,
        position: Vec<f64>,
        value: f64,
        robot: Option<u32>,
    ) -> PyResult<PyObject> {
        let o = self.with(py, |p| p.observe_robot(robot, &position, value))?;
        to_py(py, &o)
    }

    /// Conditions the belief on `value` measured at grid cell (ix, iy, iz), by `robot` of a
    /// fleet (required there).
    #[pyo3(signature = (cell, value, robot=None))]
    fn observe_cell(
        &self,
        py: Python<'_>,
        cell: [u32; 3],
        value: f64,
        robot: Option<u32>,
    ) -> PyResult<PyObject> {
        let o = self.with(py, |p| {
            let c = p.cell_of(cell)?;
            p.observe_robot_cell(robot, c, value)
        })?;
        to_py(py, &o)
    }

    /// Robots the planner drives (`[fleet] robots`, 1 for a single robot).
    #[getter]
    fn robots(&self, py: Python<'_>) -> PyResult<u32> {
        self.with(py, |p| Ok(p.robots()))
    }

    /// Each robot's start cell (ix, iy, iz).
    #[getter]
    fn start_cells(&self, py: Python<'_>) -> PyResult<Vec<[u32; 3]>> {
        self.with(py, |p| {
            let g = p.grid();
            Ok(p.start_cells().iter().map(|&c| g.coords(c)).collect())
        })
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
