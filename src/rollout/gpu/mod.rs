//! The WGSL rollout backend (wgpu, Vulkan), in f64 where the adapter has it.
//!
//! The host side in order: pick an adapter and a precision ([`device`]), compile the one
//! WGSL source specialised for it ([`layout::shader_source`]), keep each belief's GP data
//! resident in device buffers grouped in pages ([`page`]; updated incrementally, one
//! factor row per real sample), precompute every cell within reach of a planning call's
//! root ([`table`], solved by `solve_cells` once per call and reused by every wave of the
//! call), and evaluate batches of simulation requests in one submission per page
//! (`rollout`; encoded, submitted and read back in `wave.rs`). Batches that exceed the
//! dispatch or binding limits are split, never refused.
//!
//! Numbers: the factor L and β come from the same f64 [`Gp`] as the CPU backend. In f64
//! the shader follows the CPU backend's order of operations (the same dot-product
//! grouping, the same kernel sum) with an exp built from + and × (see [`layout`]), so the
//! two agree to within the driver's contraction of multiply-adds and the exp's last bit.
//! In f32 the uploads are rounded once and variances are clamped at 0; how closely that
//! matches the CPU depends on the conditioning of K (see the README).

pub mod accounting;
mod cells;
pub mod device;
pub mod layout;
mod objective_wgsl;
pub mod page;
mod pool;
pub mod table;
mod wave;

use std::time::Duration;

use wgpu::util::DeviceExt;

pub use device::{AdapterChoice, GpuError, PrecisionChoice};
pub use layout::{Precision, MAX_ACTIONS, MAX_STEPS};
pub use table::reachable_cells;

use super::objective::Objective;
use super::{
    BackendError, BeliefId, RewardKind, RewardSpec, RolloutBackend, SimRequest, WaveTicket,
};
use crate::env::{CellId, Grid};
use crate::gp::{Gp, Hyperparams};
use layout::{BeliefMeta, Bytes, ObjectiveMeta, WORKGROUP};
use page::{Page, PageDims};
use wave::InFlight;

/// What a probe dispatch evaluates.
#[derive(Clone, Copy)]
enum Probe {
    Exp,
    Special(SpecialFn),
}

/// The objectives' functions `probe_special` evaluates (the shader's `sp_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecialFn {
    /// [`crate::gp::special::ln`].
    Ln = 0,
    /// [`crate::gp::special::ln_norm_cdf`].
    LnNormCdf = 1,
    /// [`crate::gp::special::ei_unit`].
    EiUnit = 2,
    /// [`crate::gp::special::mes_term`].
    MesTerm = 3,
}

/// Host-side state of one belief.
struct GpuBelief {
    page: usize,
    local: u32,
    grid: Grid,
    gp: Gp,
    objective: Objective,
    meta: BeliefMeta,
    /// Which cell each slot of its device table holds, kept across calls ([`cells`]).
    slots: cells::CellSlots,
}

/// Each belief's table, for [`cells::plan_rounds`].
struct BeliefTables<'a>(&'a mut [Option<GpuBelief>]);

impl cells::Tables for BeliefTables<'_> {
    fn table(&mut self, belief: u32) -> Option<(&Grid, &mut cells::CellSlots, u32)> {
        let b = self.0.get_mut(belief as usize)?.as_mut()?;
        Some((&b.grid, &mut b.slots, b.gp.len() as u32))
    }
}

/// Cells a belief's device table holds by default (`gpu.table_cells`): at 200 samples in
/// f64, 2,048 × 200 × 8 B = 3.3 MB of v, so a belief stays under 4 MB.
pub const DEFAULT_TABLE_CELLS: u32 = 2048;

/// The fewest table cells allowed: one simulation's (its root and 32 steps).
pub const MIN_TABLE_CELLS: u32 = MAX_STEPS + 1;

/// Where a wave's wall time went, summed over waves (see `gpomcp bench`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WaveTimings {
    /// Waves (calls of `simulate`).
    pub waves: u64,
    /// Encoding requests and uploading them (host → device).
    pub upload: Duration,
    /// From submission until the device finished (solve + rollout kernels).
    pub dispatch: Duration,
    /// Copying the outputs back and decoding them.
    pub readback: Duration,
}

/// The GPU backend.
pub struct GpuBackend {
    dev: device::Device,
    pages: Vec<Page>,
    beliefs: Vec<Option<GpuBelief>>,
    /// Samples per belief (sizes the factor's buffers).
    max_samples: u32,
    /// Steps per simulation (sizes the per-call cell table).
    max_depth: u32,
    /// A tighter per-binding limit than the adapter's, if set (to exercise the splitting
    /// of pages and batches on any adapter).
    binding_limit: Option<u64>,
    /// Rollout dispatches issued so far.
    dispatches: u64,
    timings: WaveTimings,
    /// Wave buffers kept between waves ([`pool`]).
    pool: pool::BufferPool,
    /// Cells per belief table (at most; fewer when a call's whole reach is smaller).
    table_cells: u32,
    /// Rounds numbered so far (the tables' recency stamps).
    stamp: u64,
    counts: accounting::TableCounts,
}

fn storage(device: &wgpu::Device, label: &str, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        // wgpu wants non-empty, 4-byte-aligned buffers.
        size: bytes.max(16).next_multiple_of(4),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

/// Whether one belief of `max_samples` samples (and the smallest cell table) fits in
/// `max_binding` bytes per buffer; the error says how far off it is.
pub fn belief_fits(max_samples: u32, max_binding: u64, p: Precision) -> Result<(), String> {
    if PageDims::fit(max_samples, 1, max_binding, p).is_some() {
        return Ok(());
    }
    let n = max_samples as u64;
    Err(format!(
        "episode.steps = {max_samples}: one belief's GP factor needs {} bytes ({n}·({n} + 1)/2 values of {} bytes), more than the adapter's {max_binding} bytes per buffer; use fewer steps or --backend cpu",
        n * (n + 1) / 2 * p.bytes(),
        p.bytes()
    ))
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

impl GpuBackend {
    /// Opens an adapter and compiles the shader in the precision `precision` resolves to.
    /// Beliefs hold up to `max_samples` real samples; simulations span at most
    /// `max_depth` steps (≤ [`MAX_STEPS`]).
    pub fn new(
        choice: AdapterChoice,
        precision: PrecisionChoice,
        max_samples: u32,
        max_depth: u32,
    ) -> Result<Self, GpuError> {
        let dev = device::open(choice, precision)?;
        // Refuse up front a belief no buffer of this adapter can hold (wgpu would panic
        // creating it): the factor alone is n(n+1)/2 values of `max_samples` samples.
        let l = &dev.limits;
        let binding = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        if let Err(message) = belief_fits(max_samples, binding, dev.precision) {
            return Err(GpuError::Capacity {
                adapter: format!("{} ({:?})", dev.info.name, dev.info.device_type),
                message,
            });
        }
        Ok(Self {
            dev,
            pages: Vec::new(),
            beliefs: Vec::new(),
            max_samples,
            max_depth: max_depth.min(MAX_STEPS),
            binding_limit: None,
            dispatches: 0,
            timings: WaveTimings::default(),
            pool: pool::BufferPool::default(),
            table_cells: DEFAULT_TABLE_CELLS,
            stamp: 0,
            counts: accounting::TableCounts::default(),
        })
    }

    /// Holds at most `cells` (≥ [`MIN_TABLE_CELLS`]) cells per belief table, for beliefs
    /// opened afterwards: fewer cells, less memory, more solves when simulations roam.
    /// The numbers never change.
    pub fn with_table_cells(mut self, cells: u32) -> Self {
        self.table_cells = cells.max(MIN_TABLE_CELLS);
        self
    }

    /// What the backend issued so far: table solves and simulations, and their FLOPs.
    pub fn table_counts(&self) -> accounting::TableCounts {
        self.counts
    }

    /// The device bytes of each open belief's buffers.
    pub fn belief_bytes(&self) -> Vec<accounting::BeliefBytes> {
        self.beliefs
            .iter()
            .flatten()
            .map(|b| accounting::belief_bytes(&self.pages[b.page].dims, self.dev.precision))
            .collect()
    }

    /// Pretends the adapter allows at most `bytes` per storage binding, so beliefs spread
    /// over more pages and batches split into more dispatches; the numbers must not
    /// change. Applies to beliefs opened afterwards.
    pub fn with_binding_limit(mut self, bytes: u64) -> Self {
        self.binding_limit = Some(bytes);
        self
    }

    /// The adapter's name and type.
    pub fn adapter_name(&self) -> String {
        let i = &self.dev.info;
        format!("{} ({:?}, {:?})", i.name, i.device_type, i.backend)
    }

    /// The precision the shaders run in.
    pub fn precision(&self) -> Precision {
        self.dev.precision
    }

    /// Wave buffers (shape, requests, outputs, staging) created so far: the rest of the
    /// waves reused them ([`pool`]).
    pub fn wave_buffers_created(&self) -> u64 {
        self.pool.created()
    }

    /// Pages of beliefs allocated so far.
    pub fn num_pages(&self) -> usize {
        self.pages.len()
    }

    /// Rollout dispatches issued so far.
    pub fn rollout_dispatches(&self) -> u64 {
        self.dispatches
    }

    /// Where the waves' time went so far.
    pub fn timings(&self) -> WaveTimings {
        self.timings
    }

    /// Whether the adapter is a hardware GPU.
    pub fn is_hardware(&self) -> bool {
        device::is_hardware(self.dev.info.device_type)
    }

    /// The largest buffer one binding may hold.
    fn max_binding(&self) -> u64 {
        let l = &self.dev.limits;
        let adapter = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        self.binding_limit.map_or(adapter, |b| b.min(adapter))
    }

    fn write_meta(&self, b: &GpuBelief) {
        let page = &self.pages[b.page];
        let p = self.dev.precision;
        self.dev.queue.write_buffer(
            &page.meta,
            page.dims.meta_offset(b.local, p),
            &b.meta.encode(p),
        );
    }

    fn uniform(&self, d: &PageDims, count: u32) -> wgpu::Buffer {
        let shape = [d.n_cap, d.cell_cap, d.hash_cap, count];
        self.dev
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shape"),
                contents: bytemuck::cast_slice(&shape),
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    fn init(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        let pad = [0u8; 16];
        let contents = if bytes.is_empty() { &pad[..] } else { bytes };
        self.dev
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
            })
    }

    fn staging(&self, size: u64) -> wgpu::Buffer {
        self.dev.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: size.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn belief(&self, id: u32) -> Result<&GpuBelief, BackendError> {
        self.beliefs
            .get(id as usize)
            .and_then(Option::as_ref)
            .ok_or(BackendError::UnknownBelief(id))
    }

    /// The shader's exp of each value (the kernel's exp: f64 from + and × only, or the
    /// hardware's f32 exp), to pin it to the CPU's.
    pub fn probe_exp(&mut self, xs: &[f64]) -> Result<Vec<f64>, BackendError> {
        self.probe(Probe::Exp, xs)
    }

    /// The shader's objective function `f` of each value ([`SpecialFn`]), to pin it to the
    /// CPU's [`crate::gp::special`].
    pub fn probe_special(&mut self, f: SpecialFn, xs: &[f64]) -> Result<Vec<f64>, BackendError> {
        self.probe(Probe::Special(f), xs)
    }

    fn probe(&mut self, what: Probe, xs: &[f64]) -> Result<Vec<f64>, BackendError> {
        let prec = self.dev.precision;
        let mut b = Bytes::new(prec);
        b.reals(xs);
        let data = self.init("probe", &b.0);
        // `probe_special` reads the function's number where the pages keep n_cap.
        let (pipeline, selector) = match what {
            Probe::Exp => (&self.dev.probe, 0),
            Probe::Special(f) => (&self.dev.probe_special, f as u32),
        };
        let dims = PageDims {
            n_cap: selector,
            cell_cap: 0,
            hash_cap: 0,
            beliefs: 0,
        };
        let uniform = self.uniform(&dims, xs.len() as u32);
        let bind = self
            .dev
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("probe"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[entry(0, &uniform), entry(2, &data)],
            });
        let size = b.0.len() as u64;
        let staging = self.staging(size);
        let mut encoder = self.dev.device.create_command_encoder(&Default::default());
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups((xs.len() as u32).div_ceil(WORKGROUP), 1, 1);
        drop(pass);
        encoder.copy_buffer_to_buffer(&data, 0, &staging, 0, size);
        self.dev.queue.submit([encoder.finish()]);
        let bytes = self.read_back(&[(staging, size)], None)?;
        Ok(layout::decode_reals(prec, &bytes[0]))
    }

    /// The cells as the shader walked them (one dispatch).
    pub fn walk(&mut self, request: &SimRequest) -> Result<Vec<CellId>, BackendError> {
        Ok(self
            .evaluate(std::slice::from_ref(request))?
            .pop()
            .expect("one request in, one out")
            .iter()
            .map(|s| s.1)
            .collect())
    }
}

impl RolloutBackend for GpuBackend {
    fn name(&self) -> String {
        format!("{}: {}", self.dev.precision.label(), self.adapter_name())
    }

    fn label(&self) -> String {
        self.dev.precision.label().to_string()
    }

    fn wave_timings(&self) -> Option<WaveTimings> {
        Some(self.timings)
    }

    fn overlaps_waves(&self) -> bool {
        true
    }

    fn submit_wave(&mut self, requests: &[SimRequest]) -> Result<WaveTicket, BackendError> {
        Ok(WaveTicket::in_flight(Box::new(self.submit(requests)?)))
    }

    fn finish_wave(&mut self, ticket: WaveTicket) -> Result<Vec<Vec<f64>>, BackendError> {
        let f = ticket
            .into_in_flight()
            .and_then(|b| b.downcast::<InFlight>().ok())
            .ok_or_else(|| BackendError::Device("a wave ticket of another backend".into()))?;
        Ok(self
            .collect(*f)?
            .into_iter()
            .map(|steps| steps.into_iter().map(|s| s.0).collect())
            .collect())
    }

    fn open_belief(
        &mut self,
        grid: &Grid,
        hyp: Hyperparams,
        reward: RewardSpec,
    ) -> Result<BeliefId, BackendError> {
        let gp = Gp::new(hyp)?;
        if grid.num_actions() > MAX_ACTIONS {
            return Err(BackendError::Capacity(format!(
                "the GPU backend supports at most {MAX_ACTIONS} actions, the grid has {}",
                grid.num_actions()
            )));
        }
        let prec = self.dev.precision;
        // The largest reach of any root: from the grid's centre, without obstacles (which
        // only shrink a root's reach: its free cells and walls are a subset of it).
        let open = Grid {
            blocked: None,
            ..grid.clone()
        };
        let centre = grid.cell(grid.dims.map(|d| d / 2));
        let reach = reachable_cells(&open, centre, self.max_depth).len() as u32;
        let cell_cap = reach.min(self.table_cells);
        let page = match self
            .pages
            .iter()
            .position(|p| p.dims.cell_cap >= cell_cap && p.taken.iter().any(|s| !s))
        {
            Some(p) => p,
            None => {
                let dims = PageDims::fit(self.max_samples, cell_cap, self.max_binding(), prec)
                    .ok_or_else(|| {
                        BackendError::Capacity(format!(
                            "one belief's buffers ({cell_cap} cells within {} steps × {} samples, {prec:?}) exceed the adapter's {} bytes per binding",
                            self.max_depth,
                            self.max_samples,
                            self.max_binding()
                        ))
                    })?;
                self.pages.push(Page::new(&self.dev.device, dims, prec));
                self.pages.len() - 1
            }
        };
        let local = self.pages[page]
            .taken
            .iter()
            .position(|s| !s)
            .expect("the page has a free slot");
        self.pages[page].taken[local] = true;
        let mut actions = [[0i32; 4]; MAX_ACTIONS];
        for (a, off) in grid.actions.iter().enumerate() {
            actions[a] = [off[0], off[1], off[2], 0];
        }
        let meta = BeliefMeta {
            dims: [
                grid.dims[0],
                grid.dims[1],
                grid.dims[2],
                grid.num_actions() as u32,
            ],
            actions,
            n: 0,
            reward_kind: match reward.kind {
                RewardKind::MeanPlusCStd => 0,
                RewardKind::MeanPlusCVar => 1,
                RewardKind::InformationGain => 2,
                RewardKind::ExpectedImprovement => 3,
                RewardKind::MaxValueEntropy => 4,
            },
            hash_mask: self.pages[page].dims.hash_cap - 2,
            num_cells: cell_cap,
            origin: grid.origin,
            step: grid.step,
            neg_half_inv_l2: hyp.lengthscales.map(|l| -0.5 / (l * l)),
            mean: hyp.mean,
            outputscale: hyp.outputscale,
            noise: hyp.noise,
            c: reward.c,
            objective: ObjectiveMeta {
                xi: reward.xi,
                ..ObjectiveMeta::default()
            },
        };
        let belief = GpuBelief {
            page,
            local: local as u32,
            grid: grid.clone(),
            gp,
            objective: Objective::new(reward),
            meta,
            slots: cells::CellSlots::new(cell_cap),
        };
        self.write_meta(&belief);
        let id = super::insert_slot(&mut self.beliefs, belief);
        Ok(BeliefId(id as u32))
    }

    fn observe(&mut self, id: BeliefId, cell: CellId, value: f64) -> Result<(), BackendError> {
        let prec = self.dev.precision;
        let b = self
            .beliefs
            .get_mut(id.0 as usize)
            .and_then(Option::as_mut)
            .ok_or(BackendError::UnknownBelief(id.0))?;
        let i = b.gp.len() as u32;
        let page = &self.pages[b.page];
        if i >= page.dims.n_cap {
            return Err(BackendError::Capacity(format!(
                "the GPU backend was sized for {} samples per belief",
                page.dims.n_cap
            )));
        }
        let p = b.grid.point(cell);
        b.gp.push(p, value)?;
        b.objective.observe(value);
        // Incremental upload: the new sample (with its β entry) and the new factor row.
        let beta = b.gp.beta()[i as usize];
        let mut sample = Bytes::new(prec);
        sample.reals(&[p[0], p[1], p[2], beta]);
        self.dev.queue.write_buffer(
            &page.samples,
            page.dims.sample_offset(b.local, i, prec),
            &sample.0,
        );
        let mut row = Bytes::new(prec);
        row.reals(b.gp.factor_row(i as usize));
        self.dev.queue.write_buffer(
            &page.factor,
            page.dims.factor_row_offset(b.local, i, prec),
            &row.0,
        );
        b.meta.n = i + 1;
        let b = self.beliefs[id.0 as usize].as_ref().expect("checked above");
        self.write_meta(b);
        Ok(())
    }

    fn close_belief(&mut self, id: BeliefId) {
        if let Some(b) = self.beliefs.get_mut(id.0 as usize).and_then(Option::take) {
            self.pages[b.page].taken[b.local as usize] = false;
        }
    }

    fn begin_call(&mut self, id: BeliefId, root: CellId, max_depth: u32) {
        let Some(b) = self.beliefs.get_mut(id.0 as usize).and_then(Option::as_mut) else {
            return;
        };
        self.counts.calls += 1;
        // No table work here: the waves solve the cells their simulations touch
        // (`cells::plan_rounds`). The objective's per-call values come from the same host
        // computation as the CPU's (over the cells within `max_depth` as given).
        let grid = &b.grid;
        b.objective
            .begin_call(&b.gp, grid, root, || reachable_cells(grid, root, max_depth));
        let call = b.objective.call();
        b.meta.objective.incumbent = call.incumbent;
        b.meta.objective.maxima.clone_from(&call.maxima);
        let b = self.beliefs[id.0 as usize].as_ref().expect("checked above");
        self.write_meta(b);
    }

    fn simulate(
        &mut self,
        requests: &[SimRequest],
        out: &mut [Vec<f64>],
    ) -> Result<(), BackendError> {
        assert_eq!(requests.len(), out.len(), "one output per request");
        for (o, steps) in out.iter_mut().zip(self.evaluate(requests)?) {
            o.clear();
            o.extend(steps.iter().map(|s| s.0));
        }
        Ok(())
    }
}

#[cfg(test)]
mod capacity_tests {
    use super::*;

    #[test]
    fn a_belief_too_large_for_any_buffer_is_refused_with_its_size() {
        // steps = 100,000: 100000 · 100001 / 2 = 5,000,050,000 values of 8 bytes.
        let e = belief_fits(100_000, 1 << 31, Precision::F64).unwrap_err();
        assert!(e.contains("40000400000 bytes"), "{e}");
        assert!(e.contains("episode.steps = 100000"), "{e}");
        // The paper's 200 steps fit a 128 MiB binding in either precision.
        belief_fits(200, 1 << 27, Precision::F64).unwrap();
        belief_fits(200, 1 << 27, Precision::F32).unwrap();
    }
}
