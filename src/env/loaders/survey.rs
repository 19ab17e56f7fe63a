//! Survey logs with a header row: scattered samples (`x,y,value` CSV) and EcoMapper /
//! IVER AUV logs (`;`-separated, positions in degrees taken to UTM).

use std::path::{Path, PathBuf};

use super::{checked, LoadError, Samples};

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
