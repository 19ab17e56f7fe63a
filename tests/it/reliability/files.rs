//! Issue 25's regression cases (files): atomic writes replace only regular files,
//! `experiment --out` has `run`'s lock and earlier-run guard, a resumed `run` never mixes
//! the one-seed and many-seed layouts, and a raster's size is bounded before it is
//! decompressed or allocated.

use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use gpomcp::env::loaders::{load_raster, FileFormat, RasterOptions};

// The builder is shared with the other theme (fuzz/zip.rs, reliability/files.rs), whose
// module is private to its parent: each includes the file.
#[allow(clippy::duplicate_mod)]
#[path = "../fuzz/npz_build.rs"]
mod npz_build;

/// Runs the binary: (exit code, stderr).
fn cli(args: &[&dyn AsRef<std::ffi::OsStr>]) -> (Option<i32>, String) {
    let out = crate::common::gpomcp()
        .args(args.iter().map(|a| a.as_ref()))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn mkfifo(p: &Path) {
    let s = Command::new("mkfifo").arg(p).status().expect("mkfifo runs");
    assert!(s.success(), "mkfifo {}", p.display());
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn atomic_writes_refuse_fifos_and_links_to_devices() {
    let dir = tempfile::tempdir().unwrap();
    // A FIFO where the survey is to go: refused, and still a FIFO afterwards.
    let fifo = dir.path().join("lake.csv");
    mkfifo(&fifo);
    let (code, err) = cli(&[&"synth-lake", &"--out", &fifo]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&fifo.display().to_string()) && err.contains("FIFO"),
        "{err}"
    );
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    // Links to character devices (the link is followed only to a regular file): the
    // link and the device are both left as they were.
    for dev in ["/dev/full", "/dev/null"] {
        let link = dir.path().join("to-dev.csv");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(dev, &link).unwrap();
        let (code, err) = cli(&[&"synth-lake", &"--out", &link]);
        assert_eq!(code, Some(1), "{dev}: {err}");
        assert!(
            err.contains(&link.display().to_string()) && err.contains("character device"),
            "{err}"
        );
        assert_eq!(std::fs::read_link(&link).unwrap(), Path::new(dev));
        assert!(std::fs::metadata(dev).unwrap().file_type().is_char_device());
    }
    // A dangling link: refused, nothing created where it points.
    let dangling = dir.path().join("dangling.csv");
    std::os::unix::fs::symlink("nowhere.csv", &dangling).unwrap();
    let (code, err) = cli(&[&"synth-lake", &"--out", &dangling]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("missing"), "{err}");
    // No temporary file was left (or even made) beside any of them.
    assert_eq!(
        names(dir.path()),
        ["dangling.csv", "lake.csv", "to-dev.csv"]
    );
    // The library's writer refuses the same, naming the path (every results file goes
    // through it).
    let e = gpomcp::episode_files::write_atomic(&fifo, b"{}").unwrap_err();
    assert_eq!(e.path, fifo);
    assert!(e.to_string().contains("FIFO"), "{e}");
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let e = gpomcp::episode_files::write_atomic(&sub, b"{}").unwrap_err();
    assert!(e.to_string().contains("a directory"), "{e}");
}

#[test]
fn a_link_to_a_regular_file_is_followed_and_stays_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let real = dir.path().join("real.csv");
    std::fs::write(&real, "old").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink("real.csv", &link).unwrap();
    let (code, err) = cli(&[&"synth-lake", &"--out", &link, &"--seed", &"3"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(
        std::fs::read_to_string(&real).unwrap(),
        gpomcp::env::synth::survey_log(1, 3)
    );
    assert_eq!(names(dir.path()), ["link.csv", "real.csv"]);
}

/// A configs directory for the `combined` suite (`t-baseline.toml`, `t-combined.toml`)
/// of short dynamic-function episodes.
fn suite_configs(dir: &Path) -> PathBuf {
    let c = dir.join("configs");
    std::fs::create_dir_all(&c).unwrap();
    for (name, sims) in [("t-baseline.toml", 30), ("t-combined.toml", 40)] {
        std::fs::write(
            c.join(name),
            super::dynamic_config(&format!("steps = 6\ntotal_simulations = {sims}"), ""),
        )
        .unwrap();
    }
    c
}

fn experiment(
    configs: &Path,
    out: &Path,
    suite: &str,
    seeds: &str,
    extra: &[&str],
) -> (Option<i32>, String) {
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![
        &"experiment",
        &suite,
        &"--env",
        &"t",
        &"--configs",
        &configs,
        &"--seeds",
        &seeds,
        &"--out",
        &out,
        &"--threads",
        &"1",
    ];
    for e in extra {
        args.push(e);
    }
    cli(&args)
}

#[test]
fn experiment_out_has_one_writer() {
    let dir = tempfile::tempdir().unwrap();
    let configs = suite_configs(dir.path());
    let out = dir.path().join("out");
    let held = gpomcp::experiment::outdir::lock(&out).unwrap();
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("in use by another gpomcp process")
            && err.contains(&format!("pid {}", std::process::id())),
        "{err}"
    );
    assert_eq!(names(&out), [".gpomcp.lock"]);
    drop(held);
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &[]);
    assert_eq!(code, Some(0), "{err}");
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn experiment_out_into_earlier_results_needs_resume_or_force() {
    let dir = tempfile::tempdir().unwrap();
    let configs = suite_configs(dir.path());
    let out = dir.path().join("out");
    let (code, err) = experiment(&configs, &out, "combined", "0..3", &[]);
    assert_eq!(code, Some(0), "{err}");
    let table = std::fs::read(out.join("table.md")).unwrap();
    // A rerun with fewer seeds is refused (it used to rewrite table.md beside the stale
    // seed directories), and touches nothing.
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("--resume") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(out.join("table.md")).unwrap(), table);
    // --resume continues only the same run or a larger one: seed 2 would be left behind.
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &["--resume"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("t-baseline/seed-2, t-combined/seed-2"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("table.md")).unwrap(), table);
    // A larger run keeps the finished seeds (their files untouched) and runs the others.
    let seed0 = std::fs::read(out.join("t-baseline/seed-0/summary.json")).unwrap();
    let (code, err) = experiment(&configs, &out, "combined", "0..4", &["--resume"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("6 finished episode(s) kept, 2 run"), "{err}");
    assert_eq!(
        std::fs::read(out.join("t-baseline/seed-0/summary.json")).unwrap(),
        seed0
    );
    // The aggregate covers all four seeds: its mean is that of the four episode files.
    let agg = json(&out.join("t-baseline/summary.json"));
    assert_eq!(agg["seeds"], serde_json::json!([0, 1, 2, 3]));
    let rewards: Vec<f64> = (0..4)
        .map(|s| {
            json(&out.join(format!("t-baseline/seed-{s}/summary.json")))["accumulated_reward"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let mean = rewards.iter().sum::<f64>() / 4.0;
    let got = agg["mean_accumulated_reward"].as_f64().unwrap();
    assert!(
        (got - mean).abs() <= 1e-12 * mean.abs().max(1.0),
        "{got} vs {mean}"
    );
    let text = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(text.contains("seeds [0, 1, 2, 3]"), "{text}");
    // Another configuration under the same name is not continued.
    let changed = configs.join("t-combined.toml");
    std::fs::write(
        &changed,
        super::dynamic_config("steps = 6\ntotal_simulations = 50", ""),
    )
    .unwrap();
    let (code, err) = experiment(&configs, &out, "combined", "0..4", &["--resume"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("t-combined/seed-0/summary.json") && err.contains("different configuration"),
        "{err}"
    );
    // --force clears gpomcp's results (and refuses anyone else's).
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &["--force"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("notes.txt"), "{err}");
    assert!(out.join("t-baseline/seed-3").exists());
    std::fs::remove_file(out.join("notes.txt")).unwrap();
    let (code, err) = experiment(&configs, &out, "combined", "0..2", &["--force"]);
    assert_eq!(code, Some(0), "{err}");
    for c in ["t-baseline", "t-combined"] {
        assert_eq!(names(&out.join(c)), ["seed-0", "seed-1", "summary.json"]);
    }
    // The wallclock suite's one-thread total is one measurement: not resumed.
    let wall = dir.path().join("wall");
    let (code, err) = experiment(&configs, &wall, "wallclock", "0..1", &[]);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = experiment(&configs, &wall, "wallclock", "0..2", &["--resume"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("wallclock"), "{err}");
    let (ok, _) = experiment(
        &configs,
        &wall,
        "wallclock",
        "0..1",
        &["--resume", "--force"],
    );
    assert_eq!(ok, Some(2), "clap refuses both");
}

#[test]
fn resume_never_mixes_the_one_seed_and_many_seed_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("short.toml");
    std::fs::write(
        &cfg,
        super::dynamic_config("steps = 6\ntotal_simulations = 30", ""),
    )
    .unwrap();
    // Several seeds into `many`, then one seed resumed into it: refused, the aggregate
    // kept, no stray steps.csv.
    let many = dir.path().join("many");
    let (code, err) = cli(&[
        &"run",
        &"--config",
        &cfg,
        &"--seeds",
        &"0..2",
        &"--out",
        &many,
    ]);
    assert_eq!(code, Some(0), "{err}");
    let agg = std::fs::read(many.join("summary.json")).unwrap();
    let (code, err) = cli(&[
        &"run",
        &"--config",
        &cfg,
        &"--seed",
        &"1",
        &"--resume",
        &"--out",
        &many,
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("several seeds") && err.contains("single-seed") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(many.join("summary.json")).unwrap(), agg);
    assert!(!many.join("steps.csv").exists());
    // Fewer seeds resumed would leave seed-1 beside the new aggregate.
    let (code, err) = cli(&[
        &"run",
        &"--config",
        &cfg,
        &"--seeds",
        &"0..1",
        &"--resume",
        &"--out",
        &many,
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("seed-1"), "{err}");
    assert_eq!(std::fs::read(many.join("summary.json")).unwrap(), agg);
    // The same run resumed: everything kept, nothing run.
    let (code, err) = cli(&[
        &"run",
        &"--config",
        &cfg,
        &"--seeds",
        &"0..2",
        &"--resume",
        &"--out",
        &many,
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("2 finished seed(s) kept, 0 to run"), "{err}");
    // The other way: one seed into `one`, then a range resumed into it (a range of one
    // seed too: it is laid out as several).
    let one = dir.path().join("one");
    let (code, err) = cli(&[&"run", &"--config", &cfg, &"--seed", &"1", &"--out", &one]);
    assert_eq!(code, Some(0), "{err}");
    let summary = std::fs::read(one.join("summary.json")).unwrap();
    for seeds in ["0..2", "1..2"] {
        let (code, err) = cli(&[
            &"run",
            &"--config",
            &cfg,
            &"--seeds",
            &seeds,
            &"--resume",
            &"--out",
            &one,
        ]);
        assert_eq!(code, Some(1), "{seeds}: {err}");
        assert!(
            err.contains("a single-seed run (steps.csv, summary.json)"),
            "{err}"
        );
        assert_eq!(std::fs::read(one.join("summary.json")).unwrap(), summary);
        assert_eq!(names(&one), [".gpomcp.lock", "steps.csv", "summary.json"]);
    }
}

/// The zip bomb: a 16384 × 8192 f8 array of zeros (1 GiB inflated) in ~7 MB.
fn bomb(dir: &Path) -> PathBuf {
    let header = npz_build::npy_header("<f8", "16384, 8192");
    let entry = npz_build::Entry::zeros("chl.npy", &header, 16384 * 8192 * 8);
    let p = dir.join("bomb.npz");
    std::fs::write(&p, npz_build::zip(&[entry])).unwrap();
    p
}

/// `gpomcp ARGS` with its address space capped at 1 GiB (`ulimit -v`): an allocation of
/// the bomb's inflated size aborts instead of taking the machine's memory.
fn capped(args: &[&dyn AsRef<std::ffi::OsStr>]) -> (Option<i32>, String) {
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$@\"")
        .arg("sh")
        .arg(env!("CARGO_BIN_EXE_gpomcp"))
        .args(args.iter().map(|a| a.as_ref()))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_zip_bomb_is_refused_before_it_is_inflated() {
    let dir = tempfile::tempdir().unwrap();
    let p = bomb(dir.path());
    assert!(std::fs::metadata(&p).unwrap().len() < 8 << 20);
    // The cap leaves room for real work: a small array of the same archive kind fits.
    let small_header = npz_build::npy_header("<f8", "8, 8");
    let mut small = npz_build::Entry::zeros("chl.npy", &small_header, 0);
    let mut raw = small_header.clone();
    for i in 0..64 {
        raw.extend(((i % 7) as f64).to_le_bytes());
    }
    small.data = npz_build::deflate_zeros(&raw, 0);
    small.declared_compressed = small.data.len() as u64;
    small.declared_size = raw.len() as u64;
    small.crc = npz_build::crc32(&raw);
    let ok = dir.path().join("small.npz");
    std::fs::write(&ok, npz_build::zip(&[small])).unwrap();
    let (code, err) = capped(&[&"fit", &"--data", &ok, &"--max-points", &"64"]);
    assert_eq!(code, Some(0), "{err}");
    // `fit --data` and `run` on the bomb: an error naming the file and the limit.
    let (code, err) = capped(&[&"fit", &"--data", &p]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("bomb.npz") && err.contains("134217728") && err.contains("16777216"),
        "{err}"
    );
    let cfg = dir.path().join("lake.toml");
    std::fs::write(
        &cfg,
        "[environment]\nkind = \"field\"\ndata = \"bomb.npz\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 3.0\nnoise = 0.01\n[episode]\nsteps = 5\ntotal_simulations = 20\n",
    )
    .unwrap();
    let out = dir.path().join("o");
    let (code, err) = capped(&[&"run", &"--config", &cfg, &"--out", &out]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("bomb.npz") && err.contains("16777216"),
        "{err}"
    );
    // In process, the same.
    let e = gpomcp::env::loaders::npy::read_npz(&p, None).unwrap_err();
    assert!(e.to_string().contains("bomb.npz") && e.to_string().contains("16777216"));
}

fn raster_error(dir: &Path, name: &str, bytes: &[u8], format: FileFormat) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let opts = RasterOptions {
        cell: 1.0,
        ..Default::default()
    };
    let e = load_raster(&p, format, &opts).unwrap_err().to_string();
    assert!(
        e.contains(name) && e.contains(&gpomcp::limits::MAX_FIELD_CELLS.to_string()),
        "{e}"
    );
    e
}

#[test]
fn an_asc_header_past_the_cell_limit_is_refused_before_allocating() {
    // 4097 × 4096 cells, one row past 2^24 (the old bound was 2^28: 2 GiB reserved).
    let dir = tempfile::tempdir().unwrap();
    let text = "ncols 4097\nnrows 4096\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n";
    raster_error(dir.path(), "big.asc", text.as_bytes(), FileFormat::Asc);
}

#[test]
fn a_tiff_past_the_cell_limit_is_refused_before_decoding() {
    // 4097 × 4096 8-bit cells declared, one 16-byte strip present: refused from the
    // header alone.
    let dir = tempfile::tempdir().unwrap();
    let e = raster_error(
        dir.path(),
        "big.tif",
        &tiff_header(4097, 4096),
        FileFormat::Geotiff,
    );
    assert!(e.contains("4097 x 4096"), "{e}");
}

#[test]
fn a_raster_csv_past_the_cell_limit_is_refused_before_storing_it() {
    // One row of 2^24 + 1 zeros (34 MB of text).
    let dir = tempfile::tempdir().unwrap();
    let n = gpomcp::limits::MAX_FIELD_CELLS as usize + 1;
    let mut text = "0,".repeat(n);
    text.pop();
    text.push('\n');
    raster_error(
        dir.path(),
        "big.csv",
        text.as_bytes(),
        FileFormat::RasterCsv,
    );
}

#[test]
fn a_npy_header_past_the_cell_limit_names_the_limit() {
    // 2^24 + 1 one-byte cells declared, no data: the limit, not "need N bytes".
    let dir = tempfile::tempdir().unwrap();
    let header = npz_build::npy_header("|u1", "16777217,");
    raster_error(dir.path(), "big.npy", &header, FileFormat::Npy);
}

/// A little-endian baseline TIFF header of `w` × `h` 8-bit grey cells in one strip of 16
/// bytes (far fewer than it declares).
fn tiff_header(w: u32, h: u32) -> Vec<u8> {
    let entries: [(u16, u16, u32); 9] = [
        (256, 4, w),  // ImageWidth, LONG
        (257, 4, h),  // ImageLength
        (258, 3, 8),  // BitsPerSample, SHORT
        (259, 3, 1),  // Compression: none
        (262, 3, 1),  // PhotometricInterpretation: BlackIsZero
        (273, 4, 0),  // StripOffsets (filled in below)
        (277, 3, 1),  // SamplesPerPixel
        (278, 4, h),  // RowsPerStrip
        (279, 4, 16), // StripByteCounts
    ];
    let data_at = 8 + 2 + 12 * entries.len() as u32 + 4;
    let mut b = b"II*\x00".to_vec();
    b.extend(8u32.to_le_bytes());
    b.extend((entries.len() as u16).to_le_bytes());
    for (tag, kind, value) in entries {
        let value = if tag == 273 { data_at } else { value };
        b.extend(tag.to_le_bytes());
        b.extend(kind.to_le_bytes());
        b.extend(1u32.to_le_bytes());
        if kind == 3 {
            b.extend((value as u16).to_le_bytes());
            b.extend([0, 0]);
        } else {
            b.extend(value.to_le_bytes());
        }
    }
    b.extend(0u32.to_le_bytes());
    b.extend([0u8; 16]);
    b
}
