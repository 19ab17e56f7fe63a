//! EcoMapper logs, UTM, the synthetic survey, and fitting hyperparameters to data.

use nalgebra::{DMatrix, DVector};
use rand::{rngs::StdRng, Rng, SeedableRng};

use gpomcp::env::loaders::{load_ecomapper, to_utm};
use gpomcp::env::synth::{chlorophyll, survey_log};
use gpomcp::gp::fit::{fit, FitOptions};
use gpomcp::gp::Kernel;

#[test]
fn utm_matches_published_values() {
    // (0°, 0°) is 31N 166,021.44 E (the standard UTM test point). The crate counts the
    // equator itself as southern (false northing 10,000,000), so only the easting is
    // compared there.
    let (e, _) = to_utm(0.0, 0.0, 31);
    assert!((e - 166_021.44).abs() < 0.5, "{e}");
    // Just north of it on the central meridian the northing is 0.9996 × the meridian arc:
    // 0.9996 × a(1 − e²) × 0.001° in radians = 0.9996 × 110.574 m = 110.530 m.
    let (_, n) = to_utm(0.001, 3.0, 31);
    assert!((n - 110.530).abs() < 0.01, "{n}");
    // On zone 31's central meridian (3° E) at 45° N: easting 500,000 exactly and northing
    // = 0.9996 × the WGS84 meridian arc to 45° (4,984,944.38 m) = 4,982,950.40 m.
    let (e, n) = to_utm(45.0, 3.0, 31);
    assert!((e - 500_000.0).abs() < 0.01, "{e}");
    assert!((n - 4_982_950.40).abs() < 1.0, "{n}");
}

fn log(rows: &[(f64, f64, f64, f64, f64)]) -> String {
    let mut s = String::from("Time;Latitude;Longitude;Current Step;DTB Height (m);YSI-Chl ug/L\n");
    for (i, r) in rows.iter().enumerate() {
        s.push_str(&format!("{i};{};{};{};{};{}\n", r.0, r.1, r.2, r.3, r.4));
    }
    s
}

#[test]
fn ecomapper_loader_converts_shifts_and_windows() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.log");
    // Three points 0.001° of latitude (≈ 111 m) apart on one meridian; one at step 99.
    std::fs::write(
        &p,
        log(&[
            (34.0, -118.0, 15.0, 1.0, 7.0),
            (34.001, -118.0, 16.0, 2.0, 8.0),
            (34.002, -118.0, 16.0, 3.0, 9.0),
            (34.003, -118.0, 99.0, 4.0, 10.0),
        ]),
    )
    .unwrap();
    let all = load_ecomapper(&p, None).unwrap();
    assert_eq!(all.len(), 4);
    assert!(all.three_d);
    // Shifted to start at 0; northings grow by about 110.9 m per 0.001° at 34° N.
    assert!(all.points[0][1].abs() < 1e-6);
    let dn = all.points[1][1] - all.points[0][1];
    assert!((dn - 110.9).abs() < 0.5, "{dn}");
    assert_eq!(all.points[2][2], 3.0);
    assert_eq!(all.values, vec![7.0, 8.0, 9.0, 10.0]);
    let window = load_ecomapper(&p, Some((15.0, 50.0))).unwrap();
    assert_eq!(window.len(), 3);
}

#[test]
fn ecomapper_loader_rejects_bad_logs() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(String, &str)> = vec![
        (
            "Latitude;Longitude;YSI-Chl ug/L\n1;2;3\n".into(),
            "DTB Height (m)",
        ),
        (
            log(&[(34.0, -118.0, 15.0, 1.0, 7.0)]).replace(";7\n", ";x\n") + "1;34.1;-118;15;1;2\n",
            "line 2",
        ),
        (
            log(&[
                (95.0, -118.0, 15.0, 1.0, 7.0),
                (34.0, -118.0, 15.0, 1.0, 7.0),
            ]),
            "outside the UTM range",
        ),
        (log(&[(34.0, -118.0, 15.0, 1.0, 7.0)]), "at least 2 samples"),
        (
            log(&[
                (34.0, -118.0, 15.0, 1.0, 7.0),
                (34.0, -118.0, 16.0, 2.0, 8.0),
            ]),
            "one x-y point",
        ),
        (String::new(), "missing column"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("bad{i}.log"));
        std::fs::write(&p, text).unwrap();
        let e = load_ecomapper(&p, None).unwrap_err().to_string();
        assert!(
            e.contains(&format!("bad{i}.log")) && e.contains(needle),
            "case {i}: {e}"
        );
    }
    // The window needs the step column.
    let p = dir.path().join("nostep.log");
    std::fs::write(
        &p,
        "Latitude;Longitude;DTB Height (m);YSI-Chl ug/L\n34;-118;1;2\n34.1;-118;1;2\n",
    )
    .unwrap();
    assert!(load_ecomapper(&p, Some((15.0, 50.0)))
        .unwrap_err()
        .to_string()
        .contains("Current Step"));
}

#[test]
fn synthetic_survey_has_the_papers_extent_and_ranges() {
    let dir = tempfile::tempdir().unwrap();
    for (variant, lo, hi) in [(1u32, 4.0, 26.0), (2, 18.0, 100.0)] {
        let p = dir.path().join(format!("s{variant}.log"));
        std::fs::write(&p, survey_log(variant, 7)).unwrap();
        let s = load_ecomapper(&p, Some((15.0, 50.0))).unwrap();
        // 15 lines (0..=210 m every 15 m) × 63 samples (0..=186 m every 3 m); the transit
        // rows at step 3 are outside the window.
        assert_eq!(s.len(), 15 * 63);
        let (a, b) = s.bounds();
        // UTM axes are rotated slightly from the survey's local grid (meridian convergence),
        // so the extent matches to within a metre.
        assert!(
            ((b[0] - a[0]) - 186.0).abs() < 1.5 && ((b[1] - a[1]) - 210.0).abs() < 1.5,
            "{a:?} {b:?}"
        );
        assert!(a[2] >= 0.0 && b[2] <= 15.0 && b[2] > 14.0);
        let (vmin, vmax) = s
            .values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        assert!(vmin > lo && vmax < hi, "variant {variant}: {vmin}..{vmax}");
        // Values are the field plus small noise: the field at the first survey sample.
        assert!((s.values[0] - chlorophyll(variant, [0.0, 0.0, 0.0])).abs() < 1.5);
    }
}

#[test]
fn fit_recovers_known_hyperparameters() {
    // 300 points in a 30 × 30 square, values drawn from a GP with m = 2, s = 1.5, l = 5,
    // noise 0.05 (exact sampling: the Cholesky factor of K times standard normals).
    let mut rng = StdRng::seed_from_u64(21);
    let truth = gpomcp::gp::Hyperparams {
        mean: 2.0,
        outputscale: 1.5,
        lengthscales: [5.0; 3],
        noise: 0.05,
    };
    let k = Kernel::new(&truth);
    let x: Vec<[f64; 3]> = (0..300)
        .map(|_| [rng.gen_range(0.0..30.0), rng.gen_range(0.0..30.0), 0.0])
        .collect();
    let n = x.len();
    let kk = DMatrix::from_fn(n, n, |i, j| {
        k.eval(&x[i], &x[j]) + if i == j { truth.noise } else { 0.0 }
    });
    let l = kk.cholesky().unwrap().l();
    let z = DVector::from_fn(n, |_, _| {
        let (u1, u2): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.gen());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    });
    let y: Vec<f64> = (l * z).iter().map(|v| v + truth.mean).collect();
    let r = fit(&x, &y, FitOptions::default()).unwrap();
    let h = r.hyperparams;
    // Stated tolerances for 300 points: lengthscale within 25 %, outputscale within a
    // factor of 2, noise within a factor of 2, mean within 1 (one prior standard deviation).
    assert!((h.lengthscales[0] / 5.0 - 1.0).abs() < 0.25, "{h:?}");
    assert!(h.outputscale > 0.75 && h.outputscale < 3.0, "{h:?}");
    assert!(h.noise > 0.025 && h.noise < 0.1, "{h:?}");
    assert!((h.mean - 2.0).abs() < 1.0, "{h:?}");
}
