//! Rasters: a grid of cells read from a CSV matrix, `.npy`/`.npz`, GeoTIFF or ESRI ASCII
//! grid, as samples at their cells' positions (no-data cells left out) or as the grid
//! itself ([`Gridded`], for raster interpolation), and stacks of frames (time-varying
//! fields).

use std::path::Path;

use super::{asc, finite_extent, geotiff, npy, FileFormat, Gridded, LoadError, Samples};

/// Where a raster's cells are: cell (row i, column j) is at (x0 + j·dx, y0 + i·dy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Georef {
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
}

impl Georef {
    /// No georeferencing: cell (i, j) at (j·cell, i·cell) (rows are y, columns x).
    pub fn plain(cell: f64) -> Self {
        Self {
            x0: 0.0,
            y0: 0.0,
            dx: cell,
            dy: cell,
        }
    }
}

/// A 2-D raster as read from a file, row-major in the file's row order.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    pub rows: usize,
    pub cols: usize,
    pub values: Vec<f64>,
    pub georef: Georef,
    /// The file's own no-data value, if it declares one.
    pub nodata: Option<f64>,
}

/// A raster's cells as samples at their [`Georef`] positions. NaN cells and cells equal
/// to `nodata` are "no data": they are left out, so the ground truth there is
/// interpolated from the cells that have data. Needs at least two cells with data.
pub fn raster_to_samples(
    path: &Path,
    r: &Raster,
    nodata: Option<f64>,
) -> Result<Samples, LoadError> {
    cells_to_samples(path, std::slice::from_ref(r), None, nodata)
}

/// Rasters stacked as the layers of a 3-D grid, layer `l` at depth `z0 + l·dz` (the
/// Python binding's 3-D arrays): their cells as 3-D samples, with the checks and the
/// no-data rule of [`raster_to_samples`] over the whole stack.
pub fn raster_stack_to_samples(
    path: &Path,
    layers: &[Raster],
    z0: f64,
    dz: f64,
    nodata: Option<f64>,
) -> Result<Samples, LoadError> {
    cells_to_samples(path, layers, Some((z0, dz)), nodata)
}

/// The cells of `layers` as samples: at depth 0 in a 2-D field (`depth` = `None`, one
/// layer), else layer `l` at depth `z0 + l·dz` of `depth` = (z0, dz).
fn cells_to_samples(
    path: &Path,
    layers: &[Raster],
    depth: Option<(f64, f64)>,
    nodata: Option<f64>,
) -> Result<Samples, LoadError> {
    let mut points = Vec::new();
    let mut vals = Vec::new();
    // Layers are visited in increasing depth, rows in increasing y and columns in
    // increasing x, whichever way the file runs (a north-up GeoTIFF or ESRI grid stores
    // its northernmost row first): the samples of a file and of its mirror image are the
    // same list, so kNN ties and the GP's sample order, and with them the ground truth and
    // the fit, do not depend on the file's row order. Each cell keeps the position its
    // own index gives, bit for bit.
    let depth_order = ascending(layers.len(), depth.map_or(1.0, |d| d.1));
    for l in depth_order {
        let r = &layers[l];
        let z = depth.map_or(0.0, |(z0, dz)| z0 + l as f64 * dz);
        for i in ascending(r.rows, r.georef.dy) {
            for j in ascending(r.cols, r.georef.dx) {
                let v = r.values[i * r.cols + j];
                if v.is_nan() || Some(v) == nodata {
                    continue;
                }
                if !v.is_finite() {
                    let layer = match depth {
                        Some(_) => format!("layer {}, ", l + 1),
                        None => String::new(),
                    };
                    return Err(LoadError::Data {
                        path: path.to_path_buf(),
                        message: format!(
                            "{layer}row {}, column {}: {v} is not finite",
                            i + 1,
                            j + 1
                        ),
                    });
                }
                let g = &r.georef;
                points.push([g.x0 + j as f64 * g.dx, g.y0 + i as f64 * g.dy, z]);
                vals.push(v);
            }
        }
    }
    if vals.len() < 2 {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "need at least 2 cells with data (NaN{} is no data), found {} of {}",
                nodata.map_or(String::new(), |v| format!(" and {v}")),
                vals.len(),
                layers.iter().map(|r| r.rows * r.cols).sum::<usize>()
            ),
        });
    }
    let s = Samples {
        points,
        values: vals,
        three_d: depth.is_some(),
    };
    finite_extent(path, &s)?;
    let (lo, hi) = s.bounds();
    // A 2-D raster's depths are all 0, so this is its x-y check.
    if (0..3).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: "the cells with data are all at one point".into(),
        });
    }
    Ok(s)
}

/// The indices 0..`n` of cells `step` apart, in increasing coordinate: backwards for a
/// negative step.
fn ascending(n: usize, step: f64) -> Box<dyn Iterator<Item = usize>> {
    if step < 0.0 {
        Box::new((0..n).rev())
    } else {
        Box::new(0..n)
    }
}

/// The old entry point of the plain rasters: cell (i, j) at (j·cell, i·cell), NaN only.
fn raster_samples(
    path: &Path,
    rows: usize,
    cols: usize,
    values: &[f64],
    cell: f64,
) -> Result<Samples, LoadError> {
    let r = Raster {
        rows,
        cols,
        values: values.to_vec(),
        georef: Georef::plain(cell),
        nodata: None,
    };
    raster_to_samples(path, &r, None)
}

/// Options of the raster formats ([`load_raster`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RasterOptions {
    /// Metres between cells of a raster without georeferencing (CSV matrix, .npy, .npz,
    /// a TIFF without GeoTIFF tags).
    pub cell: f64,
    /// A no-data value besides NaN; overrides the file's own (GeoTIFF's GDAL_NODATA,
    /// `.asc`'s NODATA_value).
    pub nodata: Option<f64>,
    /// The array of a `.npz` archive (needed when it holds more than one).
    pub npz_array: Option<String>,
}

/// A 2-D array (rows = y) as a [`Raster`] without georeferencing.
fn array_raster(path: &Path, a: npy::NdArray, cell: f64) -> Result<Raster, LoadError> {
    let [rows, cols] = a.shape[..] else {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "need a 2-D array (rows = y, columns = x), the shape is {:?}",
                a.shape
            ),
        });
    };
    Ok(Raster {
        rows,
        cols,
        values: a.data,
        georef: Georef::plain(cell),
        nodata: None,
    })
}

/// A time-varying raster: `nt` frames of `ny` x `nx` cells, frame f at time f·`interval`
/// (the data's time units), cell (i, j) at (j·cell, i·cell).
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub nt: usize,
    pub ny: usize,
    pub nx: usize,
    /// Values in (t, y, x) C order.
    pub data: Vec<f64>,
    pub cell: f64,
    /// Time between frames (their mean spacing when `times` is given).
    pub interval: f64,
    /// Frame times from 0, increasing, when the frames are not evenly spaced (a NetCDF
    /// time coordinate with gaps); `None`: frame f is at f × `interval`.
    pub times: Option<Vec<f64>>,
}

impl Frames {
    /// The time of frame `f`.
    pub fn time(&self, f: usize) -> f64 {
        match &self.times {
            None => f as f64 * self.interval,
            Some(t) => t[f],
        }
    }

    /// The time of the last frame.
    pub fn span(&self) -> f64 {
        match &self.times {
            None => (self.nt - 1) as f64 * self.interval,
            Some(t) => t[self.nt - 1],
        }
    }

    /// Value of cell (i, j) in frame f.
    pub fn at(&self, f: usize, i: usize, j: usize) -> f64 {
        self.data[(f * self.ny + i) * self.nx + j]
    }

    /// Every cell of every frame as a space-time sample (x, y, t), for fitting.
    pub fn samples(&self) -> Samples {
        let mut points = Vec::with_capacity(self.data.len());
        for f in 0..self.nt {
            for i in 0..self.ny {
                for j in 0..self.nx {
                    points.push([j as f64 * self.cell, i as f64 * self.cell, self.time(f)]);
                }
            }
        }
        Samples {
            points,
            values: self.data.clone(),
            three_d: true,
        }
    }
}

/// Loads a 3-D array (t, y, x) of a `.npy` or `.npz` file as [`Frames`] `interval` apart.
/// Every value must be finite (no-data cells are not supported in time-varying fields).
/// The array has no coordinates, so no axis of it can be descending: index f is frame f,
/// row i is at y = i·`cell`, column j at x = j·`cell` (a NetCDF file's coordinates, which
/// may run either way, are read by the `netcdf` loader).
pub fn load_frames(
    path: &Path,
    format: FileFormat,
    opts: &RasterOptions,
    interval: f64,
) -> Result<Frames, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let a = match format {
        FileFormat::Npy => npy::read_npy(path)?,
        FileFormat::Npz => npy::read_npz(path, opts.npz_array.as_deref())?,
        other => {
            return Err(bad(format!(
                "time-varying fields are read from .npy or .npz arrays (t, y, x), not {other}"
            )))
        }
    };
    let [nt, ny, nx] = a.shape[..] else {
        return Err(bad(format!(
            "a time-varying field needs a 3-D array (t, y, x), the shape is {:?}",
            a.shape
        )));
    };
    if nt < 2 || ny * nx < 2 {
        return Err(bad(format!(
            "need at least 2 frames of at least 2 cells, the shape is {:?}",
            a.shape
        )));
    }
    if let Some(k) = a.data.iter().position(|v| !v.is_finite()) {
        let (f, r) = (k / (ny * nx), k % (ny * nx));
        return Err(bad(format!(
            "frame {f}, row {}, column {}: {} is not finite (time-varying fields need data in every cell)",
            r / nx + 1,
            r % nx + 1,
            a.data[k]
        )));
    }
    Ok(Frames {
        nt,
        ny,
        nx,
        data: a.data,
        cell: opts.cell,
        interval,
        times: None,
    })
}

/// Loads a raster of format `format` (one of the raster formats) as samples.
pub fn load_raster(
    path: &Path,
    format: FileFormat,
    opts: &RasterOptions,
) -> Result<Samples, LoadError> {
    let raster = read_raster(path, format, opts)?;
    raster_to_samples(path, &raster, opts.nodata.or(raster.nodata))
}

/// Loads a raster of format `format` as its grid of cells, for `interpolation = "raster"`:
/// the same file checks as [`load_raster`] (at least two cells with data, finite values),
/// the no-data cells kept as NaN.
pub fn load_raster_gridded(
    path: &Path,
    format: FileFormat,
    opts: &RasterOptions,
) -> Result<Gridded, LoadError> {
    let raster = read_raster(path, format, opts)?;
    let nodata = opts.nodata.or(raster.nodata);
    raster_to_samples(path, &raster, nodata)?;
    Gridded::from_raster(&raster, nodata).map_err(|message| LoadError::Data {
        path: path.to_path_buf(),
        message,
    })
}

/// The raster of a file in one of the raster formats, as read.
fn read_raster(path: &Path, format: FileFormat, opts: &RasterOptions) -> Result<Raster, LoadError> {
    Ok(match format {
        FileFormat::RasterCsv => {
            let s = load_raster_csv_raw(path)?;
            Raster {
                rows: s.0,
                cols: s.1,
                values: s.2,
                georef: Georef::plain(opts.cell),
                nodata: None,
            }
        }
        FileFormat::Npy => array_raster(path, npy::read_npy(path)?, opts.cell)?,
        FileFormat::Npz => array_raster(
            path,
            npy::read_npz(path, opts.npz_array.as_deref())?,
            opts.cell,
        )?,
        FileFormat::Geotiff => geotiff::read_geotiff(path, opts.cell)?,
        FileFormat::Asc => asc::read_asc(path)?,
        other => {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: format!("{other} is not a raster format"),
            })
        }
    })
}

/// Loads a raster from a CSV matrix (rows = y, columns = x, no header; `nan` marks no
/// data; `#` comment lines and blank lines are skipped) with `cell` metres between cells.
///
/// The matrix has no coordinates, so it has no axis that could be descending: its rows are
/// positions, the first at y = 0 and each next one `cell` further north, its columns from
/// x = 0 eastwards. A matrix written northernmost row first (as a map is read) comes out
/// mirrored north to south, and nothing in the file could say so: reverse its rows, or
/// write it as an ESRI grid (`.asc`), whose rows are north-first by definition.
pub fn load_raster_csv(path: &Path, cell: f64) -> Result<Samples, LoadError> {
    let (rows, cols, values) = load_raster_csv_raw(path)?;
    raster_samples(path, rows, cols, &values, cell)
}

/// A CSV matrix's (rows, columns, values).
fn load_raster_csv_raw(path: &Path) -> Result<(usize, usize, Vec<f64>), LoadError> {
    let text = std::fs::read_to_string(path).map_err(LoadError::read(path))?;
    // A byte-order mark (spreadsheet exports write one) is not part of the first value;
    // the scattered loader's csv reader skips it too.
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let mut values = Vec::new();
    let mut cols = None;
    let mut rows = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        // Counted before anything is collected: the cells are bounded before they are stored.
        let count = line.split(',').count();
        if *cols.get_or_insert(count) != count {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: format!(
                    "line {}: {} values, earlier rows have {}",
                    n + 1,
                    count,
                    cols.unwrap_or(0)
                ),
            });
        }
        if (values.len() + count) as u64 > crate::limits::MAX_FIELD_CELLS {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: format!(
                    "line {}: more than the limit of {} cells of a field grid",
                    n + 1,
                    crate::limits::MAX_FIELD_CELLS
                ),
            });
        }
        for (j, f) in line.split(',').map(str::trim).enumerate() {
            let v: f64 = f.parse().map_err(|_| LoadError::Value {
                path: path.to_path_buf(),
                line: n as u64 + 1,
                column: format!("{}", j + 1),
                message: format!("{f:?} is not a number (use nan for no data)"),
            })?;
            values.push(v);
        }
        rows += 1;
    }
    Ok((rows, cols.unwrap_or(0), values))
}

/// Loads a raster from a NumPy `.npy` file: a 2-D array of any integer or float dtype
/// (either byte order, C or Fortran order), rows = y, with `cell` metres between cells.
/// A bare array has no coordinates (so no descending axis): row i is at y = i·`cell`,
/// column j at x = j·`cell`, as for a CSV matrix ([`load_raster_csv`]).
pub fn load_npy(path: &Path, cell: f64) -> Result<Samples, LoadError> {
    let r = array_raster(path, npy::read_npy(path)?, cell)?;
    raster_to_samples(path, &r, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(values: &[f64], x0: f64) -> Raster {
        Raster {
            rows: 1,
            cols: values.len(),
            values: values.to_vec(),
            georef: Georef {
                x0,
                y0: 0.0,
                dx: 2.0,
                dy: 2.0,
            },
            nodata: None,
        }
    }

    #[test]
    fn a_stack_of_rasters_is_one_raster_per_depth() {
        let p = Path::new("values");
        let layers = [raster(&[1.0, f64::NAN], 10.0), raster(&[3.0, 4.0], 10.0)];
        let s = raster_stack_to_samples(p, &layers, 5.0, 2.0, None).unwrap();
        assert!(s.three_d);
        assert_eq!(s.values, [1.0, 3.0, 4.0]);
        assert_eq!(
            s.points,
            [[10.0, 0.0, 5.0], [10.0, 0.0, 7.0], [12.0, 0.0, 7.0]]
        );
        // One layer of two is the 2-D raster, at depth 0.
        let flat = raster_to_samples(p, &layers[1], None).unwrap();
        assert!(!flat.three_d);
        assert_eq!(flat.points, [[10.0, 0.0, 0.0], [12.0, 0.0, 0.0]]);
        // Errors say the layer in a stack, not in a raster.
        let bad = [raster(&[1.0, 2.0], 0.0), raster(&[f64::INFINITY, 2.0], 0.0)];
        let e = raster_stack_to_samples(p, &bad, 0.0, 1.0, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "values: layer 2, row 1, column 1: inf is not finite"
        );
        let e = raster_to_samples(p, &bad[1], None).unwrap_err();
        assert_eq!(e.to_string(), "values: row 1, column 1: inf is not finite");
        // A depth profile has extent: two cells at one x-y point, at two depths.
        let one = [raster(&[1.0], 0.0), raster(&[2.0], 0.0)];
        assert!(raster_stack_to_samples(p, &one, 0.0, 1.0, None).is_ok());
    }
}
