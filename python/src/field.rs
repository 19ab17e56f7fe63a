//! `gpomcp.Field`: a static ground-truth field from NumPy data. An array's cells become
//! samples through the loaders' raster code (as a `.npy` file's do), scattered samples
//! through the engine's sample type, and the grid and ground truth through
//! [`StaticField`]; the `[gp]` and `interpolation` arguments are parsed by the config's
//! own types.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use numpy::prelude::*;
use numpy::{AllowTypeChange, PyArray1, PyArrayDyn, PyArrayLike1, PyArrayLike2, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use gpomcp::config::{EnvironmentConfig, GpConfig, InterpolationKind, LoadedField};
use gpomcp::env::field::{GridSize, Interpolation, StaticField};
use gpomcp::env::loaders::raster::{raster_stack_to_samples, raster_to_samples, Georef, Raster};
use gpomcp::env::loaders::{LoadOptions, RasterOptions, Samples};
use gpomcp::env::Environment;

use crate::convert::{parse_arg, table, value_error};

/// A static ground-truth field built from NumPy data (an environment for `run` and
/// `Planner`).
#[pyclass(module = "gpomcp._gpomcp", frozen)]
pub struct Field {
    pub inner: Arc<StaticField>,
    /// What a config file would say about it (recorded in summaries).
    pub config: EnvironmentConfig,
}

/// The `gp=` argument as the config's `[gp]` table, checked as the config checks it.
fn gp_table(gp: &Bound<'_, PyDict>) -> PyResult<gpomcp::gp::Hyperparams> {
    let g: GpConfig = table("gp", gp)?;
    g.validate().map_err(value_error)?;
    Ok(g.hyperparams())
}

/// How the ground truth is interpolated: `interpolation=` with `k=` or `gp=`. A config
/// always has its `[gp]` table; here `gp=` is optional, so which arguments go together
/// is the binding's to say.
/// `None` for `"raster"` (and `"auto"`, which for an array means the raster's own
/// values and for samples means kNN: the caller resolves it as a config's data file is).
fn interpolation_of(
    interpolation: &str,
    k: usize,
    gp: Option<&Bound<'_, PyDict>>,
) -> PyResult<(InterpolationKind, Option<Interpolation>)> {
    let kind: InterpolationKind = parse_arg("interpolation", interpolation)?;
    let how = match (kind, gp) {
        (InterpolationKind::Knn, None) => Some(Interpolation::Knn { k }),
        (InterpolationKind::Gp, Some(g)) => Some(Interpolation::Gp(gp_table(g)?)),
        (InterpolationKind::Raster | InterpolationKind::Auto, None) => None,
        (InterpolationKind::Knn | InterpolationKind::Raster | InterpolationKind::Auto, Some(_)) => {
            return Err(value_error(format!(
                "gp: only used with interpolation=\"gp\" ({interpolation} takes no gp=)"
            )))
        }
        (InterpolationKind::Gp, None) => {
            return Err(value_error(
                "interpolation=\"gp\" needs gp={mean, outputscale, lengthscale, noise} (see gpomcp.fit)",
            ))
        }
    };
    Ok((kind, how))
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
    let (kind, how) = match interpolation_of(interpolation, k, gp)? {
        (kind, Some(how)) => (kind, how),
        // Scattered samples have no raster to read: "auto" means kNN, as for a CSV file.
        (InterpolationKind::Auto, None) => (InterpolationKind::Knn, Interpolation::Knn { k }),
        (_, None) => {
            return Err(value_error(
                "interpolation \"raster\" reads a grid of values (Field.from_array); samples take \"knn\" or \"gp\"",
            ))
        }
    };
    let size = cells.map_or(GridSize::CellSize(cell_size), GridSize::Counts);
    let field = py
        .allow_threads(|| StaticField::new(name, &samples, size, start, how))
        .map_err(value_error)?;
    field_of(name, field, cell_size, kind, k, cells, start)
}

/// The Python object of a built field, with what a config would say about it.
fn field_of(
    name: &str,
    field: StaticField,
    cell_size: f64,
    kind: InterpolationKind,
    k: usize,
    cells: Option<[u32; 3]>,
    start: Option<[u32; 3]>,
) -> PyResult<Field> {
    Ok(Field {
        inner: Arc::new(field),
        config: EnvironmentConfig::in_memory_field(
            PathBuf::from(format!("<{name}>")),
            cell_size,
            kind,
            k,
            cells,
            start,
        ),
    })
}

/// A 2-D array `values[iy, ix]` or a 3-D array `values[iz, iy, ix]` as the loaders'
/// rasters (one per depth layer) and their samples: cell (iz, iy, ix) at
/// `origin + (ix, iy, iz) · cell_size`, NaN cells left out. Errors name `values`.
fn array_samples(
    values: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    cell_size: f64,
    origin: Option<Vec<f64>>,
) -> PyResult<Samples> {
    // The loaders' one check of a raster's cell spacing (`raster_cell_size` in a config,
    // this argument here).
    let opts = LoadOptions {
        raster: RasterOptions {
            cell: cell_size,
            ..RasterOptions::default()
        },
        ..LoadOptions::default()
    };
    opts.validate()
        .map_err(|e| value_error(format!("cell_size: {}", e.message)))?;
    let a = values.as_array();
    let shape = a.shape().to_vec();
    let (layers, rows, cols) = match shape[..] {
        [rows, cols] => (None, rows, cols),
        [layers, rows, cols] => (Some(layers), rows, cols),
        _ => {
            return Err(value_error(format!(
                "values: need a 2-D (y, x) or 3-D (z, y, x) array, got {} dimensions {shape:?}",
                shape.len()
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
                if layers.is_some() { ", z" } else { "" }
            )))
        }
    };
    let georef = Georef {
        x0: origin[0],
        y0: origin[1],
        dx: cell_size,
        dy: cell_size,
    };
    // In the array's logical (C) order, each layer's cells are rows × cols consecutive
    // values.
    let flat: Vec<f64> = a.iter().copied().collect();
    let n = rows * cols;
    let rasters: Vec<Raster> = (0..layers.unwrap_or(1))
        .map(|l| Raster {
            rows,
            cols,
            values: flat[l * n..(l + 1) * n].to_vec(),
            georef,
            nodata: None,
        })
        .collect();
    let path = Path::new("values");
    match layers {
        None => raster_to_samples(path, &rasters[0], None),
        Some(_) => raster_stack_to_samples(path, &rasters, origin[2], cell_size, None),
    }
    .map_err(value_error)
}

/// The array as the raster interpolation reads it: cell (iz, iy, ix) at `origin + (ix,
/// iy, iz) · cell_size`, values in the array's (z, y, x) order, NaN = no data. Called after
/// [`array_samples`] has checked the array and its origin.
fn array_grid(
    values: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    cell_size: f64,
    origin: Option<Vec<f64>>,
) -> PyResult<gpomcp::env::loaders::gridded::Gridded> {
    let a = values.as_array();
    let shape = a.shape().to_vec();
    let o = origin.unwrap_or_else(|| vec![0.0; shape.len()]);
    let axis =
        |d: usize, n: usize| -> Vec<f64> { (0..n).map(|i| o[d] + i as f64 * cell_size).collect() };
    let (axes, three_d) = match shape[..] {
        [rows, cols] => ([axis(0, cols), axis(1, rows), vec![0.0]], false),
        [layers, rows, cols] => ([axis(0, cols), axis(1, rows), axis(2, layers)], true),
        _ => unreachable!("array_samples refused other shapes"),
    };
    gpomcp::env::loaders::gridded::Gridded::new(axes, a.iter().copied().collect(), three_d)
        .map_err(|e| value_error(format!("values: {e}")))
}

#[pymethods]
impl Field {
    /// A field from a 2-D array `values[iy, ix]` or a 3-D array `values[iz, iy, ix]` with
    /// `cell_size` between array cells (NaN = no data), as the `.npy` loader reads a file,
    /// and interpolated as a raster file is by default (`"auto"` = `"raster"`).
    #[staticmethod]
    #[pyo3(signature = (values, cell_size, origin=None, interpolation="auto", k=10, gp=None, grid_cell_size=None, cells=None, start=None))]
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
        // The loaders' checks of the array (finite, within range, two data cells, extent),
        // whichever interpolation reads it.
        let samples = array_samples(&values, cell_size, origin.clone())?;
        let (_, how) = interpolation_of(interpolation, k, gp)?;
        if how.is_none() {
            // "raster" (or "auto", an array being a raster): exact on the array's cells,
            // bilinear between them, as a raster file's field.
            let grid = array_grid(&values, cell_size, origin)?;
            let spacing = grid_cell_size.unwrap_or(cell_size);
            let size = cells.map_or(GridSize::CellSize(spacing), GridSize::Counts);
            let limit = gpomcp::limits::LimitsConfig::default().truth_cost();
            let field = py
                .allow_threads(|| StaticField::from_gridded("array", &grid, size, start, limit))
                .map_err(value_error)?;
            let kind = InterpolationKind::Raster;
            return field_of("array", field, spacing, kind, k, cells, start);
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
        // The loaders' checks of a file's samples (count, finite, range, extent).
        let samples =
            gpomcp::env::loaders::check_in_memory(Path::new("samples"), samples_of(&x, &y)?)
                .map_err(value_error)?;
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
        let cfg = crate::load_config(py, config)?;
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

/// Rows of `X` (2 or 3 coordinates) and `y` as the engine's samples (depth 0 in 2-D).
pub fn samples_of(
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
    let points = x
        .outer_iter()
        .map(|row| {
            let mut p = [0.0; 3];
            for j in 0..d {
                p[j] = row[j];
            }
            p
        })
        .collect();
    Ok(Samples {
        points,
        values: y.to_vec(),
        three_d: d == 3,
    })
}
