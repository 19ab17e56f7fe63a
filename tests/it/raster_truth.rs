//! Issue 31: a raster's ground truth is the raster. For every raster format, a field at the
//! raster's own resolution takes each data cell's value bit for bit, a planning grid twice
//! as fine takes the bilinear values a hand computation gives, a no-data cell the mean of
//! its nearest data cells; `knn` and `gp` stay available by name, and the written config
//! says which interpolation ran.

use std::path::Path;

use gpomcp::config::{Config, ConfigError};
use gpomcp::env::field::{GridSize, Interpolation, StaticField};
use gpomcp::env::loaders::{load_raster, FileFormat, Gridded, RasterOptions};
use gpomcp::env::Environment;

const NAN: f64 = f64::NAN;

/// The raster under test, in file row order (4 rows × 5 columns): irregular values, a
/// −0.0 (whose sign must survive) and one no-data cell at row 2, column 2.
const V: [[f64; 5]; 4] = [
    [1.0, 4.0, 2.0, 8.0, 5.0],
    [7.0, 3.0, 9.0, 6.0, -0.0],
    [2.0, 6.0, NAN, 1.0, 4.0],
    [5.0, 8.0, 3.0, 7.0, 2.0],
];

/// The no-data cell's value by the rule (the mean of the data cells nearest to it): its
/// four neighbours 9, 6, 1 and 3 are one cell away, so (9 + 6 + 1 + 3) / 4.
const FILL: f64 = 4.75;

/// [`V`] with the no-data cell filled.
fn filled(r: usize, c: usize) -> f64 {
    if V[r][c].is_nan() {
        FILL
    } else {
        V[r][c]
    }
}

/// The hand computation at half-cell index (hr, hc) of the raster (row 2·r, column 2·c
/// is cell (r, c)): a cell's own value, the mean of the two cells either side of a
/// midpoint, the mean of the four around a centre. All exact in binary for these values.
fn by_hand(hr: usize, hc: usize) -> f64 {
    let rows = [hr / 2, hr.div_ceil(2)];
    let cols = [hc / 2, hc.div_ceil(2)];
    match (hr % 2, hc % 2) {
        (0, 0) => filled(hr / 2, hc / 2),
        (0, _) => (filled(rows[0], cols[0]) + filled(rows[0], cols[1])) / 2.0,
        (_, 0) => (filled(rows[0], cols[0]) + filled(rows[1], cols[0])) / 2.0,
        _ => {
            (filled(rows[0], cols[0])
                + filled(rows[0], cols[1])
                + filled(rows[1], cols[0])
                + filled(rows[1], cols[1]))
                / 4.0
        }
    }
}

/// One format's file of [`V`]: its config keys and where cell (row, column) lies.
struct Case {
    file: &'static str,
    keys: &'static str,
    /// Position of cell (0, 0) and the step from one column / one row to the next.
    origin: [f64; 2],
    col_step: [f64; 2],
    row_step: [f64; 2],
}

impl Case {
    fn pos(&self, r: usize, c: usize) -> [f64; 2] {
        [0, 1].map(|d| self.origin[d] + c as f64 * self.col_step[d] + r as f64 * self.row_step[d])
    }

    /// The spacing of the raster's cells.
    fn spacing(&self) -> f64 {
        self.col_step[0].abs()
    }
}

fn flat() -> Vec<f64> {
    V.iter().flatten().copied().collect()
}

/// Each raster format's file of [`V`] in `dir`, and where its cells are.
fn cases(dir: &Path) -> Vec<Case> {
    let text = |nodata: &str| -> String {
        V.iter()
            .map(|row| {
                row.iter()
                    .map(|v| {
                        if v.is_nan() {
                            nodata.to_string()
                        } else {
                            v.to_string()
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let plain = |file, keys| Case {
        file,
        keys,
        origin: [0.0, 0.0],
        col_step: [1.0, 0.0],
        row_step: [0.0, 1.0],
    };
    let mut out = Vec::new();
    std::fs::write(dir.join("r.csv"), text("nan").replace(' ', ",")).unwrap();
    out.push(plain("r.csv", "raster_cell_size = 1.0\n"));
    std::fs::write(dir.join("r.npy"), super::common::npy_f64("4, 5", &flat())).unwrap();
    out.push(plain("r.npy", "raster_cell_size = 1.0\n"));
    {
        let mut z = zip::ZipWriter::new(std::fs::File::create(dir.join("r.npz")).unwrap());
        let opts = zip::write::SimpleFileOptions::default();
        z.start_file("chl.npy", opts).unwrap();
        std::io::Write::write_all(&mut z, &super::common::npy_f64("4, 5", &flat())).unwrap();
        z.finish().unwrap();
    }
    out.push(plain(
        "r.npz",
        "raster_cell_size = 1.0\nnpz_array = \"chl\"\n",
    ));
    // ESRI grid: 2 m cells, lower-left corner (100, 200); the first row is the northernmost.
    std::fs::write(
        dir.join("r.asc"),
        format!(
            "ncols 5\nnrows 4\nxllcorner 100\nyllcorner 200\ncellsize 2\nNODATA_value -9999\n{}\n",
            text("-9999")
        ),
    )
    .unwrap();
    out.push(Case {
        file: "r.asc",
        keys: "",
        origin: [101.0, 207.0],
        col_step: [2.0, 0.0],
        row_step: [0.0, -2.0],
    });
    {
        // GeoTIFF: 2 m pixels, upper-left corner (300, 400), GDAL nodata -9999.
        use tiff::encoder::{colortype, TiffEncoder};
        use tiff::tags::Tag;
        let v: Vec<f64> = flat()
            .into_iter()
            .map(|x| if x.is_nan() { -9999.0 } else { x })
            .collect();
        let mut enc = TiffEncoder::new(std::fs::File::create(dir.join("r.tif")).unwrap()).unwrap();
        let mut img = enc.new_image::<colortype::Gray64Float>(5, 4).unwrap();
        img.encoder()
            .write_tag(Tag::ModelPixelScaleTag, &[2.0f64, 2.0, 0.0][..])
            .unwrap();
        img.encoder()
            .write_tag(
                Tag::ModelTiepointTag,
                &[0.0f64, 0.0, 0.0, 300.0, 400.0, 0.0][..],
            )
            .unwrap();
        img.encoder().write_tag(Tag::GdalNodata, "-9999").unwrap();
        img.write_data(&v).unwrap();
    }
    out.push(Case {
        file: "r.tif",
        keys: "",
        origin: [301.0, 399.0],
        col_step: [2.0, 0.0],
        row_step: [0.0, -2.0],
    });
    #[cfg(feature = "netcdf")]
    {
        // NetCDF: x = 10 + 2 j increasing, y = 50 − 2 i decreasing, a fill value.
        // libnetcdf is not thread-safe: one caller at a time, the loader included.
        let _nc = gpomcp::env::loaders::netcdf::lock();
        let mut f = netcdf::create(dir.join("r.nc")).unwrap();
        f.add_dimension("y", 4).unwrap();
        f.add_dimension("x", 5).unwrap();
        let xs: Vec<f64> = (0..5).map(|j| 10.0 + 2.0 * j as f64).collect();
        let ys: Vec<f64> = (0..4).map(|i| 50.0 - 2.0 * i as f64).collect();
        let mut v = f.add_variable::<f64>("x", &["x"]).unwrap();
        v.put_values(&xs, ..).unwrap();
        let mut v = f.add_variable::<f64>("y", &["y"]).unwrap();
        v.put_values(&ys, ..).unwrap();
        let vals: Vec<f64> = flat()
            .into_iter()
            .map(|x| if x.is_nan() { -999.0 } else { x })
            .collect();
        let mut v = f.add_variable::<f64>("chl", &["y", "x"]).unwrap();
        v.put_attribute("_FillValue", -999.0f64).unwrap();
        v.put_values(&vals, ..).unwrap();
        out.push(Case {
            file: "r.nc",
            keys: "variable = \"chl\"\n",
            origin: [10.0, 50.0],
            col_step: [2.0, 0.0],
            row_step: [0.0, -2.0],
        });
    }
    out
}

fn config(dir: &Path, data: &str, env: &str) -> Result<Config, ConfigError> {
    Config::from_toml(
        &format!(
            "[environment]\nkind = \"field\"\ndata = \"{data}\"\n{env}[gp]\nmean = 4.0\noutputscale = 2.0\nlengthscale = 3.0\nnoise = 0.05\n[episode]\nsteps = 4\ntotal_simulations = 40\n"
        ),
        &dir.join("c.toml"),
    )
}

/// The planning cell whose centre is `p` (which must be one).
fn cell_at(env: &dyn Environment, p: [f64; 2]) -> u32 {
    let g = env.grid();
    let i = [0, 1].map(|d| ((p[d] - g.origin[d]) / g.step[d]).round() as u32);
    let cell = g.cell([i[0], i[1], 0]);
    let q = g.point(cell);
    assert!(
        (0..2).all(|d| (q[d] - p[d]).abs() < 1e-9),
        "{p:?}: nearest centre {q:?}"
    );
    cell
}

/// The issue's test: every raster format at its own resolution is the raster bit for bit
/// on every data cell (and the rule's value on the no-data cell); twice as fine, every
/// planning cell is the hand-computed bilinear value. No `interpolation` key: "raster" is
/// the default, and the written config says so.
#[test]
fn every_raster_format_is_its_own_truth_and_bilinear_between() {
    let dir = tempfile::tempdir().unwrap();
    let cases = cases(dir.path());
    assert_eq!(cases.len(), if cfg!(feature = "netcdf") { 6 } else { 5 });
    for case in &cases {
        let own = format!("cell_size = {}\n{}", case.spacing(), case.keys);
        let cfg =
            config(dir.path(), case.file, &own).unwrap_or_else(|e| panic!("{}: {e}", case.file));
        assert!(
            cfg.to_toml().contains("interpolation = \"raster\""),
            "{}: {}",
            case.file,
            cfg.to_toml()
        );
        let env = cfg.environment().unwrap();
        assert_eq!(env.grid().dims, [5, 4, 1], "{}", case.file);
        for (r, row) in V.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let got = env.truth(cell_at(&*env, case.pos(r, c)));
                let want = if v.is_nan() { FILL } else { v };
                assert_eq!(
                    got.to_bits(),
                    want.to_bits(),
                    "{}: cell ({r}, {c}) = {got}, the raster says {want}",
                    case.file
                );
            }
        }
        // Twice as fine: planning cells on the cells, on the midpoints and at the centres.
        let fine = format!("cell_size = {}\n{}", case.spacing() / 2.0, case.keys);
        let cfg = config(dir.path(), case.file, &fine).unwrap();
        let env = cfg.environment().unwrap();
        assert_eq!(env.grid().dims, [9, 7, 1], "{}", case.file);
        for cell in 0..env.grid().num_cells() as u32 {
            let p = env.grid().point(cell);
            let half = |d: usize, step: [f64; 2]| -> usize {
                let h = 2.0 * (p[d] - case.origin[d]) / step[d];
                assert_eq!(h, h.round(), "{}: {p:?}", case.file);
                h as usize
            };
            let (hr, hc) = (half(1, case.row_step), half(0, case.col_step));
            let want = by_hand(hr, hc);
            assert_eq!(
                env.truth(cell).to_bits(),
                want.to_bits(),
                "{}: half-cell ({hr}, {hc}) = {}, by hand {want}",
                case.file,
                env.truth(cell)
            );
        }
        // Spot values of the hand computation: between 1 and 4; among 1, 4, 7, 3; between
        // 9 and the filled cell.
        let at = |r: f64, c: f64| {
            let p = [0, 1].map(|d| case.origin[d] + c * case.col_step[d] + r * case.row_step[d]);
            env.truth(cell_at(&*env, p))
        };
        assert_eq!(
            (at(0.0, 0.5), at(0.5, 0.5), at(1.5, 2.0)),
            (2.5, 3.75, 6.875)
        );
    }
}

/// `knn` and `gp` by name on a raster are today's ground truths bit for bit (the file's
/// samples as before); "raster" of scattered samples, or any other than "raster" on a
/// time-varying field, is an error naming the key.
#[test]
fn knn_and_gp_stay_available_by_name() {
    let dir = tempfile::tempdir().unwrap();
    cases(dir.path());
    let samples = load_raster(
        &dir.path().join("r.npy"),
        FileFormat::Npy,
        &RasterOptions {
            cell: 1.0,
            ..RasterOptions::default()
        },
    )
    .unwrap();
    let cfg = config(
        dir.path(),
        "r.npy",
        "cell_size = 0.5\nraster_cell_size = 1.0\ninterpolation = \"knn\"\nk = 3\n",
    )
    .unwrap();
    assert!(cfg.to_toml().contains("interpolation = \"knn\""));
    let want = StaticField::new(
        "r",
        &samples,
        GridSize::CellSize(0.5),
        None,
        Interpolation::Knn { k: 3 },
    )
    .unwrap();
    assert_eq!(truths(&*cfg.environment().unwrap()), truths(&want));
    let cfg = config(
        dir.path(),
        "r.npy",
        "cell_size = 0.5\nraster_cell_size = 1.0\ninterpolation = \"gp\"\n",
    )
    .unwrap();
    let want = StaticField::new(
        "r",
        &samples,
        GridSize::CellSize(0.5),
        None,
        Interpolation::Gp(cfg.hyperparams()),
    )
    .unwrap();
    assert_eq!(truths(&*cfg.environment().unwrap()), truths(&want));

    std::fs::write(dir.path().join("s.csv"), "x,y,value\n0,0,1\n3,0,2\n0,3,3\n").unwrap();
    let scattered = config(dir.path(), "s.csv", "").unwrap();
    assert!(scattered.to_toml().contains("interpolation = \"knn\""));
    let e = config(dir.path(), "s.csv", "interpolation = \"raster\"\n").unwrap_err();
    assert!(
        matches!(&e, ConfigError::Value { key, message, .. } if key == "environment.interpolation" && message.contains("csv")),
        "{e}"
    );

    // A time-varying field: its frames' own cells, linear in time, and nothing else.
    let frames: Vec<f64> = (0..2 * 3 * 4).map(|i| (i * 7 % 11) as f64 - 3.0).collect();
    std::fs::write(
        dir.path().join("tv.npy"),
        super::common::npy_f64("2, 3, 4", &frames),
    )
    .unwrap();
    let tv = "raster_cell_size = 2.0\ntime_step = 0.5\n";
    let cfg = config(dir.path(), "tv.npy", tv).unwrap();
    assert!(cfg.to_toml().contains("interpolation = \"raster\""));
    let env = cfg.environment().unwrap();
    for (it, f) in [(0u32, 0usize), (2, 1)] {
        for iy in 0..3u32 {
            for ix in 0..4u32 {
                let got = env.truth(env.grid().cell([ix, iy, it]));
                let want = frames[(f * 3 + iy as usize) * 4 + ix as usize];
                assert_eq!(got.to_bits(), want.to_bits(), "({ix}, {iy}) at frame {f}");
            }
        }
    }
    for named in ["knn", "gp"] {
        let e = config(
            dir.path(),
            "tv.npy",
            &format!("{tv}interpolation = \"{named}\"\n"),
        )
        .unwrap_err();
        assert!(
            matches!(&e, ConfigError::Value { key, .. } if key == "environment.interpolation"),
            "{named}: {e}"
        );
    }
    config(
        dir.path(),
        "tv.npy",
        &format!("{tv}interpolation = \"raster\"\n"),
    )
    .unwrap();
}

fn truths(env: &dyn Environment) -> Vec<u64> {
    env.truth_all().iter().map(|v| v.to_bits()).collect()
}

/// The written config reads back to the same field; a sweep that changes the data resolves
/// a default interpolation again for the new file's format, but keeps a named one.
#[test]
fn the_written_config_records_the_resolved_kind() {
    let dir = tempfile::tempdir().unwrap();
    cases(dir.path());
    std::fs::write(dir.path().join("s.csv"), "x,y,value\n0,0,1\n3,0,2\n0,3,3\n").unwrap();
    let mut cfg = config(
        dir.path(),
        "r.npy",
        "cell_size = 0.5\nraster_cell_size = 1.0\n",
    )
    .unwrap();
    // Where a sweep's data lies relative to (as `Config::from_path` sets it).
    cfg.source = Some(dir.path().join("c.toml"));
    assert!(cfg.interpolation_from_format);
    let again = Config::from_toml(&cfg.to_toml(), &dir.path().join("again.toml")).unwrap();
    assert!(!again.interpolation_from_format);
    assert_eq!(again.to_toml(), cfg.to_toml());
    assert_eq!(
        truths(&*again.environment().unwrap()),
        truths(&*cfg.environment().unwrap())
    );
    let csv = [("environment.data".to_string(), toml::Value::from("s.csv"))];
    let swept = cfg.with_overrides(&csv).unwrap();
    assert!(
        swept.to_toml().contains("interpolation = \"knn\""),
        "{}",
        swept.to_toml()
    );
    // A change of another key keeps the raster.
    let c = [("reward.c".to_string(), toml::Value::from(3.0))];
    let same = cfg.with_overrides(&c).unwrap();
    assert!(same.to_toml().contains("interpolation = \"raster\""));
    let k = [("environment.k".to_string(), toml::Value::from(4))];
    assert!(cfg
        .with_overrides(&k)
        .unwrap()
        .to_toml()
        .contains("interpolation = \"raster\""));
    // Named in the file: kept, and a scattered file under "raster" is an error.
    let mut named = config(
        dir.path(),
        "r.npy",
        "interpolation = \"raster\"\nraster_cell_size = 1.0\n",
    )
    .unwrap();
    named.source = cfg.source.clone();
    assert!(!named.interpolation_from_format);
    let e = named.with_overrides(&csv).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Value { key, .. } if key == "environment.interpolation"),
        "{e}"
    );
}

/// The rules below the config: decreasing axes are put in increasing order with their
/// values, a non-monotonic axis is refused, a no-data cell in a 0.1 m raster averages all
/// four neighbours (floating-point distances that differ in the last bit are tied), and the
/// filling's cost is bounded.
#[test]
fn gridded_axes_ties_and_the_filling_limit() {
    let g = Gridded::new(
        [vec![3.0, 2.0, 1.0], vec![0.0, 1.0], vec![0.0]],
        vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        false,
    )
    .unwrap();
    assert_eq!(g.axes[0], vec![1.0, 2.0, 3.0]);
    assert_eq!(g.values, vec![3.0, 2.0, 1.0, 6.0, 5.0, 4.0]);
    let e = Gridded::new(
        [vec![0.0, 2.0, 1.0], vec![0.0], vec![0.0]],
        vec![1.0; 3],
        false,
    );
    assert!(e.unwrap_err().contains("x coordinates"));

    let axis: Vec<f64> = (0..5).map(|i| 0.3 + i as f64 * 0.1).collect();
    let mut values: Vec<f64> = (0..25).map(|i| (i % 7) as f64).collect();
    values[12] = NAN; // the centre: neighbours 11 → 4, 13 → 6, 7 → 0, 17 → 3
    let g = Gridded::new([axis.clone(), axis, vec![0.0]], values.clone(), false).unwrap();
    let f = StaticField::from_gridded("t", &g, GridSize::CellSize(0.1), None, 1e12).unwrap();
    assert_eq!(f.grid().dims, [5, 5, 1]);
    assert_eq!(f.truth(12), (4.0 + 6.0 + 0.0 + 3.0) / 4.0);
    for c in (0..25).filter(|&c| c != 12) {
        assert_eq!(f.truth(c as u32).to_bits(), values[c].to_bits(), "cell {c}");
    }
    // 1 no-data cell × 24 data cells = 24 > 10.
    let e = StaticField::from_gridded("t", &g, GridSize::CellSize(0.1), None, 10.0).unwrap_err();
    assert!(e.to_string().contains("no-data cells"), "{e}");
    let none = Gridded::new([vec![0.0, 1.0], vec![0.0], vec![0.0]], vec![NAN; 2], false).unwrap();
    assert!(StaticField::from_gridded("t", &none, GridSize::CellSize(1.0), None, 1e12).is_err());
}
