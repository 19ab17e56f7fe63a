//! A synthetic EcoMapper survey: a lawnmower-undulate path over about 186 m × 210 m × 15 m
//! through a chlorophyll-like 3-D field (plumes, a deep chlorophyll maximum, sensor noise),
//! written in the AUV's log format so the lake environments run out of the box.

use rand::{rngs::StdRng, Rng, SeedableRng};

use super::loaders::{to_utm, utm_zone, ECOMAPPER_COLUMNS, ECOMAPPER_STEP};

/// Survey extent, metres (the paper's lake surveys).
pub const EXTENT: [f64; 3] = [186.0, 210.0, 15.0];
/// Where the synthetic lake is (a lake-sized patch of open water at 34.1° N, 118.3° W).
const ORIGIN: (f64, f64) = (34.1, -118.3);

/// A plume: centre (x, y, z), horizontal and vertical widths, amplitude (µg/L).
struct Plume {
    centre: [f64; 3],
    width: f64,
    depth_width: f64,
    amplitude: f64,
}

/// The field of variant 1 (simpler, about 6–23 µg/L) or 2 (more plumes, about 20–90 µg/L).
pub fn chlorophyll(variant: u32, p: [f64; 3]) -> f64 {
    let (base, dcm, plumes): (f64, f64, Vec<Plume>) = if variant == 1 {
        (
            6.0,
            4.0,
            vec![
                Plume {
                    centre: [55.0, 150.0, 4.0],
                    width: 30.0,
                    depth_width: 5.0,
                    amplitude: 10.0,
                },
                Plume {
                    centre: [140.0, 60.0, 8.0],
                    width: 40.0,
                    depth_width: 6.0,
                    amplitude: 6.0,
                },
            ],
        )
    } else {
        (
            20.0,
            12.0,
            vec![
                Plume {
                    centre: [40.0, 40.0, 3.0],
                    width: 20.0,
                    depth_width: 4.0,
                    amplitude: 45.0,
                },
                Plume {
                    centre: [150.0, 170.0, 6.0],
                    width: 25.0,
                    depth_width: 5.0,
                    amplitude: 35.0,
                },
                Plume {
                    centre: [100.0, 100.0, 10.0],
                    width: 15.0,
                    depth_width: 3.0,
                    amplitude: 30.0,
                },
                Plume {
                    centre: [160.0, 40.0, 2.0],
                    width: 30.0,
                    depth_width: 6.0,
                    amplitude: 20.0,
                },
            ],
        )
    };
    // A deep chlorophyll maximum at 5 m, then the plumes.
    let mut v = base + dcm * (-(p[2] - 5.0).powi(2) / (2.0 * 3.0f64.powi(2))).exp();
    for pl in &plumes {
        let h = (p[0] - pl.centre[0]).powi(2) + (p[1] - pl.centre[1]).powi(2);
        let d = (p[2] - pl.centre[2]).powi(2);
        v += pl.amplitude
            * (-h / (2.0 * pl.width.powi(2)) - d / (2.0 * pl.depth_width.powi(2))).exp();
    }
    v
}

/// The log text: a few transit rows at mission step 3 (outside the published code's
/// window 15..=50), then survey lines 15 m apart (steps 15, 16, ...), a sample every 3 m
/// along each, the depth undulating between 0 and 15 m with a 60 m period. Sensor noise
/// N(0, 0.3²) µg/L from `seed`.
pub fn survey_log(variant: u32, seed: u64) -> String {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut gauss = move || {
        // Box–Muller: two uniforms to one standard normal.
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let zone = utm_zone(ORIGIN.0, ORIGIN.1);
    let (e0, n0) = to_utm(ORIGIN.0, ORIGIN.1, zone);
    let letter = utm::lat_to_zone_letter(ORIGIN.0).expect("the origin is in UTM's latitude range");
    let mut out = format!(
        "Time;{};{};{};Temp C;{};{}\n",
        ECOMAPPER_COLUMNS[0],
        ECOMAPPER_COLUMNS[1],
        ECOMAPPER_STEP,
        ECOMAPPER_COLUMNS[2],
        ECOMAPPER_COLUMNS[3]
    );
    let mut t = 0u32;
    let mut row = |out: &mut String, x: f64, y: f64, z: f64, step: u32, value: f64| {
        let (lat, lon) = utm::wsg84_utm_to_lat_lon(e0 + x, n0 + y, zone, letter)
            .expect("the survey lies inside its UTM zone");
        out.push_str(&format!(
            "{t};{lat:.8};{lon:.8};{step};{:.2};{z:.2};{value:.3}\n",
            18.0 - 0.3 * z
        ));
        t += 1;
    };
    for i in 0..5 {
        row(&mut out, 0.0, -3.0 * (5 - i) as f64, 0.0, 3, 6.0);
    }
    let lines = (EXTENT[1] / 15.0) as u32 + 1;
    let per_line = (EXTENT[0] / 3.0) as u32 + 1;
    let mut along = 0.0;
    for l in 0..lines {
        let y = 15.0 * l as f64;
        for k in 0..per_line {
            let k = if l % 2 == 0 { k } else { per_line - 1 - k };
            let x = 3.0 * k as f64;
            let z = 7.5 - 7.5 * (2.0 * std::f64::consts::PI * along / 60.0).cos();
            along += 3.0;
            let v = chlorophyll(variant, [x, y, z]) + 0.3 * gauss();
            row(&mut out, x, y, z, 15 + l, v);
        }
    }
    out
}
