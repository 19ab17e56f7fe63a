//! Survey data loaders. Every malformed input is an error naming the file (and line and
//! column where there is one); nothing is silently skipped or defaulted.
//!
//! This file holds what every format shares (the samples, the error, the checks that make
//! samples a field); [`survey`] reads header-row logs, [`raster`] grids and frames,
//! [`gridded`] holds a raster's cells as raster interpolation reads them, and
//! [`options`] picks the loader for a file from a format and the options a config, the
//! CLI's `fit` and Python give alike.

use std::path::{Path, PathBuf};

pub mod asc;
pub mod detect;
pub mod geotiff;
pub mod gridded;
#[cfg(feature = "netcdf")]
pub mod netcdf;
pub mod npy;
pub mod options;
pub mod raster;
pub mod survey;

pub use detect::{detect_format, FileFormat};
pub use gridded::Gridded;
pub use options::{
    load_fit_samples, load_frames_as, load_gridded_as, load_samples_as, load_samples_with,
    resolve_format, DataFormat, LoadOptions,
};
pub use raster::{
    load_frames, load_npy, load_raster, load_raster_csv, load_raster_gridded, Frames, Georef,
    Raster, RasterOptions,
};
pub use survey::{
    load_ecomapper, load_scattered_csv, to_utm, utm_zone, CsvColumns, ECOMAPPER_COLUMNS,
    ECOMAPPER_STEP,
};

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

/// Samples handed over in memory (the Python binding's arrays, `name` labelling them in
/// errors), checked as a file's samples are — at least 2, finite and within range — with
/// their extent over all three axes, since such samples may be a depth profile at one x-y
/// point.
pub fn check_in_memory(name: &Path, s: Samples) -> Result<Samples, LoadError> {
    if s.len() < 2 {
        return Err(LoadError::Data {
            path: name.to_path_buf(),
            message: format!("need at least 2 samples, found {}", s.len()),
        });
    }
    finite_extent(name, &s)?;
    let (lo, hi) = s.bounds();
    if (0..3).all(|d| hi[d] == lo[d]) {
        return Err(LoadError::Data {
            path: name.to_path_buf(),
            message: "all samples are at one point: the field has no extent".into(),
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
