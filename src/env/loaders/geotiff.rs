//! GeoTIFF rasters (the `tiff` crate): band 1 of the first image, any integer or float
//! sample type; ModelPixelScale + ModelTiepoint, or an axis-aligned ModelTransformation,
//! give the cell size and origin (north-up, south-up or east-to-west alike), GDAL's
//! nodata tag (42113) the no-data value.

use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

use super::{Georef, LoadError, Raster};

/// Where the cells of a GeoTIFF are, from its tags (GDAL's order: ModelPixelScale with
/// ModelTiepoint, else ModelTransformation). Pixels are areas (GDAL's default), so the
/// centre of pixel (row i, column j) is at raster point (I, J) = (j + ½, i + ½).
///
/// Either axis may run either way, and the cells keep their model coordinates (the
/// samples are put in increasing x and y by the raster code):
/// - ModelPixelScale (Sx, Sy): X = X₀ + (I − I₀)·Sx, Y = Y₀ − (J − J₀)·Sy, as the
///   GeoTIFF standard defines it — a positive Sy is the usual north-up raster (Y falls
///   row by row), a negative Sy a south-up one (the first row southernmost), a negative Sx
///   a raster whose columns run east to west. (GDAL, by default, reads a negative Sy as
///   north-up, contrary to the standard, because some writers got the sign wrong; it
///   honours it with `GTIFF_HONOUR_NEGATIVE_SCALEY=YES`. Here the standard holds.)
/// - ModelTransformation (what GDAL writes for a south-up raster): X = a·I + b·J + d,
///   Y = e·I + f·J + h; a rotated or sheared raster (b or e non-zero) is refused.
///
/// A zero or non-finite scale, or only one of ModelPixelScale and ModelTiepoint, is an
/// error. Without any of these tags, cell (i, j) is at (j·`cell`, i·`cell`).
fn georef(
    scale: Option<Vec<f64>>,
    tie: Option<Vec<f64>>,
    matrix: Option<Vec<f64>>,
    cell: f64,
) -> Result<Georef, String> {
    let usable = |v: f64| v.is_finite() && v != 0.0;
    match (scale, tie, matrix) {
        (Some(s), Some(t), _) if s.len() >= 2 && t.len() >= 6 => {
            if !(usable(s[0]) && usable(s[1])) {
                return Err(format!(
                    "ModelPixelScale ({}, {}) must be finite and non-zero",
                    s[0], s[1]
                ));
            }
            if t.iter().take(6).any(|v| !v.is_finite()) {
                return Err("ModelTiepoint has a non-finite entry".into());
            }
            // Raster point (I, J) = (t[0], t[1]) is at model (X, Y) = (t[3], t[4]).
            Ok(Georef {
                x0: t[3] + (0.5 - t[0]) * s[0],
                y0: t[4] - (0.5 - t[1]) * s[1],
                dx: s[0],
                dy: -s[1],
            })
        }
        (Some(s), Some(t), _) => Err(format!(
            "ModelPixelScale needs at least 2 numbers and ModelTiepoint 6, they have {} and {}",
            s.len(),
            t.len()
        )),
        (None, None, Some(m)) => {
            if m.len() != 16 || m.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "ModelTransformation must be 16 finite numbers, has {} ({m:?})",
                    m.len()
                ));
            }
            let (a, b, d, e, f, h) = (m[0], m[1], m[3], m[4], m[5], m[7]);
            if b != 0.0 || e != 0.0 {
                return Err(format!(
                    "ModelTransformation rotates or shears the raster (b = {b}, e = {e}): \
                     resample it to a north-up or south-up grid first (gdalwarp)"
                ));
            }
            if !(usable(a) && usable(f)) {
                return Err(format!(
                    "ModelTransformation's cell size ({a}, {f}) must be non-zero"
                ));
            }
            Ok(Georef {
                x0: d + 0.5 * a,
                y0: h + 0.5 * f,
                dx: a,
                dy: f,
            })
        }
        (None, None, None) => Ok(Georef::plain(cell)),
        (None, Some(_), Some(_)) | (Some(_), None, Some(_)) => Err(
            "has ModelTransformation with only one of ModelPixelScale and ModelTiepoint: \
             cannot tell which places the cells"
                .into(),
        ),
        _ => {
            Err("has only one of ModelPixelScale and ModelTiepoint: cannot place the cells".into())
        }
    }
}

/// Reads a GeoTIFF, its cells placed by [`georef`]. Without georeferencing tags, cell
/// (row i, column j) is at (j·`cell`, i·`cell`), as for the other rasters.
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
    let matrix = dec.get_tag_f64_vec(Tag::ModelTransformationTag).ok();
    let georef = georef(scale, tie, matrix, cell).map_err(bad)?;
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
