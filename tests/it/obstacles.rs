//! Obstacles (`[environment] obstacles`, `no_data = "obstacle"`): no executed sample
//! ever lies in a blocked cell, on any planner and either backend; the CPU and (f64) GPU
//! backends give the same trajectory around them; bad obstacle files are errors naming
//! the file.

use std::path::{Path, PathBuf};

use gpomcp::config::Config;
use gpomcp::episode::EpisodeResult;
use gpomcp::runner::{run_episode, run_episode_with};

use super::common::{gpomcp, small_with};

/// The dynamic function's grid: x, y = 0.6 · index, 50 × 50; the start is (25, 25),
/// at (15, 15). The lake is the square [4, 26]² (cells 7..=43 on each axis) and the island
/// the hole [15.5, 19]² (cells 26..=31), just beside the start.
const LAKE: &str = r#"{"type": "FeatureCollection", "features": [{"type": "Feature",
  "properties": {"name": "lake"}, "geometry": {"type": "Polygon", "coordinates": [
  [[4, 4], [26, 4], [26, 26], [4, 26], [4, 4]],
  [[15.5, 15.5], [19, 15.5], [19, 19], [15.5, 19], [15.5, 15.5]]]}}]}"#;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A 50 × 50 mask (y, x): a wall at x = 27 from y = 10 to 40, right of the start, and a
/// blocked block [20, 24] × [26, 30] above it.
fn wall_mask() -> Vec<f64> {
    let mut m = vec![0.0; 2500];
    for y in 10..=40 {
        m[y * 50 + 27] = 1.0;
    }
    for y in 26..=30 {
        for x in 20..=24 {
            m[y * 50 + x] = 1.0;
        }
    }
    m
}

/// The small config (the dynamic function, 25 steps) with these overrides.
fn dynamic(lines: &str) -> Config {
    small_with(lines)
}

/// A raster field whose no-data cells (NaN) are land: 20 × 16 cells, 1 m apart, a NaN
/// border two cells wide and a NaN island at x 12..=14, y 6..=9.
pub(super) fn lake_field(dir: &Path, extra: &str) -> Config {
    let (nx, ny) = (20, 16);
    let mut v = Vec::new();
    for y in 0..ny {
        for x in 0..nx {
            let land = x < 2 || y < 2 || x >= nx - 2 || y >= ny - 2;
            let island = (12..=14).contains(&x) && (6..=9).contains(&y);
            v.push(if land || island {
                f64::NAN
            } else {
                (x as f64 * 0.3).sin() + 0.1 * y as f64
            });
        }
    }
    write(
        dir,
        "lake.npy",
        &super::common::npy_f64(&format!("{ny}, {nx}"), &v),
    );
    let text = format!(
        r#"
[environment]
kind = "field"
data = "lake.npy"
cell_size = 1.0
no_data = "obstacle"
{extra}
[gp]
mean = 0.5
outputscale = 0.5
lengthscale = 3.0
noise = 0.01
[episode]
steps = 25
total_simulations = 400
"#
    );
    Config::from_toml(&text, &dir.join("lake.toml")).unwrap()
}

fn assert_never_blocked(cfg: &Config, r: &EpisodeResult, what: &str) {
    let s = cfg.build().unwrap();
    let grid = s.env.grid();
    assert!(grid.blocked.is_some(), "{what}: the grid has its obstacles");
    for rec in &r.records {
        let cell = grid.cell([rec.ix, rec.iy, rec.iz]);
        assert!(
            !grid.is_blocked(cell),
            "{what}: step {} samples blocked cell ({}, {}, {})",
            rec.step,
            rec.ix,
            rec.iy,
            rec.iz
        );
    }
}

/// The configs of every obstacle source, with every planner kind.
fn configs(dir: &Path) -> Vec<(String, Config)> {
    let lake = write(dir, "lake.geojson", LAKE.as_bytes());
    let mask = write(
        dir,
        "mask.npy",
        &super::common::npy_f64("50, 50", &wall_mask()),
    );
    let mut out = Vec::new();
    for kind in ["pomcp", "random_walk", "greedy", "lawnmower"] {
        let k = format!("\"planner.kind\" = \"{kind}\"\n");
        out.push((
            format!("geojson/{kind}"),
            dynamic(&format!(
                "{k}\"environment.obstacles\" = {:?}",
                lake.to_str().unwrap()
            )),
        ));
        out.push((
            format!("mask/{kind}"),
            dynamic(&format!(
                "{k}\"environment.obstacles\" = {:?}",
                mask.to_str().unwrap()
            )),
        ));
        out.push((
            format!("no_data/{kind}"),
            lake_field(dir, &format!("[planner]\nkind = \"{kind}\"")),
        ));
    }
    out
}

#[test]
fn no_sample_lies_in_a_blocked_cell_over_100_episodes_of_every_planner() {
    let dir = tempfile::tempdir().unwrap();
    for (what, cfg) in configs(dir.path()) {
        // 100 seeds for each planner kind, spread over the three sources.
        let seeds = if what.starts_with("geojson") {
            0..34
        } else {
            0..33
        };
        let s = cfg.build().unwrap();
        for seed in seeds {
            let r = run_episode(&s, seed).unwrap();
            assert_never_blocked(&cfg, &r, &format!("{what}, seed {seed}"));
        }
    }
}

#[test]
fn the_lawnmower_detours_around_the_island_and_covers_the_lake() {
    // 400 steps on the no-data lake: its 16 × 12 interior minus the 3 × 4 island leaves
    // 180 free cells, all reachable; a sweep that skips blocked cells and detours visits
    // every one of them, where moves into land would have stalled it at a shore.
    let dir = tempfile::tempdir().unwrap();
    let cfg = lake_field(dir.path(), "[planner]\nkind = \"lawnmower\"")
        .with_overrides(&[
            ("episode.steps".into(), toml::Value::Integer(400)),
            (
                "episode.total_simulations".into(),
                toml::Value::Integer(800),
            ),
        ])
        .unwrap();
    let r = run_episode(&cfg.build().unwrap(), 0).unwrap();
    assert_never_blocked(&cfg, &r, "lawnmower");
    let visited: std::collections::HashSet<(u32, u32)> =
        r.records.iter().map(|s| (s.ix, s.iy)).collect();
    let reach = cfg.obstacles.as_ref().unwrap().reach;
    assert_eq!((reach.free, reach.reachable), (180, 180));
    assert_eq!(visited.len(), 180);
}

#[test]
fn gpu_and_cpu_give_the_same_trajectory_around_obstacles() {
    let dir = tempfile::tempdir().unwrap();
    let mut ran = 0;
    for (what, cfg) in configs(dir.path()) {
        if !what.ends_with("pomcp") && !what.ends_with("greedy") {
            continue;
        }
        let s = cfg.build().unwrap();
        let Some(mut gpu) = super::common::gpu_or_skip(25, 24) else {
            return;
        };
        if gpu.precision() != gpomcp::rollout::gpu::Precision::F64 {
            eprintln!("SKIPPED: the adapter has no f64");
            return;
        }
        for seed in 0..2 {
            let cpu = run_episode(&s, seed).unwrap();
            let g = run_episode_with(&s, seed, &mut gpu, |_| {}).unwrap();
            let path = |r: &EpisodeResult| -> Vec<(u32, u32, u32, u64, u32)> {
                r.records
                    .iter()
                    .map(|x| (x.ix, x.iy, x.iz, x.value.to_bits(), x.simulations))
                    .collect()
            };
            assert_eq!(path(&cpu), path(&g), "{what}, seed {seed}");
            assert_never_blocked(&cfg, &g, &what);
            ran += 1;
        }
    }
    assert_eq!(ran, 12);
}

fn load_err(dir: &Path, obstacles_line: &str) -> String {
    let text = format!(
        "[environment]\nkind = \"dynamic\"\n{obstacles_line}\n[gp]\nmean = 0.02\noutputscale = 0.03\nlengthscale = 4.0\nnoise = 0.003\n[episode]\nsteps = 25\ntotal_simulations = 500\n"
    );
    Config::from_toml(&text, &dir.join("c.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_obstacle_files_are_errors_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    write(
        dir,
        "broken.geojson",
        b"{\"type\": \"Polygon\", \"coordinates\": [[[0,",
    );
    let e = load_err(dir, "obstacles = \"broken.geojson\"");
    assert!(
        e.contains("environment.obstacles")
            && e.contains("broken.geojson")
            && e.contains("not valid GeoJSON"),
        "{e}"
    );
    write(
        dir,
        "empty.geojson",
        br#"{"type": "FeatureCollection", "features": []}"#,
    );
    let e = load_err(dir, "obstacles = \"empty.geojson\"");
    assert!(
        e.contains("empty.geojson") && e.contains("no Polygon"),
        "{e}"
    );
    // Longitude/latitude polygons over the dynamic function's metres.
    write(
        dir,
        "wgs84.geojson",
        br#"{"type": "Polygon", "coordinates": [[[-122.5, 37.7], [-122.4, 37.7], [-122.4, 37.8], [-122.5, 37.7]]]}"#,
    );
    let e = load_err(dir, "obstacles = \"wgs84.geojson\"");
    assert!(
        e.contains("wgs84.geojson") && e.contains("another coordinate system"),
        "{e}"
    );
    // A 10 × 10 mask, neither the grid's 50 × 50 nor covering its 0..29.4 extent.
    write(
        dir,
        "small.npy",
        &super::common::npy_f64("10, 10", &[0.0; 100]),
    );
    let e = load_err(dir, "obstacles = \"small.npy\"");
    assert!(
        e.contains("small.npy") && e.contains("10 × 10 cells") && e.contains("50 × 50"),
        "{e}"
    );
    // The start (25, 25) walled in on four sides.
    let mut m = vec![0.0; 2500];
    for (x, y) in [(24, 25), (26, 25), (25, 24), (25, 26)] {
        m[y * 50 + x] = 1.0;
    }
    write(dir, "walled.npy", &super::common::npy_f64("50, 50", &m));
    let e = load_err(dir, "obstacles = \"walled.npy\"");
    assert!(
        e.contains("environment.obstacles") && e.contains("enclosed"),
        "{e}"
    );
    m[25 * 50 + 25] = 1.0;
    write(dir, "onstart.npy", &super::common::npy_f64("50, 50", &m));
    let e = load_err(dir, "obstacles = \"onstart.npy\"");
    assert!(e.contains("[25, 25, 0]") && e.contains("blocked"), "{e}");
    // `blocked` without polygons, and with a mask raster.
    let e = load_err(dir, "blocked = \"inside\"");
    assert!(e.contains("environment.blocked"), "{e}");
    write(
        dir,
        "ok.npy",
        &super::common::npy_f64("50, 50", &wall_mask()),
    );
    let e = load_err(dir, "obstacles = \"ok.npy\"\nblocked = \"inside\"");
    assert!(
        e.contains("environment.blocked") && e.contains("mask raster"),
        "{e}"
    );
    let e = load_err(dir, "obstacles = \"missing.geojson\"");
    assert!(e.contains("missing.geojson"), "{e}");
}

#[test]
fn run_prints_what_the_obstacles_leave_and_the_summary_counts_free_cells() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    write(dir, "lake.geojson", LAKE.as_bytes());
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "[environment]\nkind = \"dynamic\"\nobstacles = \"lake.geojson\"\n[gp]\nmean = 0.02\noutputscale = 0.03\nlengthscale = 4.0\nnoise = 0.003\n[episode]\nsteps = 10\ntotal_simulations = 100\n",
    )
    .unwrap();
    let out = gpomcp()
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.join("res"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // Inside the square [4, 26]²: cells 7..=43 on each axis (4 / 0.6 = 6.67, 26 / 0.6 =
    // 43.3), 37² = 1369; the island [15.5, 19]²: cells 26..=31 (25.8, 31.7), 6² = 36. Free:
    // 1333 of 2500, all connected.
    assert!(
        err.contains("obstacles: 1167 of 2500 x-y cells blocked; 1333 of the 1333 free ones reachable from the start"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("res/summary.json")).unwrap()).unwrap();
    // Every time slice of the 200 has the same free cells.
    assert_eq!(summary["map_cells"], 1333 * 200);
}

#[test]
fn the_trajectories_figure_draws_the_blocked_cells() {
    // A baselines suite on the dynamic function inside data/dynamic-lake.geojson, one seed,
    // then its figures: the trajectories panel fills blocked cells dark grey (70, 70, 70),
    // a colour the heat map never takes.
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("exp");
    let run = gpomcp()
        .args([
            "experiment",
            "baselines",
            "--env",
            "dynamic-shore",
            "--seeds",
            "0..1",
        ])
        .arg("--configs")
        .arg(super::common::repo("configs/field-ready"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let plot = gpomcp().arg("plot").arg(&out).output().unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    let svg = std::fs::read_to_string(out.join("trajectories.svg")).unwrap();
    let grey = svg.matches("fill=\"#464646\"").count();
    // One grey cell per blocked x-y cell in each of the five planners' panels.
    let cfg = Config::from_path(&super::common::repo(
        "configs/field-ready/dynamic-shore-baseline.toml",
    ))
    .unwrap();
    let r = cfg.obstacles.as_ref().unwrap().reach;
    assert_eq!(
        grey,
        5 * r.blocked,
        "five panels of {} blocked cells",
        r.blocked
    );
}
