//! Where a grid's blocked cells come from: a mask raster, GeoJSON polygons, or a raster
//! field's own no-data cells. Each gives a 2-D mask broadcast over the grid's third axis
//! (depth or time).
//!
//! Coordinates: a mask raster and polygons are read in the field's own coordinates (the
//! grid's workspace units: a GeoTIFF's or NetCDF's georeferenced x and y, an ESRI grid's
//! corner-based ones, a bare array's index × cell size). The engine does not reproject:
//! RFC 7946 GeoJSON is WGS84 longitude/latitude, while a field is often UTM metres, and
//! polygons that do not overlap the grid at all — the mark of another coordinate system —
//! are refused with a message saying how to reproject them (e.g. `ogr2ogr -t_srs`).

use std::path::Path;

use geo::coordinate_position::CoordPos;
use geo::{BoundingRect, CoordinatePosition, Validation};
use serde::{Deserialize, Serialize};

use super::CellMask;
use crate::env::loaders::{load_gridded_as, resolve_format, DataFormat, Gridded, LoadOptions};
use crate::env::Grid;

/// `[environment] blocked`: which side of GeoJSON polygons is blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockedSide {
    /// Everything outside the polygons (the lake is the polygon, islands its holes).
    #[default]
    Outside,
    /// The polygons' insides (no-go zones on open water).
    Inside,
}

/// `[environment] no_data`: what a raster field's no-data cells are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoData {
    /// Filled from the nearest data (today's fields, the default).
    #[default]
    Interpolate,
    /// Blocked cells: land around a lake.
    Obstacle,
}

/// The mask an obstacles file gives on `grid`: GeoJSON (by the extension `.geojson` or
/// `.json`, or text opening with `{`) or a raster in any format the loaders read (read
/// with `opts`). An error is a message about the file; the caller names it.
pub fn load(
    file: &Path,
    grid: &Grid,
    side: BlockedSide,
    opts: &LoadOptions,
) -> Result<CellMask, String> {
    if is_geojson(file)? {
        let text = std::fs::read_to_string(file).map_err(|e| format!("cannot read: {e}"))?;
        return from_geojson(&text, grid, side);
    }
    let used = resolve_format(file, DataFormat::Auto).map_err(strip(file))?;
    if !used.is_raster() {
        return Err(format!(
            "{used} holds scattered samples: an obstacles file is a mask raster (raster_csv, npy, npz, geotiff, asc, netcdf) or GeoJSON polygons"
        ));
    }
    let data = load_gridded_as(file, used, opts).map_err(strip(file))?;
    if data.three_d {
        return Err("a mask raster is 2-D (x, y): it blocks a cell at every depth".into());
    }
    // Non-zero is blocked; so is no data, the outside of a surveyed area.
    from_gridded(&data, grid, |v| v.is_nan() || v != 0.0)
}

/// A loader's error without the path it starts with (the caller names the file once).
fn strip(file: &Path) -> impl Fn(crate::env::loaders::LoadError) -> String + '_ {
    move |e| {
        let s = e.to_string();
        let prefix = format!("{}: ", file.display());
        s.strip_prefix(&prefix).map(str::to_string).unwrap_or(s)
    }
}

pub fn is_geojson(file: &Path) -> Result<bool, String> {
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext.eq_ignore_ascii_case("geojson") || ext.eq_ignore_ascii_case("json") {
        return Ok(true);
    }
    use std::io::Read;
    let mut head = [0u8; 64];
    let n = std::fs::File::open(file)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| format!("cannot read: {e}"))?;
    Ok(head[..n]
        .iter()
        .find(|b| !b.is_ascii_whitespace())
        .is_some_and(|&b| b == b'{'))
}

/// For each x index of the grid, the index of the nearest coordinate on the increasing
/// axis `axis` — or `None` if a grid position lies beyond half a spacing past either end
/// (the raster does not cover the grid). A one-cell axis covers every position.
fn nearest(axis: &[f64], positions: impl Iterator<Item = f64>) -> Option<Vec<usize>> {
    let n = axis.len();
    let half = |i: usize| {
        if n == 1 {
            f64::INFINITY
        } else if i == 0 {
            (axis[1] - axis[0]) / 2.0
        } else {
            (axis[n - 1] - axis[n - 2]) / 2.0
        }
    };
    // A grid laid out over the raster's cells lands on them up to rounding.
    let (lo, hi) = (
        axis[0] - half(0) * (1.0 + 1e-9),
        axis[n - 1] + half(n - 1) * (1.0 + 1e-9),
    );
    positions
        .map(|p| {
            if !(p >= lo && p <= hi) {
                return None;
            }
            let i = axis.partition_point(|&a| a < p);
            Some(match i {
                0 => 0,
                i if i == n => n - 1,
                i if p - axis[i - 1] <= axis[i] - p => i - 1,
                i => i,
            })
        })
        .collect()
}

/// The mask of a 2-D raster on `grid`, cell (ix, iy) blocked when `blocked(value)` of
/// the raster cell nearest to its centre. The raster must cover the grid's x-y extent in
/// the grid's coordinates (georeferenced like the field), or else have exactly the grid's
/// x-y cell counts (aligned with it cell for cell).
pub fn from_gridded(
    data: &Gridded,
    grid: &Grid,
    blocked: impl Fn(f64) -> bool,
) -> Result<CellMask, String> {
    let [rx, ry, _] = data.dims();
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let along = |d: usize, n: usize| {
        nearest(
            &data.axes[d],
            (0..n).map(|i| grid.origin[d] + grid.step[d] * i as f64),
        )
    };
    let (ix, iy) = match (along(0, nx), along(1, ny)) {
        (Some(ix), Some(iy)) => (ix, iy),
        _ if (rx, ry) == (nx, ny) => ((0..nx).collect(), (0..ny).collect()),
        _ => {
            let span =
                |d: usize, a: &[f64]| format!("{} {}..{}", ["x", "y"][d], a[0], a[a.len() - 1]);
            let gspan = |d: usize, n: usize| {
                format!(
                    "{} {}..{}",
                    ["x", "y"][d],
                    grid.origin[d],
                    grid.origin[d] + grid.step[d] * (n - 1) as f64
                )
            };
            return Err(format!(
                "a mask of {rx} × {ry} cells ({}, {}) neither has the grid's {nx} × {ny} cells nor covers its extent ({}, {}): give a mask aligned with the field's grid or georeferenced like it",
                span(0, &data.axes[0]),
                span(1, &data.axes[1]),
                gspan(0, nx),
                gspan(1, ny)
            ));
        }
    };
    let xy: Vec<bool> = (0..nx * ny)
        .map(|c| blocked(data.values[iy[c / nx] * rx + ix[c % nx]]))
        .collect();
    Ok(CellMask::broadcast_xy(grid.dims, &xy))
}

/// The mask of a time-varying field's no-data cells: an x-y cell with no data in every
/// frame is land (a cell missing in some frames only — a cloud gap — stays water, filled
/// as the field fills it). `frames` is (t, y, x) on the grid's own x-y cells.
pub fn from_frames(frames: &crate::env::loaders::Frames, grid: &Grid) -> CellMask {
    let plane = frames.nx * frames.ny;
    debug_assert_eq!(plane, (grid.dims[0] * grid.dims[1]) as usize);
    let xy: Vec<bool> = (0..plane)
        .map(|c| (0..frames.nt).all(|t| frames.data[t * plane + c].is_nan()))
        .collect();
    CellMask::broadcast_xy(grid.dims, &xy)
}

/// The mask GeoJSON polygons give on `grid`: a cell whose centre lies inside a polygon
/// or on its boundary (holes excluded) is inside; `side` says which side is blocked.
/// Every geometry must be a Polygon or MultiPolygon (in a Feature, a FeatureCollection
/// or a GeometryCollection), each valid (closed rings, no self-intersection).
pub fn from_geojson(text: &str, grid: &Grid, side: BlockedSide) -> Result<CellMask, String> {
    let gj: geojson::GeoJson = text
        .parse()
        .map_err(|e| format!("not valid GeoJSON: {e}"))?;
    let mut polys = Vec::new();
    match gj {
        geojson::GeoJson::Geometry(g) => collect(&g, "the geometry", &mut polys)?,
        geojson::GeoJson::Feature(f) => {
            if let Some(g) = &f.geometry {
                collect(g, "the feature", &mut polys)?
            }
        }
        geojson::GeoJson::FeatureCollection(fc) => {
            for (i, f) in fc.features.iter().enumerate() {
                if let Some(g) = &f.geometry {
                    collect(g, &format!("feature {i}"), &mut polys)?;
                }
            }
        }
    }
    if polys.is_empty() {
        return Err("holds no Polygon or MultiPolygon: nothing bounds an area".into());
    }
    let rects: Vec<geo::Rect> = polys
        .iter()
        .map(|p| p.bounding_rect().expect("a valid polygon has points"))
        .collect();
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let x = |i: usize| grid.origin[0] + grid.step[0] * i as f64;
    let y = |i: usize| grid.origin[1] + grid.step[1] * i as f64;
    let (gx0, gx1, gy0, gy1) = (x(0), x(nx - 1), y(0), y(ny - 1));
    let (hx, hy) = (grid.step[0] / 2.0, grid.step[1] / 2.0);
    let overlaps = rects.iter().any(|r| {
        r.min().x <= gx1 + hx
            && r.max().x >= gx0 - hx
            && r.min().y <= gy1 + hy
            && r.max().y >= gy0 - hy
    });
    if !overlaps {
        let (mut lo, mut hi) = (rects[0].min(), rects[0].max());
        for r in &rects {
            lo = geo::coord! { x: lo.x.min(r.min().x), y: lo.y.min(r.min().y) };
            hi = geo::coord! { x: hi.x.max(r.max().x), y: hi.y.max(r.max().y) };
        }
        return Err(format!(
            "the polygons (x {}..{}, y {}..{}) do not overlap the field's grid (x {gx0}..{gx1}, y {gy0}..{gy1}): they are in another coordinate system. Polygons are read in the field's coordinates, with no reprojection (RFC 7946 GeoJSON is WGS84 longitude/latitude; a field is often UTM metres): reproject the file to the field's CRS, e.g. `ogr2ogr -t_srs EPSG:<the field's> out.geojson in.geojson`",
            lo.x, hi.x, lo.y, hi.y
        ));
    }
    use rayon::prelude::*;
    let xy: Vec<bool> = (0..nx * ny)
        .into_par_iter()
        .map(|c| {
            let p = geo::coord! { x: x(c % nx), y: y(c / nx) };
            let inside = polys.iter().zip(&rects).any(|(poly, r)| {
                p.x >= r.min().x
                    && p.x <= r.max().x
                    && p.y >= r.min().y
                    && p.y <= r.max().y
                    && poly.coordinate_position(&p) != CoordPos::Outside
            });
            inside == (side == BlockedSide::Inside)
        })
        .collect();
    Ok(CellMask::broadcast_xy(grid.dims, &xy))
}

/// Appends `g`'s polygons to `out`; `what` names it in errors.
fn collect(g: &geojson::Geometry, what: &str, out: &mut Vec<geo::Polygon>) -> Result<(), String> {
    use geojson::GeometryValue as V;
    let check = |p: geo::Polygon, out: &mut Vec<geo::Polygon>| {
        if let Err(e) = p.check_validation() {
            return Err(format!("{what}: an invalid polygon: {e}"));
        }
        out.push(p);
        Ok(())
    };
    match &g.value {
        V::Polygon { .. } => {
            let p = geo::Polygon::try_from(&g.value).map_err(|e| format!("{what}: {e}"))?;
            check(p, out)
        }
        V::MultiPolygon { .. } => {
            let m = geo::MultiPolygon::try_from(&g.value).map_err(|e| format!("{what}: {e}"))?;
            m.0.into_iter().try_for_each(|p| check(p, out))
        }
        V::GeometryCollection { geometries } => {
            geometries.iter().try_for_each(|g| collect(g, what, out))
        }
        other => Err(format!(
            "{what} is a {}: only Polygon and MultiPolygon bound an area",
            other.type_name()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(nx: u32, ny: u32) -> Grid {
        Grid {
            dims: [nx, ny, 2],
            origin: [10.0, 20.0, 0.0],
            step: [2.0, 2.0, 1.0],
            actions: vec![[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]],
            blocked: None,
        }
    }

    fn blocked_xy(m: &CellMask, g: &Grid) -> Vec<[u32; 2]> {
        m.iter()
            .map(|c| g.coords(c))
            .filter(|c| c[2] == 0)
            .map(|c| [c[0], c[1]])
            .collect()
    }

    #[test]
    fn a_polygon_with_a_hole_blocks_outside_and_the_island() {
        // Grid x = 10, 12, ..., 20; y = 20, ..., 30 (6 × 6). The lake is the square
        // [11, 19]², the island the hole [14.5, 15.5]²: x-y cells inside the lake are
        // x, y ∈ {12, 14, 16, 18} + 20 offsets (4 × 4 = 16), none on the island (its
        // square holds no cell centre: centres are even, 14 < 14.5, 16 > 15.5). So 20
        // cells are blocked.
        let gj = r#"{"type":"Polygon","coordinates":[
            [[11,21],[19,21],[19,29],[11,29],[11,21]],
            [[14.5,24.5],[15.5,24.5],[15.5,25.5],[14.5,25.5],[14.5,24.5]]]}"#;
        let g = grid(6, 6);
        let m = from_geojson(gj, &g, BlockedSide::Outside).unwrap();
        assert_eq!(m.count(), 2 * 20);
        // Now an island over the cell (14, 24) = index (2, 2).
        let gj = gj.replace(
            "14.5,24.5],[15.5,24.5],[15.5,25.5],[14.5,25.5],[14.5,24.5",
            "13,23],[15,23],[15,25],[13,25],[13,23",
        );
        let m = from_geojson(&gj, &g, BlockedSide::Outside).unwrap();
        let b = blocked_xy(&m, &g);
        assert!(b.contains(&[2, 2]), "the island's cell is blocked");
        assert_eq!(b.len(), 21);
        let inside = from_geojson(&gj, &g, BlockedSide::Inside).unwrap();
        assert_eq!(inside.count(), 2 * (36 - 21));
    }

    #[test]
    fn geojson_errors_say_what_is_wrong() {
        let g = grid(4, 4);
        let e = |t: &str| from_geojson(t, &g, BlockedSide::Outside).unwrap_err();
        assert!(e("{\"type\":\"Polygon\",").contains("not valid GeoJSON"));
        assert!(e(r#"{"type":"FeatureCollection","features":[]}"#).contains("no Polygon"));
        let line = r#"{"type":"Feature","properties":{},"geometry":{"type":"LineString","coordinates":[[10,20],[12,22]]}}"#;
        assert!(e(line).contains("LineString"), "{}", e(line));
        // Longitude/latitude over a grid in metres far from them.
        let far = grid(4, 4);
        let lonlat = r#"{"type":"Polygon","coordinates":[[[-122.4,37.7],[-122.3,37.7],[-122.3,37.8],[-122.4,37.7]]]}"#;
        let m = from_geojson(lonlat, &far, BlockedSide::Outside).unwrap_err();
        assert!(
            m.contains("another coordinate system") && m.contains("ogr2ogr"),
            "{m}"
        );
        // A bow tie (self-intersecting ring).
        let bow = r#"{"type":"Polygon","coordinates":[[[10,20],[16,26],[16,20],[10,26],[10,20]]]}"#;
        assert!(e(bow).contains("invalid polygon"), "{}", e(bow));
    }

    #[test]
    fn nearest_maps_positions_to_raster_cells_and_refuses_uncovered_ones() {
        let axis = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(
            nearest(&axis, [-0.5, 0.4, 0.6, 2.5, 3.5].into_iter()),
            Some(vec![0, 0, 1, 2, 3])
        );
        assert_eq!(nearest(&axis, [3.6].into_iter()), None);
        assert_eq!(nearest(&axis, [-0.51].into_iter()), None);
    }

    #[test]
    fn a_mask_raster_aligns_by_coordinates_or_by_cell_counts() {
        let g = grid(3, 2);
        // Georeferenced like the grid, larger: x 8..22 by 2, y 20..22 by 2.
        let axes = [
            (0..8).map(|i| 8.0 + 2.0 * i as f64).collect::<Vec<_>>(),
            vec![20.0, 22.0],
            vec![0.0],
        ];
        let mut values = vec![0.0; 16];
        values[2] = 1.0; // x = 12, y = 20: the grid's (1, 0)
        values[8 + 1] = f64::NAN; // x = 10, y = 22: the grid's (0, 1), no data
        let data = Gridded::new(axes, values, false).unwrap();
        let m = from_gridded(&data, &g, |v| v.is_nan() || v != 0.0).unwrap();
        assert_eq!(blocked_xy(&m, &g), vec![[1, 0], [0, 1]]);
        // Same counts, other coordinates: cell for cell.
        let data = Gridded::new(
            [vec![0.0, 1.0, 2.0], vec![0.0, 1.0], vec![0.0]],
            vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            false,
        )
        .unwrap();
        let m = from_gridded(&data, &g, |v| v != 0.0).unwrap();
        assert_eq!(blocked_xy(&m, &g), vec![[2, 0]]);
        // Neither: a clear message with both sizes.
        let data = Gridded::new(
            [vec![0.0, 1.0], vec![0.0, 1.0], vec![0.0]],
            vec![0.0; 4],
            false,
        )
        .unwrap();
        let e = from_gridded(&data, &g, |v| v != 0.0).unwrap_err();
        assert!(
            e.contains("2 × 2 cells") && e.contains("3 × 2 cells"),
            "{e}"
        );
    }
}
