//! The fuzz harness: generated configs and data files — valid, damaged and extreme (sizes
//! near the limits, huge, denormal and non-finite numbers, wrong shapes and types) — run
//! in process through `Config::from_toml` and the loaders. Each must be Ok or a clear
//! error (a message naming the file), never a panic. A fixed seed makes every CI run try
//! the same cases; the case counts keep it to seconds in the debug build.

use std::path::Path;

use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestRng, TestRunner};

pub(crate) fn runner(cases: u32) -> TestRunner {
    let config = PtConfig {
        cases,
        failure_persistence: None,
        ..PtConfig::default()
    };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[14; 32]))
}

/// Numbers as a careless or hostile user writes them.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        (-1e3f64..1e3).prop_map(|v| format!("{v:?}")),
        Just("0.0".to_string()),
        Just("-0.0".to_string()),
        Just("1e-200".to_string()),
        Just("5e-324".to_string()),
        Just("1e300".to_string()),
        Just("1.7976931348623157e308".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        (0u64..u64::MAX).prop_map(|v| v.to_string()),
        Just("\"3\"".to_string()),
        Just("[1.0, 2.0]".to_string()),
    ]
}

fn count() -> impl Strategy<Value = String> {
    prop_oneof![
        (0u64..300).prop_map(|v| v.to_string()),
        Just("4294967295".to_string()),
        Just("4294967296".to_string()),
        Just("-1".to_string()),
        Just("16777216".to_string()),
        Just("1.5".to_string()),
    ]
}

/// An array of `n` numbers (n may be wrong for the key).
fn list() -> impl Strategy<Value = String> {
    prop::collection::vec(number(), 0..5).prop_map(|v| format!("[{}]", v.join(", ")))
}

fn count_list() -> impl Strategy<Value = String> {
    prop::collection::vec(count(), 0..5).prop_map(|v| format!("[{}]", v.join(", ")))
}

/// Optional `key = value` lines.
fn maybe(key: &'static str, v: impl Strategy<Value = String>) -> impl Strategy<Value = String> {
    prop::option::of(v).prop_map(move |v| v.map_or(String::new(), |v| format!("{key} = {v}\n")))
}

/// A config: a dynamic or field environment with every section's keys drawn from the
/// strategies above. The ground-truth cost limit is kept small so that a generated
/// 4096 × 4096 grid is refused at once instead of built (the refusal is under test too).
fn config_text() -> impl Strategy<Value = String> {
    let env = prop_oneof![
        Just("kind = \"dynamic\"\n".to_string()),
        (
            prop_oneof![Just("s.csv"), Just("r.csv"), Just("a.npy"), Just("missing.csv")],
            maybe("cell_size", number()),
            maybe("cells", count_list()),
            maybe("start", count_list()),
            maybe("k", count()),
            prop_oneof![Just(""), Just("interpolation = \"gp\"\n"), Just("interpolation = \"knn\"\n")],
            maybe("raster_cell_size", number()),
            maybe("nodata", number()),
        )
            .prop_map(|(data, cell, cells, start, k, interp, raster, nodata)| {
                format!("kind = \"field\"\ndata = \"{data}\"\n{cell}{cells}{start}{k}{interp}{raster}{nodata}")
            }),
    ];
    let gp = (
        maybe("mean", number()),
        maybe("outputscale", number()),
        prop_oneof![
            maybe("lengthscale", number()),
            maybe("lengthscales", list()),
        ],
        maybe("noise", number()),
    )
        .prop_map(|(m, o, l, n)| format!("{m}{o}{l}{n}"));
    let episode = (maybe("steps", count()), maybe("total_simulations", count()))
        .prop_map(|(s, t)| format!("{s}{t}"));
    let planner = (
        maybe("gamma", number()),
        maybe("horizon", count()),
        maybe("rollouts_per_leaf", count()),
        maybe("exploration", number()),
    )
        .prop_map(|(g, h, r, e)| format!("{g}{h}{r}{e}"));
    (env, gp, episode, planner, maybe("c", number())).prop_map(|(env, gp, ep, pl, c)| {
        format!(
            "[environment]\n{env}[gp]\n{gp}[episode]\n{ep}[planner]\n{pl}[reward]\n{c}[limits]\nmax_truth_cost = 1e7\n"
        )
    })
}

fn data_files(dir: &Path) {
    std::fs::write(dir.join("s.csv"), "x,y,value\n0,0,1\n6,0,2\n0,6,3\n6,6,4\n").unwrap();
    std::fs::write(dir.join("r.csv"), "1,2,3\n4,nan,6\n7,8,9\n").unwrap();
    std::fs::write(dir.join("a.npy"), npy("<f8", "(2, 3)", false, &[0u8; 48])).unwrap();
}

#[test]
fn configs_build_or_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    data_files(dir.path());
    let path = dir.path().join("fuzz.toml");
    runner(400)
        .run(&config_text(), |text| {
            match gpomcp::config::Config::from_toml(&text, &path) {
                Ok(cfg) => {
                    // A parsed config builds its scenario, with a sane grid and budget.
                    let scenario = cfg.build();
                    prop_assert!(scenario.is_ok(), "{:?}", scenario.err());
                    let g = scenario.unwrap().env.grid().clone();
                    prop_assert!(g.num_cells() as u64 <= gpomcp::limits::MAX_FIELD_CELLS);
                    prop_assert!(cfg.episode.steps >= 2);
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(msg.contains("fuzz.toml"), "{msg}");
                }
            }
            Ok(())
        })
        .unwrap();
}

/// A .npy file with this dtype, shape text and data.
fn npy(descr: &str, shape: &str, fortran: bool, data: &[u8]) -> Vec<u8> {
    let f = if fortran { "True" } else { "False" };
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': {f}, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b.extend(data);
    b
}

fn shape() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::collection::vec(
            prop_oneof![0u64..6, Just(2147483648), Just(u64::MAX), Just(1 << 62)],
            0..4
        )
        .prop_map(|d| format!(
            "({}{})",
            d.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            if d.len() == 1 { "," } else { "" }
        )),
        Just("(3, -2)".to_string()),
        Just("(a, b)".to_string()),
        Just("".to_string()),
    ]
}

/// Data files of every format: valid ones, damaged ones and random bytes.
fn data_file() -> impl Strategy<Value = (&'static str, Vec<u8>)> {
    let csv_cell = prop_oneof![
        number(),
        Just("".to_string()),
        Just("abc".to_string()),
        Just("\u{feff}1".to_string()),
    ];
    let scattered = prop::collection::vec(
        (csv_cell.clone(), csv_cell.clone(), csv_cell.clone()),
        0..12,
    )
    .prop_map(|rows| {
        let mut s = String::from("x,y,value\n");
        for (a, b, c) in rows {
            s.push_str(&format!("{a},{b},{c}\n"));
        }
        ("s.csv", s.into_bytes())
    });
    let raster =
        prop::collection::vec(prop::collection::vec(csv_cell, 0..5), 0..6).prop_map(|rows| {
            let s: String = rows.iter().map(|r| r.join(",") + "\n").collect();
            ("r.csv", s.into_bytes())
        });
    let array = (
        prop_oneof![
            Just("<f8"),
            Just("<f4"),
            Just(">i2"),
            Just("|u1"),
            Just("<c16"),
            Just("<f")
        ],
        shape(),
        any::<bool>(),
        prop::collection::vec(any::<u8>(), 0..200),
    )
        .prop_map(|(d, s, f, data)| ("a.npy", npy(d, &s, f, &data)));
    let asc = (count(), count(), number(), number(), prop::collection::vec(number(), 0..20))
        .prop_map(|(nc, nr, cell, nodata, v)| {
            let text = format!(
                "ncols {nc}\nnrows {nr}\nxllcorner 0\nyllcorner 0\ncellsize {cell}\nNODATA_value {nodata}\n{}\n",
                v.join(" ")
            );
            ("g.asc", text.into_bytes())
        });
    let bytes = (
        prop_oneof![
            Just("b.npy"),
            Just("b.npz"),
            Just("b.tif"),
            Just("b.csv"),
            Just("b.asc")
        ],
        prop::collection::vec(any::<u8>(), 0..300),
    )
        .prop_map(|(n, b)| (n, b));
    prop_oneof![scattered, raster, array, asc, bytes]
}

#[test]
fn data_files_load_or_fail_clearly() {
    use gpomcp::config::{load_samples_with, DataFormat, LoadOptions};
    let dir = tempfile::tempdir().unwrap();
    runner(600)
        .run(&data_file(), |(name, bytes)| {
            let path = dir.path().join(name);
            std::fs::write(&path, &bytes).unwrap();
            let opts = LoadOptions {
                raster: gpomcp::env::loaders::RasterOptions {
                    cell: 1.0,
                    nodata: None,
                    npz_array: None,
                },
                ..Default::default()
            };
            for format in [
                DataFormat::Auto,
                DataFormat::Csv,
                DataFormat::RasterCsv,
                DataFormat::Npy,
            ] {
                match load_samples_with(&path, format, &opts) {
                    Ok((s, _)) => {
                        prop_assert_eq!(s.points.len(), s.values.len());
                        prop_assert!(s.values.iter().all(|v| v.is_finite()));
                    }
                    Err(e) => {
                        let msg = e.to_string();
                        prop_assert!(msg.contains(name), "{msg}");
                    }
                }
            }
            Ok(())
        })
        .unwrap();
}

// Issue 25's generators, one file per theme.
mod curves;
mod serve;
mod sweep;
mod zip;
