//! GeoTIFF rasters (the `tiff` crate): band 1 of the first image, any integer or float
//! sample type; ModelPixelScale + ModelTiepoint give the cell size and origin, GDAL's
//! nodata tag (42113) the no-data value.

use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

use super::{Georef, LoadError, Raster};

/// Reads a GeoTIFF. Without georeferencing tags, cell (row i, column j) is at
/// (j·`cell`, i·`cell`), as for the other rasters.
pub fn read_geotiff(path: &Path, cell: f64) -> Result<Raster, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let file = std::fs::File::open(path).map_err(LoadError::read(path))?;
    let mut dec = Decoder::new(std::io::BufReader::new(file))
        .map_err(|e| bad(format!("not a readable TIFF: {e}")))?;
    let (w, h) = dec
        .dimensions()
        .map_err(|e| bad(format!("cannot read the image size: {e}")))?;
    let (cols, rows) = (w as usize, h as usize);
    // The size is bounded before the image is decoded: a compressed strip of a few bytes
    // can declare (and inflate to) any size.
    let limit = crate::limits::MAX_FIELD_CELLS;
    let cells = (rows as u64)
        .checked_mul(cols as u64)
        .filter(|&c| c > 0)
        .ok_or_else(|| bad(format!("image size {cols} x {rows} is unusable")))?;
    if cells > limit {
        return Err(bad(format!(
            "image size {cols} x {rows} = {cells} cells exceeds the limit of {limit} cells of a \
             field grid (refused before decoding)"
        )));
    }
    let cells = cells as usize;
    let image = dec
        .read_image()
        .map_err(|e| bad(format!("cannot decode band 1: {e}")))?;
    let len = match &image {
        DecodingResult::U8(v) => v.len(),
        DecodingResult::U16(v) => v.len(),
        DecodingResult::U32(v) => v.len(),
        DecodingResult::U64(v) => v.len(),
        DecodingResult::I8(v) => v.len(),
        DecodingResult::I16(v) => v.len(),
        DecodingResult::I32(v) => v.len(),
        DecodingResult::I64(v) => v.len(),
        DecodingResult::F16(v) => v.len(),
        DecodingResult::F32(v) => v.len(),
        DecodingResult::F64(v) => v.len(),
    };
    if len == 0 || !len.is_multiple_of(cells) {
        return Err(bad(format!(
            "band data has {len} values, not a multiple of {cols} x {rows}"
        )));
    }
    // Interleaved bands (chunky): band 1 is every spp-th value, taken before converting so
    // that the other bands are never widened to f64.
    let spp = len / cells;
    let values: Vec<f64> = match image {
        DecodingResult::U8(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::U16(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::U32(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::U64(v) => v.into_iter().step_by(spp).map(|x| x as f64).collect(),
        DecodingResult::I8(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::I16(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::I32(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::I64(v) => v.into_iter().step_by(spp).map(|x| x as f64).collect(),
        DecodingResult::F16(v) => v.into_iter().step_by(spp).map(|x| x.to_f64()).collect(),
        DecodingResult::F32(v) => v.into_iter().step_by(spp).map(f64::from).collect(),
        DecodingResult::F64(v) => v.into_iter().step_by(spp).collect(),
    };
    let scale = dec.get_tag_f64_vec(Tag::ModelPixelScaleTag).ok();
    let tie = dec.get_tag_f64_vec(Tag::ModelTiepointTag).ok();
    let georef = match (scale, tie) {
        (Some(s), Some(t)) if s.len() >= 2 && t.len() >= 6 => {
            if !(s[0].is_finite() && s[0] > 0.0 && s[1].is_finite() && s[1] > 0.0) {
                return Err(bad(format!(
                    "ModelPixelScale ({}, {}) must be finite and > 0",
                    s[0], s[1]
                )));
            }
            if t.iter().take(6).any(|v| !v.is_finite()) {
                return Err(bad("ModelTiepoint has a non-finite entry".into()));
            }
            // Raster point (I, J) is at model (X, Y); pixels are areas (GDAL's default), so
            // the centre of pixel (row i, column j) is half a cell in from its corner.
            Georef {
                x0: t[3] + (0.5 - t[0]) * s[0],
                y0: t[4] - (0.5 - t[1]) * s[1],
                dx: s[0],
                dy: -s[1],
            }
        }
        (None, None) => Georef::plain(cell),
        _ => {
            return Err(bad(
                "has only one of ModelPixelScale and ModelTiepoint: cannot place the cells".into(),
            ))
        }
    };
    let nodata = match dec.get_tag_ascii_string(Tag::GdalNodata) {
        Ok(s) => {
            let t = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            Some(
                t.parse::<f64>()
                    .map_err(|_| bad(format!("GDAL_NODATA tag {t:?} is not a number")))?,
            )
        }
        Err(_) => None,
    };
    Ok(Raster {
        rows,
        cols,
        values,
        georef,
        nodata,
    })
}
