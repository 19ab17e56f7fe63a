//! Issue 26, part 4: rasters as they come. A file whose coordinates descend on an axis
//! (a north-up GeoTIFF or ESRI grid, a south-up GeoTIFF's negative scale or
//! ModelTransformation, a NetCDF variable stored north-first, east-to-west, bottom-up or
//! latest frame first) gives the engine the grid and the ground truth of the same field
//! stored ascending, cell for cell and bit for bit, under every interpolation, with its
//! cells where its georeferencing puts them. The formats without coordinates (a CSV
//! matrix, a bare `.npy`) have no axis to descend: their rows are positions, the first
//! southernmost, and the test pins that.

use std::path::Path;
use std::sync::Arc;

use gpomcp::config::Config;
use gpomcp::env::Environment;

const NAN: f64 = f64::NAN;

/// The field, south row first (row i is the i-th smallest y), west to east: irregular
/// values and one no-data cell, so the nearest-data filling and kNN's ties are exercised.
const W: [[f64; 5]; 4] = [
    [1.0, 4.0, 2.0, 8.0, 5.0],
    [7.0, 3.0, 9.0, 6.0, 0.5],
    [2.0, 6.0, NAN, 1.0, 4.0],
    [5.0, 8.0, 3.0, 7.0, 2.0],
];

/// The no-data cell's value by the raster rule: the mean of its four neighbours at one
/// cell (9, 6, 1 and 3 of [`W`]).
const FILL: f64 = 4.75;

/// The interpolations compared (a kNN with k = 3 meets many distance ties on a grid).
const HOW: [&str; 3] = [
    "interpolation = \"raster\"\n",
    "interpolation = \"knn\"\nk = 3\n",
    "interpolation = \"gp\"\n",
];

/// [`W`]'s rows in file order: south first, or north first (`north`); each row east to
/// west when `east_to_west`.
fn rows(north: bool, east_to_west: bool) -> Vec<Vec<f64>> {
    let mut r: Vec<Vec<f64>> = W.iter().map(|row| row.to_vec()).collect();
    if north {
        r.reverse();
    }
    if east_to_west {
        r.iter_mut().for_each(|row| row.reverse());
    }
    r
}

fn flat(r: &[Vec<f64>], nodata: f64) -> Vec<f64> {
    r.iter()
        .flatten()
        .map(|&v| if v.is_nan() { nodata } else { v })
        .collect()
}

fn config(dir: &Path, data: &str, keys: &str) -> Result<Config, gpomcp::config::ConfigError> {
    Config::from_toml(
        &format!(
            "[environment]\nkind = \"field\"\ndata = \"{data}\"\n{keys}[gp]\nmean = 4.0\noutputscale = 2.0\nlengthscale = 3.0\nnoise = 0.05\n[episode]\nsteps = 4\ntotal_simulations = 40\n"
        ),
        &dir.join("c.toml"),
    )
}

fn env(dir: &Path, data: &str, keys: &str) -> Arc<dyn Environment> {
    config(dir, data, keys)
        .unwrap_or_else(|e| panic!("{data}: {e}"))
        .environment()
        .expect("a field config has its field")
}

fn bits(env: &dyn Environment) -> Vec<u64> {
    env.truth_all().iter().map(|v| v.to_bits()).collect()
}

/// `file` and `reference` give the same grid (dims, origin, spacing) and the same ground
/// truth bit for bit, under every interpolation, at a grid twice as fine as the cells
/// (`cell_size` = half the spacing, so bilinear values between cells count too).
fn same_as(dir: &Path, file: &str, reference: &str, keys: &str, spacing: f64) {
    for how in HOW {
        let keys = format!("cell_size = {}\n{keys}{how}", spacing / 2.0);
        let (a, b) = (env(dir, file, &keys), env(dir, reference, &keys));
        let (ga, gb) = (a.grid(), b.grid());
        assert_eq!(
            (ga.dims, ga.origin, ga.step),
            (gb.dims, gb.origin, gb.step),
            "{file} vs {reference}, {how}"
        );
        assert_eq!(bits(&*a), bits(&*b), "{file} vs {reference}, {how}");
    }
}

/// At the cells' own spacing, with the grid's origin at the centre of the south-west cell
/// `sw`: the grid is [`W`]'s 5 × 4 cells and each planning cell is [`W`]'s value (the rule's
/// fill on the no-data cell), which no flipped read could give.
fn is_w(dir: &Path, file: &str, keys: &str, sw: [f64; 2], spacing: f64) {
    let e = env(
        dir,
        file,
        &format!("cell_size = {spacing}\n{keys}{}", HOW[0]),
    );
    let g = e.grid();
    assert_eq!(g.dims, [5, 4, 1], "{file}");
    assert_eq!([g.origin[0], g.origin[1]], sw, "{file}: origin");
    for (i, row) in W.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            let got = e.truth(g.cell([j as u32, i as u32, 0]));
            let want = if v.is_nan() { FILL } else { v };
            assert_eq!(got.to_bits(), want.to_bits(), "{file}: row {i}, column {j}");
        }
    }
}

/// A GeoTIFF of `r` (file row order) with the given georeferencing tags, −9999 no data.
fn tiff(
    path: &Path,
    r: &[Vec<f64>],
    scale: Option<[f64; 2]>,
    tie: [f64; 2],
    matrix: Option<[f64; 16]>,
) {
    use tiff::encoder::{colortype, TiffEncoder};
    use tiff::tags::Tag;
    let mut enc = TiffEncoder::new(std::fs::File::create(path).unwrap()).unwrap();
    let mut img = enc.new_image::<colortype::Gray64Float>(5, 4).unwrap();
    if let Some(s) = scale {
        img.encoder()
            .write_tag(Tag::ModelPixelScaleTag, &[s[0], s[1], 0.0][..])
            .unwrap();
        img.encoder()
            .write_tag(
                Tag::ModelTiepointTag,
                &[0.0f64, 0.0, 0.0, tie[0], tie[1], 0.0][..],
            )
            .unwrap();
    }
    if let Some(m) = matrix {
        img.encoder()
            .write_tag(Tag::ModelTransformationTag, &m[..])
            .unwrap();
    }
    img.encoder().write_tag(Tag::GdalNodata, "-9999").unwrap();
    img.write_data(&flat(r, -9999.0)).unwrap();
}

/// An axis-aligned ModelTransformation: X = a·I + d, Y = f·J + h.
fn matrix(a: f64, d: f64, f: f64, h: f64) -> [f64; 16] {
    let mut m = [0.0; 16];
    (m[0], m[3], m[5], m[7], m[15]) = (a, d, f, h, 1.0);
    m
}

/// GeoTIFF, 2 m cells covering x 300..310, y 392..400 (cell centres 301..309, 393..399):
/// north-up (positive ScaleY, rows north first), south-up (negative ScaleY as the
/// standard defines it, rows south first), columns east to west (negative ScaleX), and the
/// same three as a ModelTransformation (what GDAL writes for a south-up raster). Each is
/// the south-up file's field, and [`W`] at the cell centres.
#[test]
fn geotiff_north_up_south_up_and_east_to_west_are_one_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The reference: south-up by the standard's negative ScaleY; its tie point is the
    // top-left corner of the first (southernmost) row, (300, 392).
    tiff(
        &d.join("south.tif"),
        &rows(false, false),
        Some([2.0, -2.0]),
        [300.0, 392.0],
        None,
    );
    tiff(
        &d.join("north.tif"),
        &rows(true, false),
        Some([2.0, 2.0]),
        [300.0, 400.0],
        None,
    );
    tiff(
        &d.join("west.tif"),
        &rows(true, true),
        Some([-2.0, 2.0]),
        [310.0, 400.0],
        None,
    );
    tiff(
        &d.join("m-south.tif"),
        &rows(false, false),
        None,
        [0.0; 2],
        Some(matrix(2.0, 300.0, 2.0, 392.0)),
    );
    tiff(
        &d.join("m-north.tif"),
        &rows(true, false),
        None,
        [0.0; 2],
        Some(matrix(2.0, 300.0, -2.0, 400.0)),
    );
    tiff(
        &d.join("m-west.tif"),
        &rows(false, true),
        None,
        [0.0; 2],
        Some(matrix(-2.0, 310.0, 2.0, 392.0)),
    );
    for f in [
        "south.tif",
        "north.tif",
        "west.tif",
        "m-south.tif",
        "m-north.tif",
        "m-west.tif",
    ] {
        is_w(d, f, "", [301.0, 393.0], 2.0);
        same_as(d, f, "south.tif", "", 2.0);
    }
    // A rotated raster, a zero scale and a short transformation are refused, naming the file.
    let mut rotated = matrix(2.0, 300.0, 2.0, 392.0);
    rotated[1] = 0.5;
    tiff(
        &d.join("rot.tif"),
        &rows(false, false),
        None,
        [0.0; 2],
        Some(rotated),
    );
    tiff(
        &d.join("zero.tif"),
        &rows(false, false),
        Some([2.0, 0.0]),
        [300.0, 392.0],
        None,
    );
    for (f, why) in [("rot.tif", "rotates or shears"), ("zero.tif", "non-zero")] {
        let e = config(d, f, "").unwrap_err().to_string();
        assert!(e.contains(f) && e.contains(why), "{f}: {e}");
    }
}

/// An ESRI grid is north row first by definition (y descending): read as the south-up
/// GeoTIFF of the same cells, and its origin is the south-west cell's centre from
/// `xllcorner`/`yllcorner` + half a cell.
#[test]
fn esri_grid_north_first_is_the_ascending_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    tiff(
        &d.join("south.tif"),
        &rows(false, false),
        Some([2.0, -2.0]),
        [300.0, 392.0],
        None,
    );
    let text: Vec<String> = rows(true, false)
        .iter()
        .map(|row| {
            flat(std::slice::from_ref(row), -9999.0)
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    std::fs::write(
        d.join("g.asc"),
        format!(
            "ncols 5\nnrows 4\nxllcorner 300\nyllcorner 392\ncellsize 2\nNODATA_value -9999\n{}\n",
            text.join("\n")
        ),
    )
    .unwrap();
    is_w(d, "g.asc", "", [301.0, 393.0], 2.0);
    same_as(d, "g.asc", "south.tif", "", 2.0);
}

/// A CSV matrix and a bare `.npy` have no coordinates: their first row is at y = 0 and
/// each next row one cell north, so a matrix written north row first is the field
/// mirrored (nothing in the file says otherwise; the loaders' doc comments say so).
#[test]
fn formats_without_coordinates_have_no_descending_axis() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let csv = |r: &[Vec<f64>]| {
        r.iter()
            .map(|row| {
                row.iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    std::fs::write(d.join("south.csv"), csv(&rows(false, false))).unwrap();
    std::fs::write(d.join("north.csv"), csv(&rows(true, false))).unwrap();
    let v = flat(&rows(false, false), NAN);
    let mut header = "{'descr': '<f8', 'fortran_order': False, 'shape': (4, 5), }".to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend((header.len() as u16).to_le_bytes());
    npy.extend(header.as_bytes());
    npy.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    std::fs::write(d.join("south.npy"), npy).unwrap();
    let keys = "raster_cell_size = 2.0\n";
    is_w(d, "south.csv", keys, [0.0, 0.0], 2.0);
    is_w(d, "south.npy", keys, [0.0, 0.0], 2.0);
    let mirrored = env(d, "north.csv", &format!("cell_size = 2.0\n{keys}"));
    let g = mirrored.grid();
    assert_eq!(g.origin, [0.0; 3]);
    // Row 0 of the file (W's northernmost row) is at y = 0.
    for (j, &v) in W[3].iter().enumerate() {
        assert_eq!(mirrored.truth(g.cell([j as u32, 0, 0])), v);
    }
}

/// NetCDF, static: a (y, x) variable with y decreasing, x decreasing or both, and a
/// (z, y, x) variable with z decreasing too, are the ascending file's field, with the
/// same origin (the coordinates' minima).
#[cfg(feature = "netcdf")]
#[test]
fn netcdf_static_descending_axes_are_the_ascending_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let up = |n: usize, c0: f64| (0..n).map(|i| c0 + 2.0 * i as f64).collect::<Vec<f64>>();
    let rev = |v: &[f64]| v.iter().rev().copied().collect::<Vec<f64>>();
    let (xs, ys, zs) = (up(5, 10.0), up(4, 40.0), up(3, 0.0));
    // Layer k of the 3-D variable is W + 10 k (the no-data cell in every layer).
    let write = |name: &str, x: &[f64], y: &[f64], z: Option<&[f64]>| {
        let _nc = gpomcp::env::loaders::netcdf::lock();
        let mut f = netcdf::create(d.join(name)).unwrap();
        let layers = z.map_or(1, |z| z.len());
        if let Some(z) = z {
            f.add_dimension("z", z.len()).unwrap();
            f.add_variable::<f64>("z", &["z"])
                .unwrap()
                .put_values(z, ..)
                .unwrap();
        }
        f.add_dimension("y", 4).unwrap();
        f.add_dimension("x", 5).unwrap();
        f.add_variable::<f64>("x", &["x"])
            .unwrap()
            .put_values(x, ..)
            .unwrap();
        f.add_variable::<f64>("y", &["y"])
            .unwrap()
            .put_values(y, ..)
            .unwrap();
        // The value at coordinate (x, y, z) is W's at that cell, whatever the file order.
        let mut vals = Vec::new();
        for k in 0..layers {
            let zk = z.map_or(0.0, |z| z[k]);
            for &yi in y {
                for &xj in x {
                    let (i, j) = (((yi - 40.0) / 2.0) as usize, ((xj - 10.0) / 2.0) as usize);
                    vals.push(W[i][j] + 10.0 * zk / 2.0);
                }
            }
        }
        let dims: &[&str] = if z.is_some() {
            &["z", "y", "x"]
        } else {
            &["y", "x"]
        };
        let mut v = f.add_variable::<f64>("chl", dims).unwrap();
        v.put_attribute("_FillValue", -999.0f64).unwrap();
        let vals: Vec<f64> = vals
            .iter()
            .map(|&v| if v.is_nan() { -999.0 } else { v })
            .collect();
        v.put_values(&vals, ..).unwrap();
    };
    write("up.nc", &xs, &ys, None);
    write("north.nc", &xs, &rev(&ys), None);
    write("west.nc", &rev(&xs), &ys, None);
    write("both.nc", &rev(&xs), &rev(&ys), None);
    let keys = "variable = \"chl\"\n";
    for f in ["up.nc", "north.nc", "west.nc", "both.nc"] {
        is_w(d, f, keys, [10.0, 40.0], 2.0);
        same_as(d, f, "up.nc", keys, 2.0);
    }
    write("up3.nc", &xs, &ys, Some(&zs));
    write("down3.nc", &rev(&xs), &rev(&ys), Some(&rev(&zs)));
    same_as(d, "down3.nc", "up3.nc", keys, 2.0);
    let e = env(d, "down3.nc", &format!("cell_size = 2.0\n{keys}{}", HOW[0]));
    assert_eq!(
        (e.grid().dims, e.grid().origin),
        ([5, 4, 3], [10.0, 40.0, 0.0])
    );
    // Layer 2 (z = 4) of cell (1, 3) is W[3][1] + 20.
    assert_eq!(e.truth(e.grid().cell([1, 3, 2])), W[3][1] + 20.0);
}

/// NetCDF, time-varying: frames stored latest first (a decreasing time coordinate), with
/// y decreasing too, are the ascending file's frames bit for bit (times from 0).
#[cfg(feature = "netcdf")]
#[test]
fn netcdf_frames_latest_first_are_read_in_time_order() {
    use gpomcp::env::loaders::netcdf::load_netcdf_frames;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let value = |x: f64, y: f64, t: f64| x + 10.0 * y + 100.0 * t;
    let write = |name: &str, ts: &[f64], ys: &[f64]| {
        let _nc = gpomcp::env::loaders::netcdf::lock();
        let mut f = netcdf::create(d.join(name)).unwrap();
        let xs = [0.0, 3.0, 6.0];
        f.add_dimension("time", ts.len()).unwrap();
        f.add_dimension("y", ys.len()).unwrap();
        f.add_dimension("x", 3).unwrap();
        let mut t = f.add_variable::<f64>("time", &["time"]).unwrap();
        t.put_attribute("units", "days since 2026-01-01").unwrap();
        t.put_values(ts, ..).unwrap();
        f.add_variable::<f64>("y", &["y"])
            .unwrap()
            .put_values(ys, ..)
            .unwrap();
        f.add_variable::<f64>("x", &["x"])
            .unwrap()
            .put_values(&xs, ..)
            .unwrap();
        let mut vals = Vec::new();
        for &t in ts {
            for &y in ys {
                for &x in &xs {
                    vals.push(value(x, y, t));
                }
            }
        }
        f.add_variable::<f64>("chl", &["time", "y", "x"])
            .unwrap()
            .put_values(&vals, ..)
            .unwrap();
    };
    // Unevenly spaced times (a missing day) so the frames keep their own times.
    write("up.nc", &[10.0, 11.0, 13.0], &[0.0, 3.0]);
    write("down.nc", &[13.0, 11.0, 10.0], &[3.0, 0.0]);
    let (up, down) = (
        load_netcdf_frames(&d.join("up.nc"), Some("chl")).unwrap(),
        load_netcdf_frames(&d.join("down.nc"), Some("chl")).unwrap(),
    );
    assert_eq!(up, down);
    assert_eq!(up.times, Some(vec![0.0, 1.0, 3.0]));
    // Frame 2 (day 13), row 1 (y = 3), column 2 (x = 6): the formula there.
    assert_eq!(down.at(2, 1, 2), value(6.0, 3.0, 13.0));
}
