//! Static fields from scattered CSV samples: the loader on real-world-shaped and malformed
//! files, the grid, and the kNN / GP ground truth.

use std::path::Path;

use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::env::field::{knn_mean, FieldError, GridSize, Interpolation, StaticField};
use gpomcp::env::loaders::{load_scattered_csv, CsvColumns, LoadError};
use gpomcp::env::Environment;
use gpomcp::gp::Hyperparams;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn loader_accepts_files_as_they_come() {
    let dir = tempfile::tempdir().unwrap();
    // Comment lines, padded and differently cased header names, an extra column, CRLF
    // line ends and a trailing newline.
    let p = write(
        dir.path(),
        "a.csv",
        "# survey 2017-05-18\r\n X , Y,Value ,temp\r\n0,0,1.5,20\r\n# a pause\r\n6, 3 ,2.5,21\r\n12,9,-1e-1,22\r\n",
    );
    let s = load_scattered_csv(&p, &CsvColumns::default()).unwrap();
    assert_eq!(
        s.points,
        vec![[0.0, 0.0, 0.0], [6.0, 3.0, 0.0], [12.0, 9.0, 0.0]]
    );
    assert_eq!(s.values, vec![1.5, 2.5, -0.1]);
    assert!(!s.three_d);
    // x, y, z, value with renamed columns.
    let p = write(
        dir.path(),
        "b.csv",
        "east,north,depth,chl\n1,2,0.5,7\n4,2,3.5,8\n",
    );
    let cols = CsvColumns {
        x: "east".into(),
        y: "north".into(),
        z: "depth".into(),
        value: "chl".into(),
    };
    let s = load_scattered_csv(&p, &cols).unwrap();
    assert!(s.three_d);
    assert_eq!(s.points[1], [4.0, 2.0, 3.5]);
}

#[test]
fn loader_rejects_malformed_files_with_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let cols = CsvColumns::default();
    let cases: &[(&str, &[&str])] = &[
        ("x,y\n1,2\n3,4\n", &["missing column \"value\"", "x,y"]),
        ("x,y,value\n1,2,3\n4,five,6\n", &["line 3", "\"y\"", "five"]),
        (
            "x,y,value\n1,2,3\nnan,5,6\n",
            &["line 3", "\"x\"", "not finite"],
        ),
        ("x,y,value\n1,2,3\n4,5,inf\n", &["line 3", "\"value\""]),
        ("", &["missing column"]),
        ("x,y,value\n", &["at least 2 samples, found 0"]),
        ("x,y,value\n1,2,3\n", &["at least 2 samples, found 1"]),
        ("x,y,value\n1,2,3\n1,2,4\n1,2,5\n", &["one x-y point"]),
        ("x,y,value\n1,2,3\n4,5\n", &["line 3", "fields"]),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let p = write(dir.path(), &format!("bad{i}.csv"), text);
        let e = load_scattered_csv(&p, &cols).unwrap_err().to_string();
        assert!(e.contains(&format!("bad{i}.csv")), "names the file: {e}");
        for n in *needles {
            assert!(e.contains(n), "case {i}: expected {n:?} in {e:?}");
        }
    }
    let missing = load_scattered_csv(&dir.path().join("nope.csv"), &cols).unwrap_err();
    assert!(matches!(missing, LoadError::Read { .. }));
}

/// Random damage to a valid file: the loader never panics, and what it accepts is finite.
#[test]
fn loader_survives_random_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let good = "x,y,z,value\n0,0,0,1\n3,0,1,2\n0,3,2,3\n3,3,0,4\n";
    let mut rng = StdRng::seed_from_u64(9);
    let junk = b",\n\r#\"e-.9xNaN ";
    for trial in 0..400 {
        let mut bytes = good.as_bytes().to_vec();
        for _ in 0..rng.gen_range(1..6) {
            match rng.gen_range(0..3) {
                0 if !bytes.is_empty() => {
                    let i = rng.gen_range(0..bytes.len());
                    bytes[i] = junk[rng.gen_range(0..junk.len())];
                }
                1 if !bytes.is_empty() => {
                    let i = rng.gen_range(0..bytes.len());
                    bytes.truncate(i);
                }
                _ => {
                    let i = rng.gen_range(0..=bytes.len());
                    bytes.insert(i, junk[rng.gen_range(0..junk.len())]);
                }
            }
        }
        let p = dir.path().join(format!("c{trial}.csv"));
        std::fs::write(&p, &bytes).unwrap();
        if let Ok(s) = load_scattered_csv(&p, &CsvColumns::default()) {
            assert!(s.len() >= 2);
            assert!(s.values.iter().all(|v| v.is_finite()));
            assert!(s.points.iter().flatten().all(|v| v.is_finite()));
        }
    }
}

fn grid_samples() -> gpomcp::env::loaders::Samples {
    // Samples on a 3 m lattice over 0..=12 × 0..=9 (5 × 4 points), value = x + 10 y.
    let mut points = Vec::new();
    let mut values = Vec::new();
    for j in 0..4 {
        for i in 0..5 {
            let (x, y) = (3.0 * i as f64, 3.0 * j as f64);
            points.push([x, y, 0.0]);
            values.push(x + 10.0 * y);
        }
    }
    gpomcp::env::loaders::Samples {
        points,
        values,
        three_d: false,
    }
}

#[test]
fn field_grid_and_knn_ground_truth() {
    let s = grid_samples();
    let f = StaticField::new(
        "t",
        &s,
        GridSize::CellSize(3.0),
        None,
        Interpolation::Knn { k: 1 },
    )
    .unwrap();
    let g = f.grid();
    // Extent 12 × 9 m at 3 m: ⌊12/3⌋ + 1 = 5 by ⌊9/3⌋ + 1 = 4 cells, one layer.
    assert_eq!(g.dims, [5, 4, 1]);
    assert_eq!(g.num_actions(), 5);
    assert_eq!(g.coords(f.start()), [2, 2, 0]);
    // Cells sit on the samples: k = 1 reproduces them.
    for (p, v) in s.points.iter().zip(&s.values) {
        let c = g.cell([(p[0] / 3.0) as u32, (p[1] / 3.0) as u32, 0]);
        assert_eq!(f.truth(c), *v);
    }
    // k = 4 at (0, 0): the nearest are (0,0)=0, (3,0)=3, (0,3)=30 and (3,3)=33 → 16.5.
    assert!((knn_mean(&s, &[0.0, 0.0, 0.0], 4) - 16.5).abs() < 1e-12);
    // Off-grid moves stay.
    assert_eq!(g.transition(g.cell([0, 0, 0]), 2), g.cell([0, 0, 0]));
    // Given counts: 9 × 4 cells span 12 × 9 m, steps 12/8 = 1.5 m and 9/3 = 3 m; a given
    // start cell is used, one outside the grid is an error.
    let f = StaticField::new(
        "t",
        &s,
        GridSize::Counts([9, 4, 1]),
        Some([1, 3, 0]),
        Interpolation::Knn { k: 1 },
    )
    .unwrap();
    assert_eq!(f.grid().dims, [9, 4, 1]);
    assert_eq!(f.grid().step[..2], [1.5, 3.0]);
    assert_eq!(f.grid().coords(f.start()), [1, 3, 0]);
    let e = StaticField::new(
        "t",
        &s,
        GridSize::Counts([9, 4, 1]),
        Some([9, 0, 0]),
        Interpolation::Knn { k: 1 },
    )
    .unwrap_err();
    assert!(matches!(e, FieldError::Start { .. }));
    let e = StaticField::new(
        "t",
        &s,
        GridSize::Counts([1, 4, 1]),
        None,
        Interpolation::Knn { k: 1 },
    )
    .unwrap_err();
    assert!(matches!(e, FieldError::Counts(_)));
}

#[test]
fn gp_ground_truth_reproduces_the_samples_within_noise() {
    let s = grid_samples();
    let h = Hyperparams {
        mean: 40.0,
        outputscale: 900.0,
        lengthscales: [6.0; 3],
        noise: 0.01,
    };
    let f = StaticField::new("t", &s, GridSize::CellSize(3.0), None, Interpolation::Gp(h)).unwrap();
    let g = f.grid();
    for (p, v) in s.points.iter().zip(&s.values) {
        let c = g.cell([(p[0] / 3.0) as u32, (p[1] / 3.0) as u32, 0]);
        // The posterior mean at a sample is within a few noise standard deviations of it.
        assert!(
            (f.truth(c) - v).abs() < 3.0 * h.noise.sqrt(),
            "{} vs {v}",
            f.truth(c)
        );
    }
}

#[test]
fn a_field_config_runs_an_episode() {
    let dir = tempfile::tempdir().unwrap();
    let mut csv = String::from("x,y,value\n");
    for j in 0..8 {
        for i in 0..8 {
            csv.push_str(&format!("{},{},{}\n", 3 * i, 3 * j, (i * j) as f64 / 10.0));
        }
    }
    write(dir.path(), "s.csv", &csv);
    let cfg = write(
        dir.path(),
        "f.toml",
        "[environment]\nkind = \"field\"\ndata = \"s.csv\"\n[gp]\nmean = 1.0\noutputscale = 2.0\nlengthscale = 6.0\nnoise = 0.05\n[reward]\nc = 100.0\n[episode]\nsteps = 20\ntotal_simulations = 400\n",
    );
    let out = dir.path().join("o");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 19);
    assert_eq!(summary["environment"], "s");
    // A broken data file is a config error naming the key and the data file.
    write(dir.path(), "s.csv", "x,y,value\n1,2,oops\n3,4,5\n");
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(
        err.contains("environment.data") && err.contains("s.csv") && err.contains("line 2"),
        "{err}"
    );
}
