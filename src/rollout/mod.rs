//! The rollout-backend boundary: the tree hands over batches of simulation requests and
//! gets every step's reward back.
//!
//! A backend owns the beliefs (one GP per episode) so that a device backend can keep each
//! episode's GP data resident and update it incrementally as real samples arrive. The
//! planner never sees the GP: it sees only rewards.

pub mod cpu;
pub mod gpu;
pub mod objective;
pub mod rng;
pub mod select;

use serde::{Deserialize, Serialize};

use crate::env::{CellId, Grid};
use crate::gp::{GpError, Hyperparams};
pub use objective::{Incumbent, RewardKind, RewardSpec};

/// A wave handed to a backend by [`RolloutBackend::submit_wave`].
pub struct WaveTicket(Ticket);

enum Ticket {
    /// Evaluated at submission.
    Done(Vec<Vec<f64>>),
    /// The backend's own record of work in flight.
    InFlight(Box<dyn std::any::Any>),
}

impl WaveTicket {
    /// A ticket for work a backend has in flight.
    pub fn in_flight(work: Box<dyn std::any::Any>) -> Self {
        Self(Ticket::InFlight(work))
    }

    /// The in-flight record, if this ticket holds one.
    pub fn into_in_flight(self) -> Option<Box<dyn std::any::Any>> {
        match self.0 {
            Ticket::InFlight(w) => Some(w),
            Ticket::Done(_) => None,
        }
    }
}

/// A handle to one belief inside a backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BeliefId(pub u32);

/// One simulation: the tree part (fixed cells) followed by a random rollout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimRequest {
    /// The belief (episode) it runs against.
    pub belief: u32,
    /// Cells from the root (index 0, the robot's current cell, not rewarded) to the tree
    /// leaf. Every cell after the root is one simulated step.
    pub path: Vec<CellId>,
    /// Random steps taken after the leaf.
    pub rollout_depth: u32,
    /// Counter-based RNG key of the rollout's actions ([`rng::rollout_key`]).
    pub key: u32,
}

impl SimRequest {
    /// Number of rewarded steps: tree steps plus rollout steps.
    pub fn num_steps(&self) -> usize {
        self.path.len() - 1 + self.rollout_depth as usize
    }
}

/// Errors of a backend.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error(transparent)]
    Gp(#[from] GpError),
    #[error("unknown belief {0}")]
    UnknownBelief(u32),
    #[error("backend capacity: {0}")]
    Capacity(String),
    #[error("GPU device: {0}")]
    Device(String),
}

/// A rollout backend: evaluates batches of simulations against its beliefs.
pub trait RolloutBackend {
    /// A human-readable name ("cpu (1 thread)", an adapter's name, ...).
    fn name(&self) -> String;

    /// Whether [`Self::submit_wave`] returns before the wave is done (a device backend),
    /// so the caller can do other work meanwhile.
    fn overlaps_waves(&self) -> bool {
        false
    }

    /// Starts evaluating `requests`; [`Self::finish_wave`] returns their per-step rewards
    /// (as [`Self::simulate`] would). The default evaluates at once.
    fn submit_wave(&mut self, requests: &[SimRequest]) -> Result<WaveTicket, BackendError> {
        let mut out = vec![Vec::new(); requests.len()];
        self.simulate(requests, &mut out)?;
        Ok(WaveTicket(Ticket::Done(out)))
    }

    /// Waits for a wave [`Self::submit_wave`] started (and only for it).
    fn finish_wave(&mut self, ticket: WaveTicket) -> Result<Vec<Vec<f64>>, BackendError> {
        match ticket.0 {
            Ticket::Done(out) => Ok(out),
            Ticket::InFlight(_) => Err(BackendError::Device(
                "a wave ticket of another backend".into(),
            )),
        }
    }

    /// Where the waves' time went so far, for backends that measure it (the GPU's upload,
    /// device and readback time; `None` on the CPU).
    fn wave_timings(&self) -> Option<gpu::WaveTimings> {
        None
    }

    /// What results files record as the backend ("cpu (1 thread)", "gpu-f64", ...).
    fn label(&self) -> String {
        self.name()
    }

    /// Opens a belief (the prior) over `grid`; the backend keeps it until closed.
    fn open_belief(
        &mut self,
        grid: &Grid,
        hyp: Hyperparams,
        reward: RewardSpec,
    ) -> Result<BeliefId, BackendError>;

    /// Conditions a belief on a real sample.
    fn observe(&mut self, belief: BeliefId, cell: CellId, value: f64) -> Result<(), BackendError>;

    /// Frees a belief.
    fn close_belief(&mut self, belief: BeliefId);

    /// Tells the backend a planning call starts on `belief` from `root`, whose simulations
    /// span at most `max_depth` steps: every cell they can visit is within `max_depth`
    /// moves of `root` (a device backend precomputes those cells; caches may be pruned).
    fn begin_call(&mut self, belief: BeliefId, root: CellId, max_depth: u32);

    /// Evaluates every request; `out[i]` is cleared and receives request i's per-step
    /// rewards (undiscounted), tree steps first. `out.len()` must equal `requests.len()`.
    /// A device failure is an error, never a panic.
    fn simulate(
        &mut self,
        requests: &[SimRequest],
        out: &mut [Vec<f64>],
    ) -> Result<(), BackendError>;
}

/// The cells a request visits after its root: its tree path, then the keyed random walk.
pub fn walk_cells(grid: &Grid, request: &SimRequest, out: &mut Vec<CellId>) {
    out.clear();
    out.extend_from_slice(&request.path[1..]);
    let k = grid.num_actions() as u32;
    let last = *request
        .path
        .last()
        .expect("a request has at least its root cell");
    // In coordinates: `Grid::transition` step by step, without its divisions.
    let mut c = grid.coords(last);
    for step in 0..request.rollout_depth {
        let a = rng::rollout_action(request.key, step, k);
        c = grid.transition_coords(c, a as usize);
        out.push(grid.cell(c));
    }
}

/// Which backend evaluates simulations (`--backend`, config key `backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// A hardware GPU where the cost model says it is faster for the job, else the CPU.
    #[default]
    Auto,
    /// The f64 CPU backend.
    Cpu,
    /// The WGSL backend on any adapter, software ones (Mesa lavapipe) included.
    Gpu,
}

/// A backend made by [`make_backend`].
pub struct MadeBackend {
    pub backend: Box<dyn RolloutBackend>,
    /// A line saying which backend was chosen and why.
    pub message: String,
    /// What `auto` resolved to ([`BackendKind::Cpu`] or [`BackendKind::Gpu`]).
    pub kind: BackendKind,
    /// The arithmetic the simulations run in (the CPU's is always f64): with `kind`, the
    /// backend's identity in a results header.
    pub precision: gpu::Precision,
}

/// What a run on the CPU backend is: the runner gives every episode its own one-thread
/// backend (what `summary.json` records as `cpu (1 thread)`) and spreads episodes over
/// its pool, so a CPU message never names the pool's size as the backend's.
const CPU_EPISODES: &str = "cpu, one thread per episode";

/// What sizes the GPU backend's buffers: samples per belief, steps per simulation, and
/// cells per belief table (`gpu.table_cells`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpuSizes {
    pub max_samples: u32,
    pub max_depth: u32,
    pub table_cells: u32,
}

/// Creates the backend `kind` names. `threads` sizes the CPU backend (0 = all cores);
/// `sizes` size the GPU backend's buffers; `precision` picks the GPU's arithmetic;
/// `workload` is what `auto` decides for ([`select`]).
pub fn make_backend(
    kind: BackendKind,
    threads: usize,
    sizes: GpuSizes,
    precision: gpu::PrecisionChoice,
    workload: &select::Workload,
) -> Result<MadeBackend, gpu::GpuError> {
    use gpu::{AdapterChoice, GpuBackend, Precision};
    let GpuSizes {
        max_samples,
        max_depth,
        ..
    } = sizes;
    let cores = cpu::resolve_threads(threads);
    match kind {
        BackendKind::Cpu => {
            let b = cpu::CpuBackend::from_env(threads)?;
            let message = format!("backend: {CPU_EPISODES}");
            Ok(MadeBackend {
                backend: Box::new(b),
                message,
                kind: BackendKind::Cpu,
                precision: Precision::F64,
            })
        }
        BackendKind::Gpu => {
            let b = GpuBackend::new(AdapterChoice::Any, precision, max_samples, max_depth)?
                .with_table_cells(sizes.table_cells);
            let mut message = format!("backend: {}", b.name());
            if b.precision() == Precision::F32 {
                if let Some(w) = select::f32_warning(workload) {
                    message = format!("{message}\n{w}");
                }
            }
            Ok(MadeBackend {
                precision: b.precision(),
                backend: Box::new(b),
                message,
                kind: BackendKind::Gpu,
            })
        }
        BackendKind::Auto => {
            let probe = with_runtime_dir(|| {
                GpuBackend::new(
                    AdapterChoice::HardwareOnly,
                    precision,
                    max_samples,
                    max_depth,
                )
                .map(|b| b.with_table_cells(sizes.table_cells))
            });
            match probe {
                Ok(b) => {
                    let has_f64 = b.precision() == Precision::F64;
                    match select::prefer_cpu(workload, has_f64, cores) {
                        None => {
                            let message = format!(
                                "backend (auto): {} — estimated faster than {cores} CPU core(s) for this job",
                                b.name()
                            );
                            Ok(MadeBackend {
                                precision: b.precision(),
                                backend: Box::new(b),
                                message,
                                kind: BackendKind::Gpu,
                            })
                        }
                        Some(why) => {
                            let message = format!(
                                "backend (auto): {CPU_EPISODES}, over {}: {why} (--backend gpu forces the GPU)",
                                b.adapter_name()
                            );
                            Ok(MadeBackend {
                                backend: Box::new(cpu::CpuBackend::from_env(threads)?),
                                message,
                                kind: BackendKind::Cpu,
                                precision: Precision::F64,
                            })
                        }
                    }
                }
                Err(e) => {
                    let b = cpu::CpuBackend::from_env(threads)?;
                    let message = match &e {
                        // The only adapters are software ones: say so instead of advising
                        // the install of the driver that was just found.
                        gpu::GpuError::NoAdapter { seen, .. } if seen.contains("(Cpu)") => {
                            format!(
                                "backend (auto): {CPU_EPISODES} — software adapter found, not used for auto (use --backend gpu): {seen}"
                            )
                        }
                        _ => format!("backend (auto): {CPU_EPISODES} — no hardware GPU ({e})"),
                    };
                    Ok(MadeBackend {
                        backend: Box::new(b),
                        message,
                        kind: BackendKind::Cpu,
                        precision: Precision::F64,
                    })
                }
            }
        }
    }
}

/// Runs `probe` with `XDG_RUNTIME_DIR` pointing at a private, empty directory when it is
/// unset or not a directory: Mesa's window-system layer prints "XDG_RUNTIME_DIR is invalid
/// or not set" while enumerating adapters, even for headless compute, which is noise when
/// `auto` only probes. A valid value is left alone; the variable is restored afterwards.
fn with_runtime_dir<T>(probe: impl FnOnce() -> T) -> T {
    const VAR: &str = "XDG_RUNTIME_DIR";
    let valid = std::env::var_os(VAR).is_some_and(|d| std::path::Path::new(&d).is_dir());
    if valid {
        return probe();
    }
    let old = std::env::var_os(VAR);
    let dir = std::env::temp_dir().join(format!("gpomcp-runtime-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_err() {
        return probe();
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
    }
    std::env::set_var(VAR, &dir);
    let out = probe();
    match old {
        Some(v) => std::env::set_var(VAR, v),
        None => std::env::remove_var(VAR),
    }
    let _ = std::fs::remove_dir_all(&dir);
    out
}

/// Puts `item` into the first free slot of `slots` (or a new one) and returns its index:
/// how both backends hand out belief ids.
pub(crate) fn insert_slot<T>(slots: &mut Vec<Option<T>>, item: T) -> usize {
    match slots.iter().position(Option::is_none) {
        Some(i) => {
            slots[i] = Some(item);
            i
        }
        None => {
            slots.push(Some(item));
            slots.len() - 1
        }
    }
}
