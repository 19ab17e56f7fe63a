//! Format detection: by content (magic numbers, header words), then by extension.

use std::io::Read;
use std::path::Path;

use super::LoadError;

/// The file formats the loaders read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    Csv,
    Ecomapper,
    RasterCsv,
    Npy,
    Npz,
    Geotiff,
    Asc,
    Netcdf,
}

impl FileFormat {
    /// Whether the format is a grid of cells (every format but scattered samples and
    /// EcoMapper logs): its default interpolation is "raster".
    pub fn is_raster(self) -> bool {
        !matches!(self, Self::Csv | Self::Ecomapper)
    }
}

impl std::fmt::Display for FileFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The names of the config's `format` key.
        f.write_str(match self {
            Self::Csv => "csv",
            Self::Ecomapper => "ecomapper",
            Self::RasterCsv => "raster_csv",
            Self::Npy => "npy",
            Self::Npz => "npz",
            Self::Geotiff => "geotiff",
            Self::Asc => "asc",
            Self::Netcdf => "netcdf",
        })
    }
}

/// Detects the format of `path` from its first bytes: NumPy, zip (`.npz`), TIFF and
/// NetCDF/HDF5 magic numbers; for text, an ESRI grid's `ncols`, an EcoMapper log's
/// `;`-separated header with `Latitude`, a CSV matrix (numbers only) or else scattered
/// samples with a header row. A binary file of no known kind is an error.
pub fn detect_format(path: &Path) -> Result<FileFormat, LoadError> {
    let mut head = Vec::with_capacity(4096);
    std::fs::File::open(path)
        .and_then(|f| f.take(4096).read_to_end(&mut head))
        .map_err(LoadError::read(path))?;
    let magic: [(&[u8], FileFormat); 9] = [
        (b"\x93NUMPY", FileFormat::Npy),
        (b"PK\x03\x04", FileFormat::Npz),
        (b"PK\x05\x06", FileFormat::Npz),
        (b"II*\x00", FileFormat::Geotiff),
        (b"MM\x00*", FileFormat::Geotiff),
        (b"II+\x00", FileFormat::Geotiff),
        (b"MM\x00+", FileFormat::Geotiff),
        (b"CDF", FileFormat::Netcdf),
        (b"\x89HDF\r\n\x1a\n", FileFormat::Netcdf),
    ];
    if let Some((_, f)) = magic.iter().find(|(m, _)| head.starts_with(m)) {
        return Ok(*f);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    // A text file may be cut mid-character at 4096 bytes: decode what is valid.
    let text = match std::str::from_utf8(&head) {
        Ok(t) => t,
        Err(e) if e.valid_up_to() > 0 && head.len() == 4096 => {
            std::str::from_utf8(&head[..e.valid_up_to()]).expect("valid prefix")
        }
        Err(_) => {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: format!(
                    "cannot detect the format: binary content of no known kind{}; set `format`",
                    ext.map_or(String::new(), |e| format!(" (extension .{e})"))
                ),
            })
        }
    };
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .unwrap_or("");
    let word = first
        .split_whitespace()
        .next()
        .unwrap_or("")
        .to_ascii_lowercase();
    if matches!(word.as_str(), "ncols" | "nrows") || ext.as_deref() == Some("asc") {
        return Ok(FileFormat::Asc);
    }
    if first.contains(';') && first.contains("Latitude") {
        return Ok(FileFormat::Ecomapper);
    }
    let numeric = !first.is_empty() && first.split(',').all(|f| f.trim().parse::<f64>().is_ok());
    Ok(if numeric {
        FileFormat::RasterCsv
    } else {
        FileFormat::Csv
    })
}
