//! Time-varying fields from data: a 3-D array (t, y, x) becomes a space-time environment
//! whose ground truth between frames is linear in time, checked against the analytic field
//! the frames were sampled from.

use gpomcp::env::field::StaticField;
use gpomcp::env::loaders::{load_frames, FileFormat, RasterOptions};
use gpomcp::env::Environment;

/// An analytic field: a bump drifting in x, with an amplitude linear in t.
fn field(x: f64, y: f64, t: f64) -> f64 {
    (1.0 + 0.05 * t) * (-((x - 2.0 * t) / 6.0).powi(2) - (y / 8.0).powi(2)).exp() + 0.01 * y
}

fn npy3(nt: usize, ny: usize, nx: usize, cell: f64, dt: f64) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({nt}, {ny}, {nx}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for f in 0..nt {
        for i in 0..ny {
            for j in 0..nx {
                let v = field(j as f64 * cell, i as f64 * cell, f as f64 * dt);
                out.extend(v.to_le_bytes());
            }
        }
    }
    out
}

#[test]
fn values_between_frames_follow_the_formula_linearly_in_time() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("frames.npy");
    // 6 frames 2 time units apart, 10 x 12 cells of 3 m.
    std::fs::write(&p, npy3(6, 10, 12, 3.0, 2.0)).unwrap();
    let opts = RasterOptions {
        cell: 3.0,
        ..Default::default()
    };
    let frames = load_frames(&p, FileFormat::Npy, &opts, 2.0).unwrap();
    assert_eq!((frames.nt, frames.ny, frames.nx), (6, 10, 12));
    // Steps of 0.5: four slices per frame interval, 10 time units → 21 slices.
    let env = StaticField::time_varying("frames", &frames, 0.5, None).unwrap();
    let g = env.grid();
    assert_eq!(g.dims, [12, 10, 21]);
    assert_eq!(g.step, [3.0, 3.0, 0.5]);
    // Every action advances time one slice.
    assert!(g.actions.iter().all(|a| a[2] == 1));
    for c in 0..g.num_cells() as u32 {
        let [x, y, t] = g.point(c);
        // Linear interpolation of the formula between the frames around t.
        let f0 = ((t / 2.0).floor() as usize).min(4);
        let (t0, t1) = (f0 as f64 * 2.0, (f0 + 1) as f64 * 2.0);
        let w = (t - t0) / 2.0;
        let expect = (1.0 - w) * field(x, y, t0) + w * field(x, y, t1);
        assert!(
            (env.truth(c) - expect).abs() < 1e-12,
            "cell {c} at ({x}, {y}, {t}): {} vs {expect}",
            env.truth(c)
        );
        // At frame times it is the formula itself.
        if t == t0 {
            assert!((env.truth(c) - field(x, y, t)).abs() < 1e-12);
        }
    }
    assert_eq!(g.coords(env.start()), [6, 5, 0]);
    // The space-time samples for `fit` are the frames' cells at (x, y, t).
    let s = frames.samples();
    assert_eq!(s.len(), 6 * 10 * 12);
    assert_eq!(s.points[6 * 10 * 12 - 1], [33.0, 27.0, 10.0]);
    assert_eq!(s.values[6 * 10 * 12 - 1], field(33.0, 27.0, 10.0));
    // Bad inputs.
    assert!(StaticField::time_varying("f", &frames, 0.0, None).is_err());
    assert!(StaticField::time_varying("f", &frames, 11.0, None).is_err());
    std::fs::write(&p, npy3(1, 10, 12, 3.0, 2.0)).unwrap();
    let e = load_frames(&p, FileFormat::Npy, &opts, 2.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frames.npy") && e.contains("2 frames"), "{e}");
}

#[test]
fn a_time_varying_config_runs_an_episode_and_fit_reads_space_time_samples() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tv.npy"), npy3(5, 8, 8, 3.0, 1.0)).unwrap();
    let cfg = dir.path().join("tv.toml");
    std::fs::write(
        &cfg,
        "[environment]\nkind = \"field\"\ndata = \"tv.npy\"\nraster_cell_size = 3.0\ntime_step = 0.25\n[gp]\nmean = 0.3\noutputscale = 0.2\nlengthscales = [6.0, 8.0, 2.0]\nnoise = 0.01\n[reward]\nc = 10.0\n[episode]\nsteps = 12\ntotal_simulations = 300\n",
    )
    .unwrap();
    let out = dir.path().join("o");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(["run", "--config", cfg.to_str().unwrap(), "--backend", "cpu"])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let steps = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    // Every step advances time one slice.
    let mut rows = csv::Reader::from_reader(steps.as_bytes());
    let hdr = rows.headers().unwrap().clone();
    let iz = hdr.iter().position(|h| h == "iz").unwrap();
    let t: Vec<usize> = rows
        .records()
        .map(|r| r.unwrap()[iz].parse().unwrap())
        .collect();
    assert!(t.len() >= 10, "{t:?}");
    assert!(t.windows(2).all(|w| w[1] == w[0] + 1), "{t:?}");
    let fit = std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(["fit", "--data", dir.path().join("tv.npy").to_str().unwrap()])
        .args([
            "--raster-cell-size",
            "3",
            "--frame-interval",
            "1",
            "--per-dimension",
        ])
        .args(["--max-points", "200"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&fit.stdout);
    assert!(
        fit.status.success(),
        "{}",
        String::from_utf8_lossy(&fit.stderr)
    );
    assert!(
        text.contains("320 samples") && text.contains("lengthscales = ["),
        "{text}"
    );
}
