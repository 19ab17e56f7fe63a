//! Field data in scientists' formats: every .npy dtype, .npz, GeoTIFF, ESRI ASCII grids,
//! format detection, and damaged files of each (an error, never a panic).

use std::path::Path;

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::config::{load_samples_with, DataFormat, LoadOptions};
use gpomcp::env::loaders::{detect_format, load_npy, load_raster, FileFormat, RasterOptions};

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

/// The 2 x 3 source array of the dtype tests: small integers every dtype holds exactly.
const SRC: [f64; 6] = [1.0, 2.0, 3.0, 4.0, 100.0, 6.0];

/// `v` encoded as dtype `kind``width`, little-endian.
fn encode(kind: char, width: usize, v: f64) -> Vec<u8> {
    match (kind, width) {
        ('i', 1) => (v as i8).to_le_bytes().to_vec(),
        ('i', 2) => (v as i16).to_le_bytes().to_vec(),
        ('i', 4) => (v as i32).to_le_bytes().to_vec(),
        ('i', 8) => (v as i64).to_le_bytes().to_vec(),
        ('u', 1) => (v as u8).to_le_bytes().to_vec(),
        ('u', 2) => (v as u16).to_le_bytes().to_vec(),
        ('u', 4) => (v as u32).to_le_bytes().to_vec(),
        ('u', 8) => (v as u64).to_le_bytes().to_vec(),
        ('f', 2) => half::f16::from_f64(v).to_le_bytes().to_vec(),
        ('f', 4) => (v as f32).to_le_bytes().to_vec(),
        ('f', 8) => v.to_le_bytes().to_vec(),
        _ => unreachable!(),
    }
}

#[test]
fn every_npy_dtype_byte_order_and_layout_reads_back_the_source_array() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.npy");
    let dtypes = [
        ('i', 1),
        ('i', 2),
        ('i', 4),
        ('i', 8),
        ('u', 1),
        ('u', 2),
        ('u', 4),
        ('u', 8),
        ('f', 2),
        ('f', 4),
        ('f', 8),
    ];
    for (kind, width) in dtypes {
        for big in [false, true] {
            for fortran in [false, true] {
                // C order stores rows first; Fortran order columns first.
                let order: Vec<usize> = if fortran {
                    vec![0, 3, 1, 4, 2, 5]
                } else {
                    (0..6).collect()
                };
                let mut data = Vec::new();
                for &i in &order {
                    let mut b = encode(kind, width, SRC[i]);
                    if big {
                        b.reverse();
                    }
                    data.extend(b);
                }
                let order_char = if width == 1 {
                    '|'
                } else if big {
                    '>'
                } else {
                    '<'
                };
                let descr = format!("{order_char}{kind}{width}");
                std::fs::write(&p, npy(&descr, fortran, "2, 3", &data)).unwrap();
                let s = load_npy(&p, 2.0).unwrap_or_else(|e| panic!("{descr}: {e}"));
                assert_eq!(s.values, SRC.to_vec(), "{descr} fortran={fortran}");
                // Row i is y = 2 i, column j is x = 2 j.
                assert_eq!(s.points[5], [4.0, 2.0, 0.0], "{descr}");
            }
        }
    }
}

#[test]
fn nodata_value_as_well_as_nan() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem.npy");
    let v = [5.0, -9999.0, 7.0, f64::NAN, 9.0, 10.0];
    let data: Vec<u8> = v.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect();
    std::fs::write(&p, npy("<f4", false, "2, 3", &data)).unwrap();
    let opts = RasterOptions {
        cell: 1.0,
        nodata: Some(-9999.0),
        npz_array: None,
    };
    let s = load_raster(&p, FileFormat::Npy, &opts).unwrap();
    assert_eq!(s.values, vec![5.0, 7.0, 9.0, 10.0]);
    // Without `nodata` the -9999 cell is data.
    let s = load_raster(
        &p,
        FileFormat::Npy,
        &RasterOptions {
            cell: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.values, vec![5.0, -9999.0, 7.0, 9.0, 10.0]);
}

fn npz(dir: &Path, name: &str, arrays: &[(&str, Vec<u8>)], deflate: bool) -> std::path::PathBuf {
    let p = dir.join(name);
    let mut z = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(if deflate {
        zip::CompressionMethod::Deflated
    } else {
        zip::CompressionMethod::Stored
    });
    for (n, bytes) in arrays {
        z.start_file(format!("{n}.npy"), opts).unwrap();
        std::io::Write::write_all(&mut z, bytes).unwrap();
    }
    z.finish().unwrap();
    p
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn npz_arrays_by_name_stored_and_compressed() {
    let dir = tempfile::tempdir().unwrap();
    let a = npy("<f8", false, "2, 3", &f64s(&SRC));
    let b = npy("<i2", false, "2, 2", &[1, 0, 2, 0, 3, 0, 4, 0]);
    for deflate in [false, true] {
        let p = npz(
            dir.path(),
            "d.npz",
            &[("chl", a.clone()), ("depth", b.clone())],
            deflate,
        );
        let opts = |n: Option<&str>| RasterOptions {
            cell: 1.0,
            nodata: None,
            npz_array: n.map(str::to_string),
        };
        let s = load_raster(&p, FileFormat::Npz, &opts(Some("chl"))).unwrap();
        assert_eq!(s.values, SRC.to_vec());
        let s = load_raster(&p, FileFormat::Npz, &opts(Some("depth"))).unwrap();
        assert_eq!(s.values, vec![1.0, 2.0, 3.0, 4.0]);
        let e = load_raster(&p, FileFormat::Npz, &opts(None))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("d.npz") && e.contains("chl, depth") && e.contains("npz_array"),
            "{e}"
        );
        let e = load_raster(&p, FileFormat::Npz, &opts(Some("x")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no array \"x\""), "{e}");
        assert_eq!(detect_format(&p).unwrap(), FileFormat::Npz);
    }
    // One array needs no name.
    let p = npz(dir.path(), "one.npz", &[("arr_0", a)], true);
    let s = load_raster(
        &p,
        FileFormat::Npz,
        &RasterOptions {
            cell: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.values, SRC.to_vec());
}

/// A 4-column, 3-row float32 GeoTIFF: 10 m x 20 m pixels, upper-left corner at
/// (500000, 4000000), GDAL nodata -9999 at row 1, column 2.
fn geotiff(path: &Path, with_geo: bool) -> Vec<f32> {
    use tiff::encoder::{colortype, TiffEncoder};
    use tiff::tags::Tag;
    let mut v: Vec<f32> = (0..12).map(|i| i as f32 * 1.5 + 2.0).collect();
    v[6] = -9999.0;
    let mut enc = TiffEncoder::new(std::fs::File::create(path).unwrap()).unwrap();
    let mut img = enc.new_image::<colortype::Gray32Float>(4, 3).unwrap();
    if with_geo {
        img.encoder()
            .write_tag(Tag::ModelPixelScaleTag, &[10.0f64, 20.0, 0.0][..])
            .unwrap();
        img.encoder()
            .write_tag(
                Tag::ModelTiepointTag,
                &[0.0f64, 0.0, 0.0, 500000.0, 4000000.0, 0.0][..],
            )
            .unwrap();
        img.encoder().write_tag(Tag::GdalNodata, "-9999").unwrap();
    }
    img.write_data(&v).unwrap();
    v
}

#[test]
fn geotiff_cells_at_their_model_coordinates_with_gdal_nodata() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem.tif");
    let v = geotiff(&p, true);
    assert_eq!(detect_format(&p).unwrap(), FileFormat::Geotiff);
    let s = load_raster(
        &p,
        FileFormat::Geotiff,
        &RasterOptions {
            cell: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.len(), 11);
    let mut k = 0;
    // The samples run south to north (the last row first), whichever way the file does.
    for i in (0..3).rev() {
        for j in 0..4 {
            if i * 4 + j == 6 {
                continue;
            }
            // Pixel centres: half a pixel in from the tie point, y decreasing with rows.
            let x = 500000.0 + (j as f64 + 0.5) * 10.0;
            let y = 4000000.0 - (i as f64 + 0.5) * 20.0;
            assert_eq!(s.points[k], [x, y, 0.0], "cell ({i}, {j})");
            assert_eq!(s.values[k], v[i * 4 + j] as f64);
            k += 1;
        }
    }
    // Without GeoTIFF tags: plain cells of `cell` metres, and no nodata.
    let p = dir.path().join("plain.tif");
    geotiff(&p, false);
    let s = load_raster(
        &p,
        FileFormat::Geotiff,
        &RasterOptions {
            cell: 2.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.len(), 12);
    assert_eq!(s.points[7], [6.0, 2.0, 0.0]);
}

const ASC: &str = "ncols 3\nNROWS 2\nxllcorner 100.0\nyllcorner 200.0\ncellsize 5\nNODATA_value -9999\n1 2 3\n4 -9999 6\n";

#[test]
fn esri_ascii_grid_north_row_first_and_nodata() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("g.txt");
    std::fs::write(&p, ASC).unwrap();
    assert_eq!(detect_format(&p).unwrap(), FileFormat::Asc);
    let s = load_raster(&p, FileFormat::Asc, &RasterOptions::default()).unwrap();
    // The samples run south to north: the file's second (south) row first.
    assert_eq!(s.values, vec![4.0, 6.0, 1.0, 2.0, 3.0]);
    // Lower-left corner (100, 200), 5 m cells: the first (north) row's centres are at
    // y = 200 + 1.5·5, the second's at 200 + 0.5·5.
    assert_eq!(s.points[2], [102.5, 207.5, 0.0]);
    assert_eq!(s.points[4], [112.5, 207.5, 0.0]);
    assert_eq!(s.points[1], [112.5, 202.5, 0.0]);
    // Centre registration.
    std::fs::write(&p, ASC.replace("llcorner", "llcenter")).unwrap();
    let s = load_raster(&p, FileFormat::Asc, &RasterOptions::default()).unwrap();
    assert_eq!(s.points[2], [100.0, 205.0, 0.0]);
    for (text, needle) in [
        (ASC.replace("ncols 3", "ncols x"), "line 1: ncols"),
        (ASC.replace("cellsize 5", ""), "no `cellsize`"),
        (
            ASC.replace("4 -9999 6", "4 6"),
            "5 values, the header says 3 x 2",
        ),
        (ASC.replace("4 -9999 6", "4 oops 6"), "line 8: \"oops\""),
        (ASC.replace("ncols 3", "ncols 0"), "whole number >= 1"),
        (
            ASC.replace("xllcorner 100.0", "xllcenter 100.0"),
            "xllcorner and yllcorner",
        ),
    ] {
        std::fs::write(&p, &text).unwrap();
        let e = load_raster(&p, FileFormat::Asc, &RasterOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("g.txt") && e.contains(needle), "{needle}: {e}");
    }
}

#[test]
fn detection_by_content_and_the_format_override() {
    let dir = tempfile::tempdir().unwrap();
    let w = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let cases = [
        (
            w("a.dat", &npy("<f8", false, "2, 3", &f64s(&SRC))),
            FileFormat::Npy,
        ),
        (w("b", ASC.as_bytes()), FileFormat::Asc),
        (
            w("c.csv", b"# comment\nx,y,value\n0,0,1\n1,1,2\n"),
            FileFormat::Csv,
        ),
        (w("d.csv", b"1,2,3\n4,nan,6\n"), FileFormat::RasterCsv),
        (
            w("e.log", b"Latitude;Longitude;DTB Height (m);YSI-Chl ug/L\n"),
            FileFormat::Ecomapper,
        ),
        (w("f.nc", b"CDF\x01\x00\x00"), FileFormat::Netcdf),
    ];
    for (p, f) in &cases {
        assert_eq!(detect_format(p).unwrap(), *f, "{}", p.display());
    }
    let e = detect_format(&w("g.bin", b"\x00\x01\x02\xff\xfe"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("g.bin") && e.contains("format"), "{e}");
    // Auto loads what it detects and says which; an explicit format overrides detection.
    let opts = LoadOptions {
        raster: RasterOptions {
            cell: 1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let (s, f) = load_samples_with(&cases[0].0, DataFormat::Auto, &opts).unwrap();
    assert_eq!((s.len(), f), (6, FileFormat::Npy));
    let (_, f) = load_samples_with(&cases[3].0, DataFormat::Auto, &opts).unwrap();
    assert_eq!(f, FileFormat::RasterCsv);
    let e = load_samples_with(&cases[0].0, DataFormat::Asc, &opts).unwrap_err();
    assert!(e.to_string().contains("a.dat"), "{e}");
}

/// Random damage (byte flips, truncation, insertions) to a valid file of each new format:
/// an error or a finite result, never a panic.
#[test]
fn damaged_files_of_every_format_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let tif = dir.path().join("t.tif");
    geotiff(&tif, true);
    let arr = npy(">i2", true, "2, 3", &[0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6]);
    let z = npz(dir.path(), "z.npz", &[("a", arr.clone())], true);
    let inputs: Vec<(FileFormat, Vec<u8>)> = vec![
        (FileFormat::Geotiff, std::fs::read(&tif).unwrap()),
        (FileFormat::Npz, std::fs::read(&z).unwrap()),
        (FileFormat::Npy, arr),
        (FileFormat::Asc, ASC.as_bytes().to_vec()),
    ];
    let mut rng = StdRng::seed_from_u64(23);
    let junk = b"\x00\xff\x93-9e.( ,'\n";
    let opts = RasterOptions {
        cell: 1.0,
        ..Default::default()
    };
    for (fmt, good) in &inputs {
        for trial in 0..150 {
            let mut bytes = good.clone();
            for _ in 0..rng.gen_range(1..4) {
                let i = rng.gen_range(0..bytes.len().max(1));
                match rng.gen_range(0..3) {
                    0 if i < bytes.len() => bytes[i] = junk[rng.gen_range(0..junk.len())],
                    1 => bytes.truncate(i),
                    _ => bytes.insert(i.min(bytes.len()), junk[rng.gen_range(0..junk.len())]),
                }
            }
            let p = dir.path().join(format!("{fmt}{trial}"));
            std::fs::write(&p, &bytes).unwrap();
            let _ = detect_format(&p);
            if let Ok(s) = load_raster(&p, *fmt, &opts) {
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

/// Each new format as a config's `data`, without `format`: an episode runs end to end.
#[test]
fn each_format_runs_an_episode_from_a_config() {
    let dir = tempfile::tempdir().unwrap();
    // An 8 x 8 raster of each format, 3 m cells.
    let v: Vec<f64> = (0..64).map(|i| ((i % 8) * (i / 8)) as f64 / 10.0).collect();
    std::fs::write(
        dir.path().join("r.npy"),
        npy("<f8", false, "8, 8", &f64s(&v)),
    )
    .unwrap();
    npz(
        dir.path(),
        "r.npz",
        &[("chl", npy("<f8", false, "8, 8", &f64s(&v)))],
        true,
    );
    let mut asc = String::from("ncols 8\nnrows 8\nxllcorner 0\nyllcorner 0\ncellsize 3\n");
    for row in v.chunks(8) {
        asc.push_str(
            &row.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(" "),
        );
        asc.push('\n');
    }
    std::fs::write(dir.path().join("r.asc"), asc).unwrap();
    {
        use tiff::encoder::{colortype, TiffEncoder};
        use tiff::tags::Tag;
        let mut enc =
            TiffEncoder::new(std::fs::File::create(dir.path().join("r.tif")).unwrap()).unwrap();
        let mut img = enc.new_image::<colortype::Gray64Float>(8, 8).unwrap();
        img.encoder()
            .write_tag(Tag::ModelPixelScaleTag, &[3.0f64, 3.0, 0.0][..])
            .unwrap();
        img.encoder()
            .write_tag(
                Tag::ModelTiepointTag,
                &[0.0f64, 0.0, 0.0, 0.0, 24.0, 0.0][..],
            )
            .unwrap();
        img.write_data(&v).unwrap();
    }
    for (file, extra, detected) in [
        ("r.npy", "raster_cell_size = 3.0\n", "npy"),
        (
            "r.npz",
            "npz_array = \"chl\"\nraster_cell_size = 3.0\n",
            "npz",
        ),
        ("r.asc", "", "asc"),
        ("r.tif", "", "geotiff"),
    ] {
        let cfg = dir.path().join(format!("{file}.toml"));
        std::fs::write(
            &cfg,
            format!("[environment]\nkind = \"field\"\ndata = \"{file}\"\n{extra}[gp]\nmean = 1.0\noutputscale = 2.0\nlengthscale = 6.0\nnoise = 0.05\n[reward]\nc = 100.0\n[episode]\nsteps = 10\ntotal_simulations = 200\n"),
        )
        .unwrap();
        let out = dir.path().join(format!("o-{file}"));
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
            .args(["run", "--config", cfg.to_str().unwrap(), "--backend", "cpu"])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{file}: {err}");
        assert!(
            err.contains(&format!("detected format {detected}")),
            "{file}: {err}"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["steps"], 9, "{file}");
    }
}
