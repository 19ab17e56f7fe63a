//! The flags that mirror a config value (`--backend`, `--gpu-precision`): their clap types
//! and their conversion to the library's types, apart from [`super::args`] so that it holds
//! the commands' argument structs alone.

use gpomcp::rollout::gpu::PrecisionChoice;
use gpomcp::rollout::BackendKind;

/// `--backend` (the CLI's mirror of the config's `backend`).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum BackendArg {
    /// A hardware GPU when a cost model says it is faster for the job, else the CPU.
    Auto,
    /// The f64 CPU backend.
    Cpu,
    /// The WGSL backend on any adapter, software ones (Mesa lavapipe) included.
    Gpu,
}

/// `--gpu-precision` (the CLI's mirror of the config's `gpu_precision`).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum GpuPrecisionArg {
    Auto,
    F64,
    F32,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => BackendKind::Auto,
            BackendArg::Cpu => BackendKind::Cpu,
            BackendArg::Gpu => BackendKind::Gpu,
        }
    }
}

impl From<GpuPrecisionArg> for PrecisionChoice {
    fn from(p: GpuPrecisionArg) -> Self {
        match p {
            GpuPrecisionArg::Auto => PrecisionChoice::Auto,
            GpuPrecisionArg::F64 => PrecisionChoice::F64,
            GpuPrecisionArg::F32 => PrecisionChoice::F32,
        }
    }
}
