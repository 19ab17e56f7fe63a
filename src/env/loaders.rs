//! Survey data loaders. Every malformed input is an error naming the file (and line and
//! column where there is one); nothing is silently skipped or defaulted.

use std::path::{Path, PathBuf};

pub mod asc;
pub mod detect;
pub mod geotiff;
#[cfg(feature = "netcdf")]
pub mod netcdf;
pub mod npy;

pub use detect::{detect_format, FileFormat};

/// Scattered samples in workspace units (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    /// (x, y, z) of each sample; z = 0 for 2-D data.
    pub points: Vec<[f64; 3]>,
    pub values: Vec<f64>,
    /// Whether the data has a third (depth) coordinate.
    pub three_d: bool,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Minimum and maximum corner of the bounding box.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.points {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        (lo, hi)
    }
}

/// A loader error.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LoadError {
    #[error("cannot read {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: missing column {column:?} (header: {header})")]
    MissingColumn {
        path: PathBuf,
        column: String,
        header: String,
    },
    #[error("{path}: line {line}, column {column:?}: {message}")]
    Value {
        path: PathBuf,
        line: u64,
        column: String,
        message: String,
    },
    #[error("{path}: {message}")]
    Data { path: PathBuf, message: String },
}

impl LoadError {
    /// The mapping of an I/O error on `path` (for `map_err`).
    pub fn read(path: &Path) -> impl FnOnce(std::io::Error) -> LoadError + '_ {
        move |e| LoadError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

/// Column names of a scattered-samples CSV.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvColumns {
    #[serde(default = "col_x")]
    pub x: String,
    #[serde(default = "col_y")]
    pub y: String,
    /// The depth column; when it is absent from the file the data is 2-D.
    #[serde(default = "col_z")]
    pub z: String,
    #[serde(default = "col_value")]
    pub value: String,
}

fn col_x() -> String {
    "x".into()
}
fn col_y() -> String {
    "y".into()
}
fn col_z() -> String {
    "z".into()
}
fn col_value() -> String {
    "value".into()
}

impl Default for CsvColumns {
    fn default() -> Self {
        Self {
            x: col_x(),
            y: col_y(),
            z: col_z(),
            value: col_value(),
        }
    }
}

/// Loads scattered samples from a CSV file with a header row (`x,y,value` or
/// `x,y,z,value`, names configurable, matched case-insensitively after trimming; extra
/// columns ignored). Lines starting with `#` are comments; CRLF line ends and a trailing
/// newline are accepted. Needs at least two samples that are not all at one point; NaN or
/// infinite numbers are errors.
pub fn load_scattered_csv(path: &Path, cols: &CsvColumns) -> Result<Samples, LoadError> {
    let mut table = Table::open(path, b',')?;
    let ix = table.column(&cols.x, true)?;
    let iy = table.column(&cols.y, true)?;
    let iv = table.column(&cols.value, true)?;
    let iz = table.find(&cols.z, true);
    let mut points = Vec::new();
    let mut values = Vec::new();
    for rec in table.records()? {
        let x = table.number(&rec, ix, &cols.x)?;
        let y = table.number(&rec, iy, &cols.y)?;
        let z = match iz {
            Some(i) => table.number(&rec, i, &cols.z)?,
            None => 0.0,
        };
        points.push([x, y, z]);
        values.push(table.number(&rec, iv, &cols.value)?);
    }
    checked(
        path,
        Samples {
            points,
            values,
            three_d: iz.is_some(),
        },
        "",
    )
}

/// A delimited text file with a header row, for the loaders' shared error handling.
struct Table {
    path: PathBuf,
    header: csv::StringRecord,
    reader: csv::Reader<std::io::Cursor<Vec<u8>>>,
}

impl Table {
    /// Reads `path` whole; `#` lines are comments, fields are trimmed, and short rows are
    /// reported by [`Table::number`] with their line.
    fn open(path: &Path, delimiter: u8) -> Result<Self, LoadError> {
        let bytes = std::fs::read(path).map_err(LoadError::read(path))?;
        let mut reader = csv::ReaderBuilder::new()
            .delimiter(delimiter)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .flexible(true)
            .from_reader(std::io::Cursor::new(bytes));
        let header = reader
            .headers()
            .map_err(|e| LoadError::Data {
                path: path.to_path_buf(),
                message: format!("cannot read the header row: {e}"),
            })?
            .clone();
        Ok(Self {
            path: path.to_path_buf(),
            header,
            reader,
        })
    }

    /// The index of column `name` (ASCII case-insensitively if `loose`), if present.
    fn find(&self, name: &str, loose: bool) -> Option<usize> {
        let name = name.trim();
        self.header.iter().position(|h| {
            if loose {
                h.eq_ignore_ascii_case(name)
            } else {
                h == name
            }
        })
    }

    /// The index of column `name`, or an error listing the header.
    fn column(&self, name: &str, loose: bool) -> Result<usize, LoadError> {
        self.find(name, loose).ok_or_else(|| {
            let header = self.header.iter().collect::<Vec<_>>().join(",");
            LoadError::MissingColumn {
                path: self.path.clone(),
                column: name.to_string(),
                header: if header.is_empty() {
                    "empty".into()
                } else {
                    header
                },
            }
        })
    }

    /// Every data row.
    fn records(&mut self) -> Result<Vec<csv::StringRecord>, LoadError> {
        let path = self.path.clone();
        self.reader
            .records()
            .map(|r| {
                r.map_err(|e| LoadError::Data {
                    path: path.clone(),
                    message: e.to_string(),
                })
            })
            .collect()
    }

    /// Field `i` (column `name`) of `rec` as a finite number.
    fn number(&self, rec: &csv::StringRecord, i: usize, name: &str) -> Result<f64, LoadError> {
        let err = |message: String| LoadError::Value {
            path: self.path.clone(),
            line: rec.position().map_or(0, |p| p.line()),
            column: name.to_string(),
            message,
        };
        let text = rec.get(i).ok_or_else(|| {
            err(format!(
                "the row has {} fields, the header {}",
                rec.len(),
                self.header.len()
            ))
        })?;
        let v: f64 = text
            .parse()
            .map_err(|_| err(format!("{text:?} is not a number")))?;
        if !v.is_finite() {
            return Err(err(format!("{text:?} is not finite")));
        }
        Ok(v)
    }
}

/// Accepts samples that can make a field: at least two, not all at one x-y point.
/// `context` qualifies the count in the message.
fn checked(path: &Path, s: Samples, context: &str) -> Result<Samples, LoadError> {
    if s.len() < 2 {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!("need at least 2 samples{context}, found {}", s.len()),
        });
    }
    finite_extent(path, &s)?;
    let (lo, hi) = s.bounds();
    if (0..2).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: "all samples are at one x-y point: the field has no extent".into(),
        });
    }
    Ok(s)
}

/// Every value within ±[`crate::limits::MAX_OBSERVED_VALUE`] (so a field `run` takes can
/// be replayed live through `serve`), every coordinate finite and every axis's extent
/// (max − min) a finite number of metres.
/// Two finite coordinates can still be an infinite distance apart (−1.7e308 and 1.7e308):
/// caught here, by axis and values, instead of later as an infinite cell count or as a
/// non-finite point of the GP.
fn finite_extent(path: &Path, s: &Samples) -> Result<(), LoadError> {
    const AXES: [&str; 3] = ["x", "y", "z (depth)"];
    for (k, p) in s.points.iter().enumerate() {
        if let Some(d) = (0..3).find(|&d| !p[d].is_finite()) {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: format!(
                    "sample {}: {} coordinate {} is not finite",
                    k + 1,
                    AXES[d],
                    p[d]
                ),
            });
        }
    }
    let limit = crate::limits::MAX_OBSERVED_VALUE;
    if let Some(k) = s.values.iter().position(|v| v.is_nan() || v.abs() > limit) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "sample {}: value {:e} is beyond ±{limit:e}, the limit on a field value (the same as on a live observation)",
                k + 1,
                s.values[k]
            ),
        });
    }
    let (lo, hi) = s.bounds();
    if let Some(d) = (0..3).find(|&d| !s.is_empty() && !(hi[d] - lo[d]).is_finite()) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "{} coordinates span {:e} to {:e}: their extent is not a finite number of metres",
                AXES[d], lo[d], hi[d]
            ),
        });
    }
    Ok(())
}

/// The columns an EcoMapper / IVER AUV log must have.
pub const ECOMAPPER_COLUMNS: [&str; 4] =
    ["Latitude", "Longitude", "DTB Height (m)", "YSI-Chl ug/L"];
/// The mission-step column used by the optional window.
pub const ECOMAPPER_STEP: &str = "Current Step";

/// (latitude, longitude) in degrees → (easting, northing) in metres, WGS84, in `zone`.
pub fn to_utm(latitude: f64, longitude: f64, zone: u8) -> (f64, f64) {
    let (northing, easting, _) = utm::to_utm_wgs84(latitude, longitude, zone);
    (easting, northing)
}

/// The UTM zone of a position.
pub fn utm_zone(latitude: f64, longitude: f64) -> u8 {
    utm::lat_lon_to_zone_number(latitude, longitude)
}

/// Loads a YSI EcoMapper (IVER2) log: `;`-separated with a header row; `Latitude` and
/// `Longitude` (degrees) go to UTM (the zone of the first row) and are shifted so the
/// smallest easting and northing are 0; `DTB Height (m)` is the third coordinate, as in
/// the published code; `YSI-Chl ug/L` is the value. With `steps = Some((a, b))` only rows
/// whose `Current Step` lies in [a, b] are kept (the published code keeps 15..=50).
pub fn load_ecomapper(path: &Path, steps: Option<(f64, f64)>) -> Result<Samples, LoadError> {
    let mut table = Table::open(path, b';')?;
    let idx: Vec<usize> = ECOMAPPER_COLUMNS
        .iter()
        .map(|c| table.column(c, false))
        .collect::<Result<_, _>>()?;
    let istep = match steps {
        Some(_) => Some(table.column(ECOMAPPER_STEP, false)?),
        None => None,
    };
    let mut raw = Vec::new();
    let mut zone = None;
    for rec in table.records()? {
        if let (Some(i), Some((a, b))) = (istep, steps) {
            let s = table.number(&rec, i, ECOMAPPER_STEP)?;
            if s < a || s > b {
                continue;
            }
        }
        let lat = table.number(&rec, idx[0], ECOMAPPER_COLUMNS[0])?;
        let lon = table.number(&rec, idx[1], ECOMAPPER_COLUMNS[1])?;
        if !(-80.0..=84.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
            return Err(LoadError::Value {
                path: path.to_path_buf(),
                line: rec.position().map_or(0, |p| p.line()),
                column: "Latitude/Longitude".into(),
                message: format!("({lat}, {lon}) is outside the UTM range"),
            });
        }
        let z = table.number(&rec, idx[2], ECOMAPPER_COLUMNS[2])?;
        let v = table.number(&rec, idx[3], ECOMAPPER_COLUMNS[3])?;
        let zone = *zone.get_or_insert_with(|| utm_zone(lat, lon));
        let (e, n) = to_utm(lat, lon, zone);
        raw.push(([e, n, z], v));
    }
    let e0 = raw.iter().map(|r| r.0[0]).fold(f64::INFINITY, f64::min);
    let n0 = raw.iter().map(|r| r.0[1]).fold(f64::INFINITY, f64::min);
    let s = Samples {
        points: raw
            .iter()
            .map(|r| [r.0[0] - e0, r.0[1] - n0, r.0[2]])
            .collect(),
        values: raw.iter().map(|r| r.1).collect(),
        three_d: true,
    };
    checked(path, s, " (in the mission-step window)")
}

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
fn raster_to_samples(path: &Path, r: &Raster, nodata: Option<f64>) -> Result<Samples, LoadError> {
    let mut points = Vec::new();
    let mut vals = Vec::new();
    for i in 0..r.rows {
        for j in 0..r.cols {
            let v = r.values[i * r.cols + j];
            if v.is_nan() || Some(v) == nodata {
                continue;
            }
            if !v.is_finite() {
                return Err(LoadError::Data {
                    path: path.to_path_buf(),
                    message: format!("row {}, column {}: {v} is not finite", i + 1, j + 1),
                });
            }
            let g = &r.georef;
            points.push([g.x0 + j as f64 * g.dx, g.y0 + i as f64 * g.dy, 0.0]);
            vals.push(v);
        }
    }
    if vals.len() < 2 {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "need at least 2 cells with data (NaN{} is no data), found {} of {}",
                nodata.map_or(String::new(), |v| format!(" and {v}")),
                vals.len(),
                r.rows * r.cols
            ),
        });
    }
    let s = Samples {
        points,
        values: vals,
        three_d: false,
    };
    finite_extent(path, &s)?;
    let (lo, hi) = s.bounds();
    if (0..2).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: "the cells with data are all at one point".into(),
        });
    }
    Ok(s)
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
    let raster = match format {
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
    };
    raster_to_samples(path, &raster, opts.nodata.or(raster.nodata))
}

/// Loads a raster from a CSV matrix (rows = y, columns = x, no header; `nan` marks no
/// data; `#` comment lines and blank lines are skipped) with `cell` metres between cells.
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
pub fn load_npy(path: &Path, cell: f64) -> Result<Samples, LoadError> {
    let r = array_raster(path, npy::read_npy(path)?, cell)?;
    raster_to_samples(path, &r, None)
}
