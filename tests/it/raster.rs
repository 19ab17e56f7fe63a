//! Raster loaders (CSV matrix, NumPy .npy) and random damage to every loader's input.

use std::path::Path;

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::env::loaders::{
    load_ecomapper, load_npy, load_raster_csv, load_scattered_csv, CsvColumns,
};

/// A .npy file as NumPy writes it: magic, version 1.0, a padded header dict, raw data.
fn npy(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': ({shape}), }}",
        if fortran { "True" } else { "False" }
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    out
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn raster_csv_cells_become_samples_and_nan_is_no_data() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r.csv");
    std::fs::write(&p, "# a 2 x 3 raster\r\n1, 2, 3\r\n\r\n4, nan, 6\r\n").unwrap();
    let s = load_raster_csv(&p, 3.0).unwrap();
    // Row i is y = 3 i, column j is x = 3 j; the NaN cell (row 1, column 1) is left out.
    assert_eq!(s.len(), 5);
    assert_eq!(s.points[3], [0.0, 3.0, 0.0]);
    assert_eq!(s.points[4], [6.0, 3.0, 0.0]);
    assert_eq!(s.values, vec![1.0, 2.0, 3.0, 4.0, 6.0]);
    for (text, needle) in [
        ("1,2,3\n4,5\n", "line 2: 2 values, earlier rows have 3"),
        ("1,2\n3,x\n", "\"x\" is not a number"),
        ("nan,nan\nnan,nan\n", "found 0 of 4"),
        ("", "found 0 of 0"),
        ("1,inf\n2,3\n", "not finite"),
    ] {
        std::fs::write(&p, text).unwrap();
        let e = load_raster_csv(&p, 1.0).unwrap_err().to_string();
        assert!(e.contains("r.csv") && e.contains(needle), "{text:?}: {e}");
    }
}

#[test]
fn npy_float32_float64_and_fortran_order() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.npy");
    // The 2 x 3 array [[1, 2, 3], [4, NaN, 6]].
    std::fs::write(
        &p,
        npy(
            "<f8",
            false,
            "2, 3",
            &f64s(&[1.0, 2.0, 3.0, 4.0, f64::NAN, 6.0]),
        ),
    )
    .unwrap();
    let c = load_npy(&p, 2.0).unwrap();
    assert_eq!(c.values, vec![1.0, 2.0, 3.0, 4.0, 6.0]);
    assert_eq!(c.points[4], [4.0, 2.0, 0.0]);
    // The same array in Fortran (column-major) order.
    std::fs::write(
        &p,
        npy(
            "<f8",
            true,
            "2, 3",
            &f64s(&[1.0, 4.0, 2.0, f64::NAN, 3.0, 6.0]),
        ),
    )
    .unwrap();
    assert_eq!(load_npy(&p, 2.0).unwrap(), c);
    // float32.
    let data: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0, f32::NAN, 6.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::write(&p, npy("<f4", false, "2, 3", &data)).unwrap();
    assert_eq!(load_npy(&p, 2.0).unwrap(), c);
    for (bytes, needle) in [
        (b"not numpy".to_vec(), "bad magic"),
        (npy("<c16", false, "2, 3", &[0; 96]), "not supported"),
        (npy("<f8", false, "6,", &f64s(&[1.0; 6])), "2-D"),
        (npy("<f8", false, "2, 3", &f64s(&[1.0; 5])), "need 48 bytes"),
        (
            npy("<f8", false, "2, 2", &f64s(&[f64::NAN; 4])),
            "found 0 of 4",
        ),
    ] {
        std::fs::write(&p, &bytes).unwrap();
        let e = load_npy(&p, 1.0).unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains(needle), "{e}");
    }
}

/// Random damage to valid inputs of every loader: never a panic, and what is accepted is
/// finite.
#[test]
fn every_loader_survives_random_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let eco = "Latitude;Longitude;Current Step;DTB Height (m);YSI-Chl ug/L\n34;-118;15;1;7\n34.001;-118;16;2;8\n34.002;-118.001;16;3;9\n";
    let scattered = "x,y,value\n0,0,1\n3,0,2\n0,3,3\n";
    let raster = "1,2,3\n4,nan,6\n";
    let arr = npy("<f8", false, "2, 3", &f64s(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
    let inputs: Vec<(&str, Vec<u8>)> = vec![
        ("eco", eco.as_bytes().to_vec()),
        ("csv", scattered.as_bytes().to_vec()),
        ("raster", raster.as_bytes().to_vec()),
        ("npy", arr),
    ];
    let load = |kind: &str, p: &Path| match kind {
        "eco" => load_ecomapper(p, Some((15.0, 50.0))),
        "csv" => load_scattered_csv(p, &CsvColumns::default()),
        "raster" => load_raster_csv(p, 1.0),
        _ => load_npy(p, 1.0),
    };
    let mut rng = StdRng::seed_from_u64(17);
    let junk = b";,\n#\"e-.9xNaN \x00\xff\x93";
    for (kind, good) in &inputs {
        for trial in 0..300 {
            let mut bytes = good.clone();
            for _ in 0..rng.gen_range(1..5) {
                let i = rng.gen_range(0..bytes.len().max(1));
                match rng.gen_range(0..3) {
                    0 if i < bytes.len() => bytes[i] = junk[rng.gen_range(0..junk.len())],
                    1 => bytes.truncate(i),
                    _ => bytes.insert(i.min(bytes.len()), junk[rng.gen_range(0..junk.len())]),
                }
            }
            let p = dir.path().join(format!("{kind}{trial}"));
            std::fs::write(&p, &bytes).unwrap();
            if let Ok(s) = load(kind, &p) {
                assert!(s.len() >= 2);
                assert!(s
                    .values
                    .iter()
                    .chain(s.points.iter().flatten())
                    .all(|v| v.is_finite()));
            }
        }
    }
}
