//! Shared helpers of the integration tests: one small config, one command builder.
//! (Each test binary uses a subset of them.)
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use gpomcp::config::Config;

/// A path under the repository root.
pub fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// `configs/test-small.toml`: the dynamic function, 25 steps, 500 simulations.
pub fn small() -> Config {
    Config::from_path(&repo("configs/test-small.toml")).expect("configs/test-small.toml is valid")
}

/// The small config with dotted keys replaced, given as TOML lines such as
/// `"reward.c" = 1.0` or `"episode.allocation" = { kind = "fixed" }`.
pub fn small_with(overrides: &str) -> Config {
    let table: toml::Table = toml::from_str(overrides).expect("overrides are TOML");
    let pairs: Vec<(String, toml::Value)> = table.into_iter().collect();
    small()
        .with_overrides(&pairs)
        .expect("the overrides are valid keys")
}

/// The `gpomcp` binary of this build.
pub fn gpomcp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A little-endian f64 `.npy` file (C order) of `shape` (as NumPy writes it, e.g. "4, 5")
/// holding `v`.
pub fn npy_f64(shape: &str, v: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({shape}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    out
}

/// A GPU backend on any adapter (f64 where it has it), or `None` with a SKIPPED message
/// when there is none — a failure instead under `GPOMCP_REQUIRE_GPU=1` (CI sets it).
pub fn gpu_or_skip(max_samples: u32, max_depth: u32) -> Option<gpomcp::rollout::gpu::GpuBackend> {
    use gpomcp::rollout::gpu::{AdapterChoice, GpuBackend, PrecisionChoice};
    match GpuBackend::new(
        AdapterChoice::Any,
        PrecisionChoice::Auto,
        max_samples,
        max_depth,
    ) {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("GPOMCP_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("GPOMCP_REQUIRE_GPU=1 but no GPU backend: {e}");
            }
            eprintln!(
                "SKIPPED: no GPU adapter ({e}); set GPOMCP_REQUIRE_GPU=1 to make this a failure"
            );
            None
        }
    }
}
