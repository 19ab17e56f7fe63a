//! ESRI ASCII grids (`.asc`): a header of `ncols`, `nrows`, `xllcorner`/`xllcenter`,
//! `yllcorner`/`yllcenter`, `cellsize` and an optional `NODATA_value`, then `nrows` rows
//! of `ncols` numbers, the northernmost row first.
//!
//! The format fixes its axes' directions: y descends down the file (north row first) and
//! x ascends along a row; the raster code puts the cells in increasing y when it makes
//! samples or a grid of them, keeping each cell's position. There is no way to write an
//! ascending y or a descending x in the format, and a negative `cellsize` (which some
//! tools might mean as either) is refused rather than guessed at.

use std::path::Path;

use super::{Georef, LoadError, Raster};

pub fn read_asc(path: &Path) -> Result<Raster, LoadError> {
    let text = std::fs::read_to_string(path).map_err(LoadError::read(path))?;
    let at = |line: usize, message: String| LoadError::Data {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines().enumerate().peekable();
    let mut head: Vec<(String, f64, usize)> = Vec::new();
    // Header lines start with a letter; the data starts at the first line that does not.
    while let Some((n, line)) = lines.peek().copied() {
        let t = line.trim();
        if !t.starts_with(|c: char| c.is_ascii_alphabetic()) {
            break;
        }
        lines.next();
        let mut parts = t.split_whitespace();
        let key = parts.next().unwrap_or("").to_ascii_lowercase();
        let value = parts
            .next()
            .ok_or_else(|| at(n + 1, format!("{key}: no value")))?;
        let v: f64 = value
            .parse()
            .map_err(|_| at(n + 1, format!("{key}: {value:?} is not a number")))?;
        if !v.is_finite() {
            return Err(at(n + 1, format!("{key}: {value:?} is not finite")));
        }
        head.push((key, v, n + 1));
    }
    let get = |k: &str| head.iter().find(|h| h.0 == k).map(|h| (h.1, h.2));
    let need = |k: &str| {
        get(k).ok_or_else(|| LoadError::Data {
            path: path.to_path_buf(),
            message: format!("the header has no `{k}`"),
        })
    };
    let count = |k: &str| -> Result<usize, LoadError> {
        let (v, line) = need(k)?;
        if v < 1.0 || v.fract() != 0.0 || v > (1u64 << 32) as f64 {
            return Err(at(
                line,
                format!("{k} must be a whole number >= 1, got {v}"),
            ));
        }
        Ok(v as usize)
    };
    let cols = count("ncols")?;
    let rows = count("nrows")?;
    let (cell, cline) = need("cellsize")?;
    if cell <= 0.0 {
        return Err(at(cline, format!("cellsize must be > 0, got {cell}")));
    }
    // Lower-left corner of the lower-left cell, or its centre.
    let (x0, y_ll) = match (
        get("xllcorner"),
        get("yllcorner"),
        get("xllcenter"),
        get("yllcenter"),
    ) {
        (Some(x), Some(y), None, None) => (x.0 + 0.5 * cell, y.0 + 0.5 * cell),
        (None, None, Some(x), Some(y)) => (x.0, y.0),
        _ => {
            return Err(LoadError::Data {
                path: path.to_path_buf(),
                message: "the header needs xllcorner and yllcorner, or xllcenter and yllcenter"
                    .into(),
            })
        }
    };
    let nodata = get("nodata_value").map(|v| v.0);
    let limit = crate::limits::MAX_FIELD_CELLS;
    let total = rows
        .checked_mul(cols)
        .filter(|&c| c as u64 <= limit)
        .ok_or_else(|| LoadError::Data {
            path: path.to_path_buf(),
            message: format!(
                "{cols} x {rows} cells exceeds the limit of {limit} cells of a field grid"
            ),
        })?;
    // Each value takes at least two bytes of the text (a digit and a separator): a header
    // that promises more than the file holds reserves no more than the file could fill.
    let mut values = Vec::with_capacity(total.min(text.len() / 2 + 1));
    for (n, line) in lines {
        for tok in line.split_whitespace() {
            let v: f64 = tok
                .parse()
                .map_err(|_| at(n + 1, format!("{tok:?} is not a number")))?;
            if values.len() == total {
                return Err(at(n + 1, format!("more than {cols} x {rows} values")));
            }
            values.push(v);
        }
    }
    if values.len() != total {
        return Err(LoadError::Data {
            path: path.to_path_buf(),
            message: format!("{} values, the header says {cols} x {rows}", values.len()),
        });
    }
    Ok(Raster {
        rows,
        cols,
        values,
        georef: Georef {
            x0,
            // The first row is the northernmost.
            y0: y_ll + (rows - 1) as f64 * cell,
            dx: cell,
            dy: -cell,
        },
        nodata,
    })
}
