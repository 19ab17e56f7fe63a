//! NetCDF (the `netcdf` crate over the system libnetcdf; cargo feature `netcdf`): one
//! variable by name, its CF coordinate variables (the variable of the same name as each
//! dimension; the last two dimensions are y and x), and an optional leading time axis (a
//! dimension named `time` or `t`, or whose coordinate has `axis = "T"` or
//! `units = "... since ..."`).
//!
//! Values are decoded as the CF conventions say (and as xarray's `mask_and_scale` does): a
//! stored value equal to `_FillValue` or to one of `missing_value`'s, or outside
//! `valid_range` / `valid_min` / `valid_max`, is no data; the others are unpacked to
//! `stored × scale_factor + add_offset`. Fill values and valid ranges are compared with
//! the stored (packed) numbers, as CF defines them; a user's `nodata` with the unpacked
//! ones (the numbers the field means).

use std::path::Path;

use super::{Frames, Gridded, LoadError, Samples};

/// A variable read with its coordinates.
struct NcVar {
    dims: Vec<String>,
    shape: Vec<usize>,
    coords: Vec<Vec<f64>>,
    /// Decoded values; no data is NaN.
    values: Vec<f64>,
    time_axis: bool,
}

/// Every number of a numeric attribute (a scalar or a list).
fn attr_f64s(a: Option<netcdf::Attribute<'_>>) -> Vec<f64> {
    use netcdf::AttributeValue as V;
    fn all<T: Copy + Into<f64>>(v: &[T]) -> Vec<f64> {
        v.iter().map(|&x| x.into()).collect()
    }
    match a.and_then(|a| a.value().ok()) {
        Some(V::Uchars(v)) => all(&v),
        Some(V::Schars(v)) => all(&v),
        Some(V::Ushorts(v)) => all(&v),
        Some(V::Shorts(v)) => all(&v),
        Some(V::Uints(v)) => all(&v),
        Some(V::Ints(v)) => all(&v),
        Some(V::Ulonglongs(v)) => v.iter().map(|&x| x as f64).collect(),
        Some(V::Longlongs(v)) => v.iter().map(|&x| x as f64).collect(),
        Some(V::Floats(v)) => all(&v),
        Some(V::Doubles(v)) => v,
        Some(v) => f64::try_from(v).ok().into_iter().collect(),
        None => Vec::new(),
    }
}

/// The CF decoding of one variable's stored values (see the module's notes): no data
/// becomes NaN, the rest is unpacked. Errors name the attribute that cannot be used.
fn decode(name: &str, var: &netcdf::Variable<'_>, raw: Vec<f64>) -> Result<Vec<f64>, String> {
    let one = |attr: &str| -> Result<Option<f64>, String> {
        let v = attr_f64s(var.attribute(attr));
        match v[..] {
            [] => Ok(None),
            [x] if x.is_finite() => Ok(Some(x)),
            _ => Err(format!(
                "variable {name:?}: attribute {attr} = {v:?} is not one finite number"
            )),
        }
    };
    let scale = one("scale_factor")?;
    if scale == Some(0.0) {
        return Err(format!("variable {name:?}: scale_factor is 0"));
    }
    let offset = one("add_offset")?;
    let mut fill = attr_f64s(var.attribute("_FillValue"));
    fill.extend(attr_f64s(var.attribute("missing_value")));
    let range = attr_f64s(var.attribute("valid_range"));
    let (mut lo, mut hi) = match range[..] {
        [] => (None, None),
        [a, b] if a <= b => (Some(a), Some(b)),
        _ => {
            return Err(format!(
                "variable {name:?}: valid_range = {range:?} is not two increasing numbers"
            ))
        }
    };
    if let Some(m) = one("valid_min")? {
        lo = Some(m);
    }
    if let Some(m) = one("valid_max")? {
        hi = Some(m);
    }
    Ok(raw
        .into_iter()
        .map(|x| {
            let missing = x.is_nan()
                || fill.contains(&x)
                || lo.is_some_and(|lo| x < lo)
                || hi.is_some_and(|hi| x > hi);
            if missing {
                f64::NAN
            } else {
                // Packed data: stored × scale_factor + add_offset (either may be absent:
                // then no arithmetic, so a stored −0.0 stays −0.0, the raster's own bits).
                let x = scale.map_or(x, |s| x * s);
                offset.map_or(x, |o| x + o)
            }
        })
        .collect())
}

fn attr_str(a: Option<netcdf::Attribute<'_>>) -> Option<String> {
    match a.and_then(|a| a.value().ok()) {
        Some(netcdf::AttributeValue::Str(s)) => Some(s),
        _ => None,
    }
}

/// One caller of libnetcdf at a time in this process: HDF5, under NetCDF-4, is built
/// without thread safety on common distributions (Debian's among them), and two threads
/// opening files at once — a sweep loading its combinations in parallel, or tests — can
/// fail with "HDF error". Whoever else in the process calls libnetcdf (a test writing a
/// file) takes the same lock.
pub fn lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A panic while holding it leaves libnetcdf as usable as before: take it anyway.
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn read(path: &Path, variable: Option<&str>) -> Result<NcVar, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let _one_at_a_time = lock();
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
    // Bounded by the declared shape before the variable is read: a NetCDF-4 file stores
    // no chunk that was never written, so a few-kilobyte file can declare any size.
    let limit = crate::limits::MAX_FIELD_CELLS;
    let cells = shape
        .iter()
        .try_fold(1u64, |acc, &n| acc.checked_mul(n as u64))
        .filter(|&c| c <= limit);
    if cells.is_none() {
        return Err(bad(format!(
            "variable {name:?} has shape {shape:?}: more than {limit} values (the field's cell limit)"
        )));
    }
    let raw: Vec<f64> = var
        .get_values::<f64, _>(..)
        .map_err(|e| bad(format!("variable {name:?}: cannot read: {e}")))?;
    let values = decode(&name, &var, raw).map_err(bad)?;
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
                let raw: Vec<f64> = cv
                    .get_values::<f64, _>(..)
                    .map_err(|e| bad(format!("coordinate {d:?}: cannot read: {e}")))?;
                let c = decode(d, &cv, raw).map_err(bad)?;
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
        time_axis,
    })
}

/// Whether coordinates `c` strictly decrease (more than one of them).
fn decreasing(c: &[f64]) -> bool {
    c.len() > 1 && c.windows(2).all(|w| w[1] < w[0])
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

/// The spacing of evenly spaced coordinates that increase or decrease (north-first
/// latitude, as GDAL and most gridded products write it), and whether they decrease.
fn spacing_either_way(path: &Path, what: &str, c: &[f64]) -> Result<(f64, bool), LoadError> {
    if c.len() > 1 && c[1] < c[0] {
        let reversed: Vec<f64> = c.iter().rev().copied().collect();
        return spacing(path, what, &reversed)
            .map(|d| (d, true))
            .map_err(|_| LoadError::Data {
                path: path.to_path_buf(),
                message: format!("coordinate {what:?} must be monotonic and evenly spaced"),
            });
    }
    spacing(path, what, c).map(|d| (d, false))
}

/// The frames' times from a time coordinate `c` (named `what`): its spacing when evenly
/// spaced (as [`spacing`] judges), else its mean spacing and the times from 0. It must be
/// strictly increasing.
fn frame_times(path: &Path, what: &str, c: &[f64]) -> Result<(f64, Option<Vec<f64>>), LoadError> {
    if let Ok(d) = spacing(path, what, c) {
        return Ok((d, None));
    }
    if !c.windows(2).all(|w| w[1] > w[0]) || !c.iter().all(|t| t.is_finite()) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "time coordinate {what:?} must be finite and strictly increasing (or strictly decreasing)"
            ),
        });
    }
    let t0 = c[0];
    let times: Vec<f64> = c.iter().map(|&t| t - t0).collect();
    Ok((
        times[times.len() - 1] / (times.len() - 1) as f64,
        Some(times),
    ))
}

/// Whether `variable` (default: the only data variable) has a time axis: such a variable
/// is a time-varying field ([`load_netcdf_frames`]), not samples.
pub fn has_time_axis(path: &Path, variable: Option<&str>) -> Result<bool, LoadError> {
    Ok(read(path, variable)?.time_axis)
}

/// A (y, x) or (z, y, x) variable as samples at its coordinates; fill values, values
/// outside the valid range, NaN and `nodata` (unpacked units) are no data. A variable with a time axis is an error here (it needs `time_step`).
pub fn load_netcdf(
    path: &Path,
    variable: Option<&str>,
    nodata: Option<f64>,
) -> Result<Samples, LoadError> {
    samples_of(path, &read(path, variable)?, nodata)
}

/// A (y, x) or (z, y, x) variable as its grid of cells at its coordinates, for
/// `interpolation = "raster"`: the checks of [`load_netcdf`], no data kept as NaN; the
/// coordinates must be strictly monotonic (either way; they need not be evenly spaced).
pub fn load_netcdf_gridded(
    path: &Path,
    variable: Option<&str>,
    nodata: Option<f64>,
) -> Result<Gridded, LoadError> {
    let v = read(path, variable)?;
    samples_of(path, &v, nodata)?;
    let three_d = v.dims.len() == 3;
    let mut coords = v.coords.into_iter().rev();
    let axes = [
        coords.next().expect("x"),
        coords.next().expect("y"),
        coords.next().unwrap_or_else(|| vec![0.0]),
    ];
    let values = v
        .values
        .into_iter()
        .map(|x| if Some(x) == nodata { f64::NAN } else { x })
        .collect();
    Gridded::new(axes, values, three_d).map_err(|message| LoadError::Data {
        path: path.to_path_buf(),
        message,
    })
}

/// The samples of a variable read by [`read`] (see [`load_netcdf`]).
fn samples_of(path: &Path, v: &NcVar, nodata: Option<f64>) -> Result<Samples, LoadError> {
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
    // Each axis in increasing coordinate, whichever way the file stores it (north-first
    // latitude, a depth axis stored bottom up): a file and its mirror image give the same
    // samples in the same order, so kNN ties, the GP's sample order and the fit's strided
    // subset do not depend on the file's axis order.
    let order = |c: &[f64], n: usize| -> Vec<usize> {
        if decreasing(c) {
            (0..n).rev().collect()
        } else {
            (0..n).collect()
        }
    };
    for k in order(cz, nz) {
        for i in order(cy, ny) {
            for j in order(cx, nx) {
                let (x, y, z) = (cx[j], cy[i], cz[k]);
                let val = v.values[(k * ny + i) * nx + j];
                if val.is_nan() || Some(val) == nodata {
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
/// cells), each increasing or decreasing; time strictly monotonic, evenly spaced (the
/// frame interval) or not (daily satellite products with missing days: the frames keep
/// their times); a decreasing axis is read backwards, so the frames run forward in time,
/// south to north and west to east; positions and times are shifted to start at 0. Every
/// value must be data.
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
    // Frames stored latest first are read in time order, like a decreasing x or y.
    let flip_t = decreasing(&v.coords[0]);
    let t_coords: Vec<f64> = if flip_t {
        v.coords[0].iter().rev().copied().collect()
    } else {
        v.coords[0].clone()
    };
    let (interval, times) = frame_times(path, &v.dims[0], &t_coords)?;
    let (dy, flip_y) = spacing_either_way(path, &v.dims[1], &v.coords[1])?;
    let (dx, flip_x) = spacing_either_way(path, &v.dims[2], &v.coords[2])?;
    if ((dx - dy) / dx).abs() > 1e-9 {
        return Err(bad(format!(
            "x and y spacings differ ({dx} vs {dy}): time-varying fields need square cells"
        )));
    }
    if let Some(k) = v.values.iter().position(|x| !x.is_finite()) {
        return Err(bad(format!(
            "the value at index {k} is no data (a fill value, outside the valid range, or \
             not finite): time-varying fields need data in every cell"
        )));
    }
    // The engine's frames run south to north and west to east: a decreasing axis is read
    // backwards, so a frame's row i is still the i-th smallest y.
    let data = if flip_x || flip_y || flip_t {
        let at = |n: usize, i: usize, flip: bool| if flip { n - 1 - i } else { i };
        let mut out = Vec::with_capacity(v.values.len());
        for t in 0..nt {
            for i in 0..ny {
                for j in 0..nx {
                    let f = at(nt, t, flip_t);
                    out.push(v.values[(f * ny + at(ny, i, flip_y)) * nx + at(nx, j, flip_x)]);
                }
            }
        }
        out
    } else {
        v.values
    };
    Ok(Frames {
        nt,
        ny,
        nx,
        data,
        cell: dx,
        interval,
        times,
    })
}
