//! NetCDF (the `netcdf` crate over the system libnetcdf; cargo feature `netcdf`): one
//! variable by name, its CF coordinate variables (the variable of the same name as each
//! dimension; the last two dimensions are y and x), `_FillValue` / `missing_value` as no
//! data, and an optional leading time axis (a dimension named `time` or `t`, or whose
//! coordinate has `axis = "T"` or `units = "... since ..."`).

use std::path::Path;

use super::{Frames, LoadError, Samples};

/// A variable read with its coordinates.
struct NcVar {
    dims: Vec<String>,
    shape: Vec<usize>,
    coords: Vec<Vec<f64>>,
    values: Vec<f64>,
    fill: Vec<f64>,
    time_axis: bool,
}

fn attr_f64(a: Option<netcdf::Attribute<'_>>) -> Option<f64> {
    a.and_then(|a| a.value().ok())
        .and_then(|v| f64::try_from(v).ok())
}

fn attr_str(a: Option<netcdf::Attribute<'_>>) -> Option<String> {
    match a.and_then(|a| a.value().ok()) {
        Some(netcdf::AttributeValue::Str(s)) => Some(s),
        _ => None,
    }
}

fn read(path: &Path, variable: Option<&str>) -> Result<NcVar, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let file = netcdf::open(path).map_err(|e| bad(format!("not a readable NetCDF file: {e}")))?;
    let dim_names: Vec<String> = file.dimensions().map(|d| d.name()).collect();
    let data_vars: Vec<String> = file
        .variables()
        .filter(|v| v.dimensions().len() >= 2 && !dim_names.contains(&v.name()))
        .map(|v| v.name())
        .collect();
    let name = match variable {
        Some(n) => n.to_string(),
        None if data_vars.len() == 1 => data_vars[0].clone(),
        None => {
            return Err(bad(format!(
                "choose a variable with `variable = ...` (data variables: {})",
                data_vars.join(", ")
            )))
        }
    };
    let var = file.variable(&name).ok_or_else(|| {
        bad(format!(
            "no variable {name:?} (data variables: {})",
            data_vars.join(", ")
        ))
    })?;
    let dims: Vec<String> = var.dimensions().iter().map(|d| d.name()).collect();
    let shape: Vec<usize> = var.dimensions().iter().map(|d| d.len()).collect();
    if !(2..=3).contains(&dims.len()) {
        return Err(bad(format!(
            "variable {name:?} has dimensions {dims:?}: need (y, x), (time, y, x) or (z, y, x)"
        )));
    }
    let values: Vec<f64> = var
        .get_values::<f64, _>(..)
        .map_err(|e| bad(format!("variable {name:?}: cannot read: {e}")))?;
    let fill: Vec<f64> = [
        attr_f64(var.attribute("_FillValue")),
        attr_f64(var.attribute("missing_value")),
    ]
    .into_iter()
    .flatten()
    .collect();
    let mut coords = Vec::new();
    let mut time_axis = false;
    for (k, (d, &n)) in dims.iter().zip(&shape).enumerate() {
        let c = match file.variable(d) {
            Some(cv) if cv.dimensions().len() == 1 => {
                if k == 0 && dims.len() == 3 {
                    let units = attr_str(cv.attribute("units")).unwrap_or_default();
                    let axis = attr_str(cv.attribute("axis")).unwrap_or_default();
                    time_axis = units.contains(" since ") || axis.eq_ignore_ascii_case("T");
                }
                let c: Vec<f64> = cv
                    .get_values::<f64, _>(..)
                    .map_err(|e| bad(format!("coordinate {d:?}: cannot read: {e}")))?;
                if c.len() != n || c.iter().any(|v| !v.is_finite()) {
                    return Err(bad(format!("coordinate {d:?} is not {n} finite values")));
                }
                c
            }
            _ => (0..n).map(|i| i as f64).collect(),
        };
        coords.push(c);
    }
    if dims.len() == 3 && matches!(dims[0].to_ascii_lowercase().as_str(), "time" | "t") {
        time_axis = true;
    }
    Ok(NcVar {
        dims,
        shape,
        coords,
        values,
        fill,
        time_axis,
    })
}

/// The spacing of evenly spaced coordinates `c` (named `what`).
fn spacing(path: &Path, what: &str, c: &[f64]) -> Result<f64, LoadError> {
    let d = c[1] - c[0];
    let even = c
        .windows(2)
        .all(|w| ((w[1] - w[0]) - d).abs() <= 1e-9 * d.abs().max(1.0));
    if !(even && d > 0.0) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!("coordinate {what:?} must be increasing and evenly spaced"),
        });
    }
    Ok(d)
}

/// A (y, x) or (z, y, x) variable as samples at its coordinates; fill values and NaN are
/// no data. A variable with a time axis is an error here (it needs `time_step`).
pub fn load_netcdf(
    path: &Path,
    variable: Option<&str>,
    nodata: Option<f64>,
) -> Result<Samples, LoadError> {
    let v = read(path, variable)?;
    if v.time_axis {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "dimension {:?} is a time axis: set `time_step` for a time-varying field",
                v.dims[0]
            ),
        });
    }
    let three_d = v.dims.len() == 3;
    let (nz, ny, nx) = if three_d {
        (v.shape[0], v.shape[1], v.shape[2])
    } else {
        (1, v.shape[0], v.shape[1])
    };
    let (cz, cy, cx) = if three_d {
        (&v.coords[0], &v.coords[1], &v.coords[2])
    } else {
        (&vec![0.0], &v.coords[0], &v.coords[1])
    };
    let mut s = Samples {
        points: Vec::new(),
        values: Vec::new(),
        three_d,
    };
    let mut values = v.values.iter();
    for &z in cz.iter().take(nz) {
        for &y in cy.iter().take(ny) {
            for &x in cx.iter().take(nx) {
                let val = *values.next().expect("the shape's count of values");
                if val.is_nan() || v.fill.contains(&val) || Some(val) == nodata {
                    continue;
                }
                if !val.is_finite() {
                    return Err(LoadError::Data {
                        path: path.to_path_buf(),
                        message: format!("value {val} at ({x}, {y}, {z}) is not finite"),
                    });
                }
                s.points.push([x, y, z]);
                s.values.push(val);
            }
        }
    }
    super::checked(path, s, " with data")
}

/// A (time, y, x) variable as [`Frames`]: x and y evenly spaced with one spacing (the
/// cells), time evenly spaced (the frame interval); positions and times are shifted to
/// start at 0. Every value must be data.
pub fn load_netcdf_frames(path: &Path, variable: Option<&str>) -> Result<Frames, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let v = read(path, variable)?;
    if !(v.dims.len() == 3 && v.time_axis) {
        return Err(bad(format!(
            "a time-varying field needs a (time, y, x) variable, the dimensions are {:?}",
            v.dims
        )));
    }
    let (nt, ny, nx) = (v.shape[0], v.shape[1], v.shape[2]);
    if nt < 2 || ny < 2 || nx < 2 {
        return Err(bad(format!(
            "need at least 2 x 2 cells in 2 frames, the shape is {:?}",
            v.shape
        )));
    }
    let interval = spacing(path, &v.dims[0], &v.coords[0])?;
    let dy = spacing(path, &v.dims[1], &v.coords[1])?;
    let dx = spacing(path, &v.dims[2], &v.coords[2])?;
    if ((dx - dy) / dx).abs() > 1e-9 {
        return Err(bad(format!(
            "x and y spacings differ ({dx} vs {dy}): time-varying fields need square cells"
        )));
    }
    if let Some(k) = v
        .values
        .iter()
        .position(|x| !x.is_finite() || v.fill.contains(x))
    {
        return Err(bad(format!(
            "value {} at index {k} is no data (time-varying fields need data in every cell)",
            v.values[k]
        )));
    }
    Ok(Frames {
        nt,
        ny,
        nx,
        data: v.values,
        cell: dx,
        interval,
    })
}
