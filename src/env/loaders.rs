//! Survey data loaders. Every malformed input is an error naming the file (and line and
//! column where there is one); nothing is silently skipped or defaulted.

use std::path::{Path, PathBuf};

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
    let bytes = std::fs::read(path).map_err(|e| LoadError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(bytes.as_slice());
    let header = rdr
        .headers()
        .map_err(|e| LoadError::Data {
            path: path.to_path_buf(),
            message: format!("cannot read the header row: {e}"),
        })?
        .clone();
    let find = |name: &str| {
        header
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name.trim()))
    };
    let header_text = header.iter().collect::<Vec<_>>().join(",");
    let need = |name: &str| {
        find(name).ok_or_else(|| LoadError::MissingColumn {
            path: path.to_path_buf(),
            column: name.to_string(),
            header: if header_text.is_empty() {
                "empty".into()
            } else {
                header_text.clone()
            },
        })
    };
    let ix = need(&cols.x)?;
    let iy = need(&cols.y)?;
    let iv = need(&cols.value)?;
    let iz = find(&cols.z);
    let mut points = Vec::new();
    let mut values = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| LoadError::Data {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        let num = |i: usize, name: &str| -> Result<f64, LoadError> {
            let text = rec.get(i).ok_or_else(|| LoadError::Value {
                path: path.to_path_buf(),
                line,
                column: name.to_string(),
                message: format!(
                    "the row has {} fields, the header {}",
                    rec.len(),
                    header.len()
                ),
            })?;
            let v: f64 = text.parse().map_err(|_| LoadError::Value {
                path: path.to_path_buf(),
                line,
                column: name.to_string(),
                message: format!("{text:?} is not a number"),
            })?;
            if !v.is_finite() {
                return Err(LoadError::Value {
                    path: path.to_path_buf(),
                    line,
                    column: name.to_string(),
                    message: format!("{text:?} is not finite"),
                });
            }
            Ok(v)
        };
        let x = num(ix, &cols.x)?;
        let y = num(iy, &cols.y)?;
        let z = match iz {
            Some(i) => num(i, &cols.z)?,
            None => 0.0,
        };
        points.push([x, y, z]);
        values.push(num(iv, &cols.value)?);
    }
    let s = Samples {
        points,
        values,
        three_d: iz.is_some(),
    };
    if s.len() < 2 {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!("need at least 2 samples, found {}", s.len()),
        });
    }
    let (lo, hi) = s.bounds();
    if (0..2).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: "all samples are at one x-y point: the field has no extent".into(),
        });
    }
    Ok(s)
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
    let bytes = std::fs::read(path).map_err(|e| LoadError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut rdr = csv::ReaderBuilder::new()
        .delimiter(b';')
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(bytes.as_slice());
    let header = rdr
        .headers()
        .map_err(|e| LoadError::Data {
            path: path.to_path_buf(),
            message: format!("cannot read the header row: {e}"),
        })?
        .clone();
    let header_text = header.iter().collect::<Vec<_>>().join(";");
    let find = |name: &str| header.iter().position(|h| h == name);
    let need = |name: &str| {
        find(name).ok_or_else(|| LoadError::MissingColumn {
            path: path.to_path_buf(),
            column: name.to_string(),
            header: if header_text.is_empty() {
                "empty".into()
            } else {
                header_text.clone()
            },
        })
    };
    let idx: Vec<usize> = ECOMAPPER_COLUMNS
        .iter()
        .map(|c| need(c))
        .collect::<Result<_, _>>()?;
    let istep = if steps.is_some() {
        Some(need(ECOMAPPER_STEP)?)
    } else {
        None
    };
    let mut raw = Vec::new();
    let mut zone = None;
    for rec in rdr.records() {
        let rec = rec.map_err(|e| LoadError::Data {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        let num = |i: usize, name: &str| -> Result<f64, LoadError> {
            let text = rec.get(i).ok_or_else(|| LoadError::Value {
                path: path.to_path_buf(),
                line,
                column: name.to_string(),
                message: format!(
                    "the row has {} fields, the header {}",
                    rec.len(),
                    header.len()
                ),
            })?;
            match text.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(LoadError::Value {
                    path: path.to_path_buf(),
                    line,
                    column: name.to_string(),
                    message: format!("{text:?} is not a finite number"),
                }),
            }
        };
        if let (Some(i), Some((a, b))) = (istep, steps) {
            let s = num(i, ECOMAPPER_STEP)?;
            if s < a || s > b {
                continue;
            }
        }
        let lat = num(idx[0], ECOMAPPER_COLUMNS[0])?;
        let lon = num(idx[1], ECOMAPPER_COLUMNS[1])?;
        if !(-80.0..=84.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
            return Err(LoadError::Value {
                path: path.to_path_buf(),
                line,
                column: "Latitude/Longitude".into(),
                message: format!("({lat}, {lon}) is outside the UTM range"),
            });
        }
        let z = num(idx[2], ECOMAPPER_COLUMNS[2])?;
        let v = num(idx[3], ECOMAPPER_COLUMNS[3])?;
        let zone = *zone.get_or_insert_with(|| utm_zone(lat, lon));
        let (e, n) = to_utm(lat, lon, zone);
        raw.push(([e, n, z], v));
    }
    if raw.len() < 2 {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "need at least 2 samples (in the mission-step window), found {}",
                raw.len()
            ),
        });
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
    let (lo, hi) = s.bounds();
    if (0..2).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: "all samples are at one position: the field has no extent".into(),
        });
    }
    Ok(s)
}
