//! NetCDF field data (feature `netcdf`): a file written with the same crate from an analytic
//! field, read back by name with its CF coordinates and fill value; a (time, y, x) variable
//! as a time-varying environment checked against the formula between frames.
#![cfg(feature = "netcdf")]

use gpomcp::env::field::StaticField;
use gpomcp::env::loaders::netcdf::{load_netcdf, load_netcdf_frames};
use gpomcp::env::loaders::{detect_format, FileFormat};
use gpomcp::env::Environment;

fn field(x: f64, y: f64, t: f64) -> f64 {
    10.0 + (x / 20.0 + 0.3 * t).sin() * (y / 30.0).cos() + 0.2 * t
}

/// (time, y, x) = (4, 6, 5): x = 100 + 10 j, y = 50 + 10 i, t = 3 h steps; a 2-D
/// `depth` variable with a fill value at (1, 2).
fn write(path: &std::path::Path) {
    // libnetcdf is not thread-safe: one caller at a time, the loader included.
    let _nc = gpomcp::env::loaders::netcdf::lock();
    let mut f = netcdf::create(path).unwrap();
    f.add_dimension("time", 4).unwrap();
    f.add_dimension("y", 6).unwrap();
    f.add_dimension("x", 5).unwrap();
    let xs: Vec<f64> = (0..5).map(|j| 100.0 + 10.0 * j as f64).collect();
    let ys: Vec<f64> = (0..6).map(|i| 50.0 + 10.0 * i as f64).collect();
    let ts: Vec<f64> = (0..4).map(|k| 3.0 * k as f64).collect();
    let mut v = f.add_variable::<f64>("x", &["x"]).unwrap();
    v.put_values(&xs, ..).unwrap();
    let mut v = f.add_variable::<f64>("y", &["y"]).unwrap();
    v.put_values(&ys, ..).unwrap();
    let mut v = f.add_variable::<f64>("time", &["time"]).unwrap();
    v.put_attribute("units", "hours since 2026-01-01").unwrap();
    v.put_values(&ts, ..).unwrap();
    let mut chl = Vec::new();
    for &t in &ts {
        for &y in &ys {
            for &x in &xs {
                chl.push(field(x, y, t) as f32);
            }
        }
    }
    let mut v = f.add_variable::<f32>("chl", &["time", "y", "x"]).unwrap();
    v.put_values(&chl, ..).unwrap();
    let mut depth: Vec<f64> = (0..30).map(|k| k as f64).collect();
    depth[7] = -999.0;
    let mut v = f.add_variable::<f64>("depth", &["y", "x"]).unwrap();
    v.put_attribute("_FillValue", -999.0f64).unwrap();
    v.put_values(&depth, ..).unwrap();
}

#[test]
fn netcdf_variable_coordinates_fill_values_and_time_axis() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("model.nc");
    write(&p);
    assert_eq!(detect_format(&p).unwrap(), FileFormat::Netcdf);
    // The 2-D variable: samples at the coordinates, the fill value left out.
    let s = load_netcdf(&p, Some("depth"), None).unwrap();
    assert_eq!(s.len(), 29);
    assert_eq!(s.points[0], [100.0, 50.0, 0.0]);
    assert_eq!(s.points[7], [130.0, 60.0, 0.0]); // index 8: row 1, column 3
    assert_eq!(s.values[7], 8.0);
    // Two data variables: one must be named; a time axis needs time_step.
    let e = load_netcdf(&p, None, None).unwrap_err().to_string();
    assert!(
        e.contains("model.nc") && e.contains("chl") && e.contains("depth"),
        "{e}"
    );
    let e = load_netcdf(&p, Some("chl"), None).unwrap_err().to_string();
    assert!(e.contains("time_step"), "{e}");
    let e = load_netcdf(&p, Some("nope"), None).unwrap_err().to_string();
    assert!(e.contains("no variable \"nope\""), "{e}");
    // The time-varying variable against the formula between frames.
    let frames = load_netcdf_frames(&p, Some("chl")).unwrap();
    assert_eq!(
        (
            frames.nt,
            frames.ny,
            frames.nx,
            frames.cell,
            frames.interval
        ),
        (4, 6, 5, 10.0, 3.0)
    );
    let env = StaticField::time_varying("model", &frames, 1.0, None).unwrap();
    let g = env.grid();
    assert_eq!(g.dims, [5, 6, 10]);
    for c in 0..g.num_cells() as u32 {
        let [x, y, t] = g.point(c);
        // Positions are shifted to start at 0.
        let (xa, ya) = (x + 100.0, y + 50.0);
        let k = ((t / 3.0).floor() as usize).min(2);
        let w = (t - 3.0 * k as f64) / 3.0;
        let f = |tt: f64| field(xa, ya, tt) as f32 as f64;
        let expect = (1.0 - w) * f(3.0 * k as f64) + w * f(3.0 * (k + 1) as f64);
        assert!(
            (env.truth(c) - expect).abs() < 1e-9,
            "{x} {y} {t}: {} vs {expect}",
            env.truth(c)
        );
    }
    // A damaged file is an error, not a panic.
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&p, &bytes).unwrap();
    assert!(load_netcdf(&p, Some("depth"), None).is_err());
}

/// CF packing: an i16 variable stored as round((f − 20) / 0.01) with `scale_factor` 0.01,
/// `add_offset` 20, a `_FillValue`, a `missing_value` list and a `valid_min`; read back as
/// stored × 0.01 + 20 (within half a step of the field), the masked cells left out.
#[test]
fn netcdf_packed_values_are_unpacked_and_masked_as_cf_says() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("packed.nc");
    let sst = |i: usize, j: usize| 20.0 + 3.0 * ((i as f64) / 4.0).sin() + 0.5 * j as f64;
    let (ny, nx) = (5, 6);
    let mut stored: Vec<i16> = Vec::new();
    for i in 0..ny {
        for j in 0..nx {
            stored.push(((sst(i, j) - 20.0) / 0.01).round() as i16);
        }
    }
    stored[3] = -32767; // _FillValue
    stored[10] = -32000; // one of missing_value's
    stored[11] = -5000; // below valid_min
    {
        // libnetcdf is not thread-safe: one caller at a time, the loader included.
        let _nc = gpomcp::env::loaders::netcdf::lock();
        let mut f = netcdf::create(&p).unwrap();
        f.add_dimension("y", ny).unwrap();
        f.add_dimension("x", nx).unwrap();
        let mut v = f.add_variable::<i16>("sst", &["y", "x"]).unwrap();
        v.put_attribute("_FillValue", -32767i16).unwrap();
        v.put_attribute("missing_value", vec![-32000i16, -31000])
            .unwrap();
        v.put_attribute("valid_min", -4000i16).unwrap();
        v.put_attribute("scale_factor", 0.01f64).unwrap();
        v.put_attribute("add_offset", 20.0f64).unwrap();
        v.put_values(&stored, ..).unwrap();
    }
    let s = load_netcdf(&p, Some("sst"), None).unwrap();
    assert_eq!(s.len(), ny * nx - 3);
    let mut k = 0;
    for i in 0..ny {
        for j in 0..nx {
            let idx = i * nx + j;
            if [3, 10, 11].contains(&idx) {
                continue;
            }
            assert_eq!(s.points[k], [j as f64, i as f64, 0.0]);
            assert_eq!(s.values[k], stored[idx] as f64 * 0.01 + 20.0);
            assert!((s.values[k] - sst(i, j)).abs() <= 0.005 + 1e-12);
            k += 1;
        }
    }
    // A user's nodata is in unpacked units.
    let first = s.values[0];
    assert_eq!(
        load_netcdf(&p, Some("sst"), Some(first)).unwrap().len(),
        s.len() - 1
    );
    // `gpomcp fit --variable` reads the same decoded values; a wrong name is an error.
    let out = crate::common::gpomcp()
        .args(["fit", "--data"])
        .arg(&p)
        .args(["--variable", "sst"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && stdout.contains("[gp]"), "{stdout}");
    assert!(
        stdout.contains(&format!("{} samples", ny * nx - 3)),
        "{stdout}"
    );
    let out = crate::common::gpomcp()
        .args(["fit", "--data"])
        .arg(&p)
        .args(["--variable", "nope"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("\"nope\""),
        "{stderr}"
    );
    // A packing attribute that is not one number is refused by name.
    {
        let mut f = netcdf::append(&p).unwrap();
        let mut v = f.variable_mut("sst").unwrap();
        v.put_attribute("scale_factor", vec![0.01f64, 0.02])
            .unwrap();
    }
    let e = load_netcdf(&p, Some("sst"), None).unwrap_err().to_string();
    assert!(e.contains("scale_factor") && e.contains("packed.nc"), "{e}");
}

/// A (time, y, x) variable with `times` on its time coordinate (x = 10 j, y = 10 i).
fn write_frames(path: &std::path::Path, times: &[f64]) {
    write_frames_on(path, times, &[0.0, 10.0, 20.0, 30.0], &[0.0, 10.0, 20.0]);
}

/// The same field on coordinates `xs`, `ys` in the file's order (each value is the field
/// at its own coordinates, so a file written north-first holds the same field).
fn write_frames_on(path: &std::path::Path, times: &[f64], xs: &[f64], ys: &[f64]) {
    // libnetcdf is not thread-safe: one caller at a time, the loader included.
    let _nc = gpomcp::env::loaders::netcdf::lock();
    let mut f = netcdf::create(path).unwrap();
    f.add_dimension("time", times.len()).unwrap();
    f.add_dimension("y", ys.len()).unwrap();
    f.add_dimension("x", xs.len()).unwrap();
    let mut v = f.add_variable::<f64>("x", &["x"]).unwrap();
    v.put_values(xs, ..).unwrap();
    let mut v = f.add_variable::<f64>("y", &["y"]).unwrap();
    v.put_values(ys, ..).unwrap();
    let mut v = f.add_variable::<f64>("time", &["time"]).unwrap();
    v.put_attribute("units", "days since 2026-06-01").unwrap();
    v.put_values(times, ..).unwrap();
    let mut chl = Vec::new();
    for &t in times {
        for &y in ys {
            for &x in xs {
                chl.push(field(x, y, t));
            }
        }
    }
    let mut v = f.add_variable::<f64>("chl", &["time", "y", "x"]).unwrap();
    v.put_values(&chl, ..).unwrap();
}

/// Frames with gaps (days 100, 101, 103, 106: a daily product with missing days) keep
/// their times: between two frames the field is their linear interpolation in time, by
/// hand from the formula; a time coordinate that does not increase is an error.
#[test]
fn netcdf_frames_with_uneven_times_interpolate_between_their_own_times() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("daily.nc");
    let days = [100.0, 101.0, 103.0, 106.0];
    write_frames(&p, &days);
    let frames = load_netcdf_frames(&p, Some("chl")).unwrap();
    assert_eq!(frames.times.as_deref(), Some(&[0.0, 1.0, 3.0, 6.0][..]));
    assert_eq!((frames.span(), frames.interval), (6.0, 2.0));
    let s = frames.samples();
    assert_eq!(
        s.points[2 * 12],
        [0.0, 0.0, 3.0],
        "frame 2 is day 3 from the first"
    );
    // Half-day steps: 13 slices over the 6 days.
    let env = StaticField::time_varying("daily", &frames, 0.5, None).unwrap();
    let g = env.grid();
    assert_eq!(g.dims, [4, 3, 13]);
    for c in 0..g.num_cells() as u32 {
        let [x, y, t] = g.point(c);
        let k = match t {
            t if t < 1.0 => 0,
            t if t < 3.0 => 1,
            _ => 2,
        };
        let (t0, t1) = (days[k] - 100.0, days[k + 1] - 100.0);
        let w = (t - t0) / (t1 - t0);
        let expect = (1.0 - w) * field(x, y, days[k]) + w * field(x, y, days[k + 1]);
        assert!(
            (env.truth(c) - expect).abs() < 1e-12,
            "{x} {y} {t}: {} vs {expect}",
            env.truth(c)
        );
    }
    // On a frame's own time the value is that frame's.
    let at_day_3 = g.cell([1, 2, 6]);
    assert_eq!(env.truth(at_day_3), field(10.0, 20.0, 103.0));
    // An evenly spaced coordinate keeps the interval form (times: None).
    write_frames(&p, &[0.0, 2.0, 4.0]);
    let even = load_netcdf_frames(&p, Some("chl")).unwrap();
    assert_eq!((even.times.as_ref(), even.interval), (None, 2.0));
    for bad in [&[0.0, 2.0, 2.0][..], &[0.0, 3.0, 1.0][..]] {
        write_frames(&p, bad);
        let e = load_netcdf_frames(&p, Some("chl")).unwrap_err().to_string();
        assert!(
            e.contains("strictly increasing") && e.contains("daily.nc"),
            "{bad:?}: {e}"
        );
    }
}

/// A north-first file (y decreasing, as GDAL writes latitude), and one with x decreasing
/// too, load as the same frames as the south-first file, bit for bit; coordinates that
/// are not monotonic and evenly spaced are still refused, naming the file.
#[test]
fn netcdf_frames_with_decreasing_coordinates_are_flipped() {
    let dir = tempfile::tempdir().unwrap();
    let (xs, ys) = ([0.0, 10.0, 20.0, 30.0], [0.0, 10.0, 20.0]);
    let rev = |v: &[f64]| v.iter().rev().copied().collect::<Vec<f64>>();
    let days = [0.0, 1.0];
    let p = dir.path().join("south.nc");
    write_frames_on(&p, &days, &xs, &ys);
    let south = load_netcdf_frames(&p, Some("chl")).unwrap();
    for (name, x, y) in [
        ("north.nc", xs.to_vec(), rev(&ys)),
        ("both.nc", rev(&xs), rev(&ys)),
    ] {
        let p = dir.path().join(name);
        write_frames_on(&p, &days, &x, &y);
        let f = load_netcdf_frames(&p, Some("chl")).unwrap();
        assert_eq!(
            (f.nt, f.ny, f.nx, f.cell),
            (south.nt, south.ny, south.nx, south.cell)
        );
        let bits = |d: &[f64]| d.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        assert_eq!(bits(&f.data), bits(&south.data), "{name}");
    }
    let p = dir.path().join("zigzag.nc");
    write_frames_on(&p, &days, &xs, &[20.0, 0.0, 10.0]);
    let e = load_netcdf_frames(&p, Some("chl")).unwrap_err().to_string();
    assert!(
        e.contains("zigzag.nc") && e.contains("evenly spaced"),
        "{e}"
    );
}

#[test]
fn a_variable_past_the_cell_limit_is_refused_before_it_is_read() {
    // 4096 × 8192 = 2^25 values (twice the field's cell limit, 2^24) declared and never
    // written: NetCDF-4 stores no unwritten chunk, so the file is small, and reading it
    // would have allocated 256 MiB of fill values. The loader must refuse from the shape.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.nc");
    {
        // libnetcdf is not thread-safe: one caller at a time, the loader included.
        let _nc = gpomcp::env::loaders::netcdf::lock();
        let mut f = netcdf::create(&p).unwrap();
        f.add_dimension("y", 4096).unwrap();
        f.add_dimension("x", 8192).unwrap();
        f.add_variable::<f64>("chl", &["y", "x"]).unwrap();
    }
    assert!(std::fs::metadata(&p).unwrap().len() < 1 << 20);
    let e = load_netcdf(&p, Some("chl"), None).unwrap_err().to_string();
    assert!(e.contains("huge.nc"), "{e}");
    assert!(e.contains("[4096, 8192]") && e.contains("16777216"), "{e}");
}
