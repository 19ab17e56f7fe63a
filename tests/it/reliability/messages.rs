//! Issue 25's message cases: an error says each thing once, names the coordinate that is
//! out of range and the file a fit failed on; the device check finds a build in
//! `CARGO_TARGET_DIR`.

use std::path::Path;
use std::process::Output;

use crate::common::{gpomcp, repo};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fails(o: &Output) -> String {
    let e = stderr(o);
    assert!(
        !o.status.success(),
        "expected a failure, got success; stderr: {e}"
    );
    assert_eq!(o.status.code(), Some(1), "stderr: {e}");
    assert!(!e.contains("panicked"), "a panic: {e}");
    e
}

/// The `error: ...` line (other lines, e.g. "FILE: detected format csv", name the file too).
fn error_line(stderr: &str) -> String {
    let line = stderr.lines().find(|l| l.starts_with("error: "));
    line.unwrap_or_else(|| panic!("no error line in: {stderr}"))
        .to_string()
}

#[test]
fn a_missing_config_says_why_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.toml");
    let o = gpomcp()
        .args(["run", "--config"])
        .arg(&missing)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let e = fails(&o);
    assert!(e.contains("missing.toml"), "{e}");
    // The OS's reason ("No such file or directory (os error 2)") once, not "X: X".
    assert_eq!(e.matches("os error 2").count(), 1, "{e}");
}

/// A scattered-samples CSV whose x coordinates are each finite but ±1.7e308 apart.
fn far_apart_csv(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("far.csv");
    std::fs::write(&p, "x,y,value\n-1.7e308,0,1\n1.7e308,0,2\n0,10,3\n").unwrap();
    p
}

#[test]
fn an_infinite_extent_names_the_coordinate_in_fit_and_run() {
    let dir = tempfile::tempdir().unwrap();
    let csv = far_apart_csv(dir.path());
    let o = gpomcp().args(["fit", "--data"]).arg(&csv).output().unwrap();
    let e = error_line(&fails(&o));
    assert!(
        e.contains("far.csv") && e.contains("x coordinates span"),
        "{e}"
    );
    assert!(e.contains("-1.7e308") && e.contains("1.7e308"), "{e}");

    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[environment]\nkind = \"field\"\ndata = \"far.csv\"\n\
         [gp]\nmean = 0.0\noutputscale = 1.0\nnoise = 0.01\nlengthscale = 3.0\n",
    )
    .unwrap();
    let o = gpomcp()
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let e = error_line(&fails(&o));
    // Before: "a inf m extent at 3 m per cell" (no coordinate named).
    assert!(
        e.contains("far.csv") && e.contains("x coordinates span"),
        "{e}"
    );
    assert!(!e.contains("inf m extent"), "{e}");
}

#[test]
fn fit_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // Identical values: the outputscale cannot be fitted.
    let flat = dir.path().join("flat.csv");
    std::fs::write(&flat, "x,y,value\n0,0,2\n10,0,2\n0,10,2\n").unwrap();
    let o = gpomcp()
        .args(["fit", "--data"])
        .arg(&flat)
        .output()
        .unwrap();
    let e = error_line(&fails(&o));
    assert!(e.contains("identical"), "{e}");
    assert!(e.contains("flat.csv"), "the file is not named: {e}");
}

/// `scripts/device-check.sh` with `CARGO_TARGET_DIR` set: a cargo that builds into that
/// directory (a stand-in that succeeds, so no release build runs here) and a binary there
/// that answers `adapters` with a marker. The script must run that binary, not look for
/// `target/release/gpomcp` and stop.
#[cfg(unix)]
#[test]
fn the_device_check_finds_the_binary_in_cargo_target_dir() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let bin_dir = dir.path().join("bin");
    let target = dir.path().join("tgt");
    std::fs::create_dir_all(&bin_dir).unwrap();
    std::fs::create_dir_all(target.join("release")).unwrap();
    let script = |p: &Path, body: &str| {
        std::fs::write(p, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
    };
    script(&bin_dir.join("cargo"), "exit 0");
    script(
        &target.join("release/gpomcp"),
        "[ \"$1\" = adapters ] && echo 'chosen: stand-in-adapter SHADER_F64: no' && exit 0\nexit 1",
    );
    let path = format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap());
    let out = dir.path().join("out");
    let o = std::process::Command::new("bash")
        .arg(repo("scripts/device-check.sh"))
        .arg("--quick")
        .env("PATH", path)
        .env("CARGO_TARGET_DIR", &target)
        .env("OUT", &out)
        .output()
        .unwrap();
    let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(!all.contains("not found"), "{all}");
    assert!(
        all.contains("stand-in-adapter"),
        "the binary in CARGO_TARGET_DIR did not run: {all}"
    );
}

#[test]
fn a_field_value_beyond_the_live_limit_names_the_file_and_sample() {
    // `serve` refuses values beyond ±1e100; a data file holding one is refused when it is
    // loaded, so every field `run` takes can be replayed live.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.csv");
    std::fs::write(&p, "x,y,value\n0,0,1\n10,0,-1e200\n0,10,3\n").unwrap();
    let o = gpomcp().args(["fit", "--data"]).arg(&p).output().unwrap();
    let e = error_line(&fails(&o));
    assert!(e.contains("huge.csv") && e.contains("sample 2"), "{e}");
    assert!(e.contains("-1e200") && e.contains("1e100"), "{e}");
    // At the limit it loads.
    std::fs::write(&p, "x,y,value\n0,0,1\n10,0,-1e100\n0,10,3\n").unwrap();
    let s = gpomcp::env::loaders::load_scattered_csv(&p, &Default::default()).unwrap();
    assert_eq!(s.values[1], -1e100);
}

#[test]
fn a_detected_format_is_reported_by_the_library_and_said_by_the_cli() {
    // The library does not print: it records the detection in the config, and `run`
    // says it. A config naming its format records nothing.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.csv"),
        "x,y,value\n0,0,1\n10,0,2\n0,10,3\n10,10,4\n",
    )
    .unwrap();
    let text = |format: &str| {
        format!(
            "[environment]\nkind = \"field\"\ndata = \"s.csv\"\n{format}\n[gp]\nmean = 0.0\noutputscale = 1.0\nnoise = 0.01\nlengthscale = 3.0\n[episode]\nsteps = 4\ntotal_simulations = 40\n"
        )
    };
    let path = dir.path().join("c.toml");
    let cfg = gpomcp::config::Config::from_toml(&text(""), &path).unwrap();
    let (file, format) = cfg.detected_format.expect("auto-detected");
    assert_eq!(file, dir.path().join("s.csv"));
    assert_eq!(format, gpomcp::env::loaders::FileFormat::Csv);
    let cfg = gpomcp::config::Config::from_toml(&text("format = \"csv\""), &path).unwrap();
    assert_eq!(cfg.detected_format, None);
    std::fs::write(&path, text("")).unwrap();
    let o = gpomcp()
        .args(["run", "--backend", "cpu", "--config"])
        .arg(&path)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert_eq!(e.matches("detected format csv").count(), 1, "{e}");
}
