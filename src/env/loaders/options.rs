//! What to read from a data file and how: the format asked for ([`DataFormat`], "auto"
//! included) and the reading options ([`LoadOptions`]) — one definition and one validation
//! for a config's `[environment]`, `gpomcp fit`'s flags and Python — and the dispatch from
//! a format to its loader.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{
    detect_format, load_ecomapper, load_frames, load_raster, load_raster_gridded,
    load_scattered_csv, CsvColumns, FileFormat, Frames, Gridded, LoadError, RasterOptions, Samples,
};
use crate::limits::LimitError;

/// `format = "auto" | "csv" | "ecomapper" | "raster_csv" | "npy" | "npz" | "geotiff" | "asc"`.
// The format asked for, beside [`FileFormat`] (the format a file is): "auto" is a request
// only, and a written config says `format = "auto"`, so the two stay two types.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum DataFormat {
    /// Detected from the file's content and extension ([`detect_format`]).
    #[default]
    Auto,
    /// Scattered samples with a header row.
    Csv,
    /// An EcoMapper / IVER AUV log.
    Ecomapper,
    /// A CSV matrix (rows = y, columns = x, `nan` = no data).
    RasterCsv,
    /// A 2-D NumPy array of any integer or float dtype.
    Npy,
    /// A NumPy `.npz` archive (one of its arrays, `npz_array`).
    Npz,
    /// A GeoTIFF (band 1; cell size and origin from its tags).
    Geotiff,
    /// An ESRI ASCII grid.
    Asc,
    /// A NetCDF variable (`variable = "chl"`; needs the `netcdf` cargo feature).
    Netcdf,
}

impl std::str::FromStr for DataFormat {
    type Err = String;

    /// The config's spelling (`--format` on the command line takes the same names).
    fn from_str(s: &str) -> Result<Self, String> {
        use serde::de::IntoDeserializer;
        let d: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
            s.into_deserializer();
        Self::deserialize(d).map_err(|_| {
            format!("unknown format {s:?} (known: auto, csv, ecomapper, raster_csv, npy, npz, geotiff, asc, netcdf)")
        })
    }
}

impl DataFormat {
    /// The format a loader reads; `None` for `Auto`.
    pub fn file_format(self) -> Option<FileFormat> {
        use FileFormat as F;
        Some(match self {
            Self::Auto => return None,
            Self::Csv => F::Csv,
            Self::Ecomapper => F::Ecomapper,
            Self::RasterCsv => F::RasterCsv,
            Self::Npy => F::Npy,
            Self::Npz => F::Npz,
            Self::Geotiff => F::Geotiff,
            Self::Asc => F::Asc,
            Self::Netcdf => F::Netcdf,
        })
    }
}

/// How to read a data file beyond its format: the options a field config's
/// `[environment]` keys, `gpomcp fit`'s flags and Python give, checked by
/// [`LoadOptions::validate`] alike.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadOptions {
    /// Column names of a scattered-samples CSV.
    pub columns: CsvColumns,
    /// EcoMapper only: keep the rows whose `Current Step` is in [a, b].
    pub mission_steps: Option<[f64; 2]>,
    pub raster: RasterOptions,
    /// NetCDF: the variable to read (default: the only data variable).
    pub variable: Option<String>,
    /// Time-varying data: time between frames (the data's time units; NetCDF: from its
    /// time coordinate). `None` reads a file as one field (or a NetCDF variable with a
    /// time axis as its frames, for fitting).
    pub frame_interval: Option<f64>,
}

impl Default for LoadOptions {
    /// The options of `gpomcp fit` without flags: 1 m between raster cells.
    fn default() -> Self {
        Self {
            columns: CsvColumns::default(),
            mission_steps: None,
            raster: RasterOptions {
                cell: 1.0,
                ..RasterOptions::default()
            },
            variable: None,
            frame_interval: None,
        }
    }
}

impl LoadOptions {
    /// Checks the values; an error's key is the option's config key (`raster_cell_size`,
    /// `nodata`, `frame_interval`), which a caller qualifies (`environment.nodata`) or
    /// turns into its flag (`--nodata`).
    pub fn validate(&self) -> Result<(), LimitError> {
        let cell = self.raster.cell;
        if !(cell.is_finite() && cell > 0.0) {
            return Err(LimitError::new(
                "raster_cell_size",
                format!("must be finite and > 0, got {cell}"),
            ));
        }
        if let Some(v) = self.raster.nodata.filter(|v| !v.is_finite()) {
            return Err(LimitError::new(
                "nodata",
                format!("must be finite (NaN is always no data), got {v}"),
            ));
        }
        if let Some(dt) = self
            .frame_interval
            .filter(|dt| !(dt.is_finite() && *dt > 0.0))
        {
            return Err(LimitError::new(
                "frame_interval",
                format!("must be finite and > 0, got {dt}"),
            ));
        }
        Ok(())
    }
}

/// The format of `file` to read: `format` itself, or for `Auto` the one detected.
pub fn resolve_format(file: &Path, format: DataFormat) -> Result<FileFormat, LoadError> {
    match format.file_format() {
        Some(f) => Ok(f),
        None => detect_format(file),
    }
}

/// Loads survey samples in `format` (`Auto`: detected), returning the format used.
pub fn load_samples_with(
    file: &Path,
    format: DataFormat,
    opts: &LoadOptions,
) -> Result<(Samples, FileFormat), LoadError> {
    let f = resolve_format(file, format)?;
    Ok((load_samples_as(file, f, opts)?, f))
}

/// Loads survey samples of a file in format `f` (already chosen or detected).
pub fn load_samples_as(
    file: &Path,
    f: FileFormat,
    opts: &LoadOptions,
) -> Result<Samples, LoadError> {
    use FileFormat as F;
    let s = match f {
        F::Csv => load_scattered_csv(file, &opts.columns)?,
        F::Ecomapper => load_ecomapper(file, opts.mission_steps.map(|[a, b]| (a, b)))?,
        #[cfg(feature = "netcdf")]
        F::Netcdf => {
            super::netcdf::load_netcdf(file, opts.variable.as_deref(), opts.raster.nodata)?
        }
        #[cfg(not(feature = "netcdf"))]
        F::Netcdf => return Err(no_netcdf(file)),
        raster => load_raster(file, raster, &opts.raster)?,
    };
    Ok(s)
}

/// The refusal of a NetCDF file by a build without the `netcdf` feature.
#[cfg(not(feature = "netcdf"))]
fn no_netcdf(file: &Path) -> LoadError {
    LoadError::Data {
        path: file.to_path_buf(),
        message: "a NetCDF/HDF5 file: this gpomcp was built without the `netcdf` \
                  feature (cargo build --features netcdf, with libnetcdf-dev)"
            .into(),
    }
}

/// The grid of cells of a raster file in format `f` (one of the raster formats, see
/// [`FileFormat::is_raster`]), for raster interpolation; scattered samples are an error.
pub fn load_gridded_as(
    file: &Path,
    f: FileFormat,
    opts: &LoadOptions,
) -> Result<Gridded, LoadError> {
    use FileFormat as F;
    match f {
        F::Csv | F::Ecomapper => Err(LoadError::Data {
            path: file.to_path_buf(),
            message: format!("{f} holds scattered samples, not a raster"),
        }),
        #[cfg(feature = "netcdf")]
        F::Netcdf => {
            super::netcdf::load_netcdf_gridded(file, opts.variable.as_deref(), opts.raster.nodata)
        }
        #[cfg(not(feature = "netcdf"))]
        F::Netcdf => Err(no_netcdf(file)),
        raster => load_raster_gridded(file, raster, &opts.raster),
    }
}

/// The frames of a time-varying file in format `f`: a NetCDF variable's (times from its
/// coordinate), or a 3-D array's `opts.frame_interval` apart (default 1).
pub fn load_frames_as(file: &Path, f: FileFormat, opts: &LoadOptions) -> Result<Frames, LoadError> {
    match f {
        #[cfg(feature = "netcdf")]
        FileFormat::Netcdf => super::netcdf::load_netcdf_frames(file, opts.variable.as_deref()),
        _ => load_frames(file, f, &opts.raster, opts.frame_interval.unwrap_or(1.0)),
    }
}

/// The samples a GP is fitted on (`gpomcp fit --data`), with the format used: the file's
/// samples as [`load_samples_with`] reads them, or — for a time-varying file — its frames
/// as (x, y, t) samples: a NetCDF variable with a time axis (times from its coordinate),
/// or any stack of frames `opts.frame_interval` apart. `opts.variable` is for NetCDF files
/// only; the options are checked first ([`LoadOptions::validate`]).
pub fn load_fit_samples(
    file: &Path,
    format: DataFormat,
    opts: &LoadOptions,
) -> Result<(Samples, FileFormat), LoadError> {
    use FileFormat as F;
    opts.validate().map_err(|l| LoadError::Data {
        path: file.to_path_buf(),
        // "the frame interval must be finite and > 0, got 0"
        message: format!("the {} {}", l.key.replace('_', " "), l.message),
    })?;
    let f = resolve_format(file, format)?;
    let samples = match opts.frame_interval {
        #[cfg(feature = "netcdf")]
        None if f == F::Netcdf && super::netcdf::has_time_axis(file, opts.variable.as_deref())? => {
            super::netcdf::load_netcdf_frames(file, opts.variable.as_deref())?.samples()
        }
        None => load_samples_as(file, f, opts)?,
        Some(dt) => load_frames(file, f, &opts.raster, dt)?.samples(),
    };
    if opts.variable.is_some() && f != F::Netcdf {
        return Err(LoadError::Data {
            path: file.to_path_buf(),
            message: format!("a variable names a NetCDF variable; this file is {f}"),
        });
    }
    Ok((samples, f))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_samples_load_a_survey_and_refuse_options_it_cannot_have() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("survey.csv");
        std::fs::write(&csv, "x,y,value\n0,0,1.5\n1,0,2.5\n0,2,3.5\n").unwrap();
        let opts = LoadOptions::default();
        let (s, f) = load_fit_samples(&csv, DataFormat::Auto, &opts).unwrap();
        assert_eq!(f, FileFormat::Csv);
        assert_eq!(s.values, vec![1.5, 2.5, 3.5]);
        assert_eq!(s.points[2], [0.0, 2.0, 0.0]);
        let with_variable = LoadOptions {
            variable: Some("chl".into()),
            ..LoadOptions::default()
        };
        let e = load_fit_samples(&csv, DataFormat::Auto, &with_variable).unwrap_err();
        assert!(
            e.to_string().contains("NetCDF variable") && e.to_string().contains("survey.csv"),
            "{e}"
        );
        let every_second = |dt: f64| LoadOptions {
            frame_interval: Some(dt),
            ..LoadOptions::default()
        };
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = load_fit_samples(&csv, DataFormat::Auto, &every_second(dt)).unwrap_err();
            assert!(e.to_string().contains("frame interval"), "{dt}: {e}");
        }
        // Scattered samples are not frames: an error, not a panic.
        assert!(load_fit_samples(&csv, DataFormat::Auto, &every_second(1.0)).is_err());
    }

    /// One validation, keyed by the option's config key, for every caller.
    #[test]
    fn options_are_validated_once_with_their_keys() {
        assert_eq!(LoadOptions::default().validate(), Ok(()));
        let mut o = LoadOptions::default();
        o.raster.cell = 0.0;
        assert_eq!(o.validate().unwrap_err().key, "raster_cell_size");
        let mut o = LoadOptions::default();
        o.raster.nodata = Some(f64::NAN);
        assert_eq!(o.validate().unwrap_err().key, "nodata");
        let o = LoadOptions {
            frame_interval: Some(-1.0),
            ..LoadOptions::default()
        };
        assert_eq!(o.validate().unwrap_err().key, "frame_interval");
    }
}
