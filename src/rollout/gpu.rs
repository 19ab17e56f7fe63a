//! The WGSL rollout backend (wgpu, Vulkan; f32 on the device).
//!
//! The host side in order: pick an adapter, compile `shaders/rollout.wgsl`, keep each
//! belief's GP data resident in device buffers (updated incrementally, one factor row per
//! real sample), precompute every cell within reach of a planning call's root
//! (`solve_cells`), and evaluate batches of simulation requests in one dispatch per page
//! (`rollout`). A *page* is a group of beliefs whose buffers fit the adapter's per-binding
//! limit; batches that exceed the dispatch or binding limits are split, never refused.
//!
//! Numbers: the factor L and β are computed in f64 on the host (the same [`Gp`] as the CPU
//! backend) and stored in f32; v, μ, the variances and the path factor are computed in
//! f32 with variances clamped at 0. How closely that matches the f64 CPU backend depends
//! on the conditioning of K; see the parity tests and the README.

use std::collections::HashSet;

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::{BackendError, BeliefId, RewardKind, RewardSpec, RolloutBackend, SimRequest};
use crate::env::{CellId, Grid};
use crate::gp::{Gp, Hyperparams};

/// Steps per simulation the shader supports (`MAX_STEPS` in the shader).
pub const MAX_STEPS: u32 = 32;
/// Actions per environment the shader supports.
pub const MAX_ACTIONS: usize = 8;
const EMPTY: u32 = u32::MAX;
const WORKGROUP: u32 = 64;

/// Per-belief constants; mirrors `BeliefMeta` in the shader.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct BeliefMeta {
    dims: [u32; 4],
    origin: [f32; 4],
    step: [f32; 4],
    neg_half_inv_l2: [f32; 4],
    mean: f32,
    outputscale: f32,
    noise: f32,
    c: f32,
    n: u32,
    reward_kind: u32,
    hash_mask: u32,
    num_cells: u32,
    actions: [[i32; 4]; MAX_ACTIONS],
}

/// Capacities of a page and the size of one dispatch; mirrors `PageShape`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct PageShape {
    n_cap: u32,
    cell_cap: u32,
    hash_cap: u32,
    count: u32,
}

/// The real-data posterior at a table cell; mirrors `CellEntry`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct CellEntry {
    mean: f32,
    variance: f32,
    cell: u32,
    pad: u32,
}

/// One simulated step's output; mirrors `StepOut`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct StepOut {
    reward: f32,
    cell: u32,
}

/// A group of beliefs sharing one set of buffers.
struct Page {
    n_cap: u32,
    cell_cap: u32,
    hash_cap: u32,
    slots: Vec<bool>,
    meta: wgpu::Buffer,
    samples: wgpu::Buffer,
    factor: wgpu::Buffer,
    table_v: wgpu::Buffer,
    table_c: wgpu::Buffer,
    hash: wgpu::Buffer,
}

/// Host-side state of one belief.
struct GpuBelief {
    page: usize,
    local: u32,
    grid: Grid,
    gp: Gp,
    meta: BeliefMeta,
    /// The table was refilled for a new call and must be solved before simulating.
    dirty: bool,
}

/// How to choose an adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Only a hardware (discrete, integrated or virtual) GPU.
    HardwareOnly,
    /// Any adapter, software ones (Mesa lavapipe) included; hardware preferred.
    Any,
}

/// Errors of creating the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no {wanted}GPU adapter found (tried wgpu's Vulkan backend; adapters seen: {seen}); install a Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers libvulkan1` for the software adapter")]
    NoAdapter { wanted: &'static str, seen: String },
    #[error("cannot open a device on adapter {adapter}: {message}")]
    Device { adapter: String, message: String },
}

/// The GPU backend.
pub struct GpuBackend {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    solve: wgpu::ComputePipeline,
    rollout: wgpu::ComputePipeline,
    limits: wgpu::Limits,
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
}

fn is_hardware(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// The cells within `depth` moves of `root`, root first, in breadth-first order.
pub fn reachable_cells(grid: &Grid, root: CellId, depth: u32) -> Vec<CellId> {
    let mut seen = HashSet::from([root]);
    let mut order = vec![root];
    let mut frontier = vec![root];
    for _ in 0..depth {
        let mut next = Vec::new();
        for &c in &frontier {
            for a in 0..grid.num_actions() {
                let n = grid.transition(c, a);
                if seen.insert(n) {
                    order.push(n);
                    next.push(n);
                }
            }
        }
        frontier = next;
    }
    order
}

/// The shader's hash of a cell id (the same PCG hash as the rollout keys).
fn hash_slot(cell: CellId, mask: u32) -> u32 {
    super::rng::pcg_hash(cell) & mask
}

impl GpuBackend {
    /// Opens an adapter and compiles the shader. Beliefs hold up to `max_samples` real
    /// samples; simulations span at most `max_depth` steps (≤ [`MAX_STEPS`]).
    pub fn new(choice: AdapterChoice, max_samples: u32, max_depth: u32) -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let seen = if adapters.is_empty() {
            "none".to_string()
        } else {
            adapters
                .iter()
                .map(|a| {
                    let i = a.get_info();
                    format!("{} ({:?})", i.name, i.device_type)
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            _ => 3,
        };
        let adapter = adapters
            .into_iter()
            .filter(|a| choice == AdapterChoice::Any || is_hardware(a.get_info().device_type))
            .min_by_key(rank)
            .ok_or(GpuError::NoAdapter {
                wanted: match choice {
                    AdapterChoice::HardwareOnly => "hardware ",
                    AdapterChoice::Any => "",
                },
                seen,
            })?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gpomcp"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: info.name.clone(),
            message: e.to_string(),
        })?;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rollout.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/rollout.wgsl").into()),
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let solve = pipeline("solve_cells");
        let rollout = pipeline("rollout");
        Ok(Self {
            device,
            queue,
            info,
            solve,
            rollout,
            limits,
            pages: Vec::new(),
            beliefs: Vec::new(),
            max_samples,
            max_depth: max_depth.min(MAX_STEPS),
            binding_limit: None,
            dispatches: 0,
        })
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
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.device_type, self.info.backend
        )
    }

    /// Pages of beliefs allocated so far.
    pub fn num_pages(&self) -> usize {
        self.pages.len()
    }

    /// Rollout dispatches issued so far.
    pub fn rollout_dispatches(&self) -> u64 {
        self.dispatches
    }

    /// Whether the adapter is a hardware GPU.
    pub fn is_hardware(&self) -> bool {
        is_hardware(self.info.device_type)
    }

    /// The largest buffer one binding may hold.
    fn max_binding(&self) -> u64 {
        let adapter = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        self.binding_limit.map_or(adapter, |l| l.min(adapter))
    }

    fn storage(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(16),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST
                | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    }

    /// A page for beliefs of table size `cell_cap`, holding as many as the limits allow.
    fn new_page(&self, cell_cap: u32) -> Page {
        let n_cap = self.max_samples;
        let hash_cap = (2 * cell_cap).next_power_of_two();
        let per_belief_v = cell_cap as u64 * n_cap as u64 * 4;
        let max_binding = self.max_binding();
        let cap = (max_binding / per_belief_v.max(1)).clamp(1, 256) as u32;
        let tri = n_cap as u64 * (n_cap as u64 + 1) / 2;
        Page {
            n_cap,
            cell_cap,
            hash_cap,
            slots: vec![false; cap as usize],
            meta: self.storage(
                "meta",
                cap as u64 * std::mem::size_of::<BeliefMeta>() as u64,
            ),
            samples: self.storage("samples", cap as u64 * n_cap as u64 * 16),
            factor: self.storage("factor", cap as u64 * tri * 4),
            table_v: self.storage("table_v", cap as u64 * per_belief_v),
            table_c: self.storage("table_c", cap as u64 * cell_cap as u64 * 16),
            hash: self.storage("hash", cap as u64 * hash_cap as u64 * 8),
        }
    }

    fn belief(&self, id: u32) -> &GpuBelief {
        self.beliefs[id as usize]
            .as_ref()
            .expect("requests name open beliefs")
    }

    fn write_meta(&self, b: &GpuBelief) {
        let page = &self.pages[b.page];
        let off = b.local as u64 * std::mem::size_of::<BeliefMeta>() as u64;
        self.queue
            .write_buffer(&page.meta, off, bytemuck::bytes_of(&b.meta));
    }

    /// Solves the tables of every dirty belief of `page` in one dispatch.
    fn solve_dirty(
        &mut self,
        page: usize,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Vec<wgpu::Buffer> {
        let jobs: Vec<u32> = self
            .beliefs
            .iter_mut()
            .flatten()
            .filter(|b| b.page == page && b.dirty)
            .map(|b| {
                b.dirty = false;
                b.local
            })
            .collect();
        if jobs.is_empty() {
            return Vec::new();
        }
        let p = &self.pages[page];
        let shape = PageShape {
            n_cap: p.n_cap,
            cell_cap: p.cell_cap,
            hash_cap: p.hash_cap,
            count: jobs.len() as u32,
        };
        let (uniform, jobs_buf) = (self.uniform(&shape), self.init("solve jobs", &jobs));
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("solve"),
            layout: &self.solve.get_bind_group_layout(0),
            entries: &[
                entry(0, &uniform),
                entry(1, &p.meta),
                entry(2, &p.table_v),
                entry(3, &p.table_c),
                entry(4, &p.samples),
                entry(5, &p.factor),
                entry(6, &jobs_buf),
            ],
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("solve_cells"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.solve);
        pass.set_bind_group(0, &bind, &[]);
        // One y row per belief; jobs.len() ≤ page capacity ≤ 256 < the 65,535 limit.
        pass.dispatch_workgroups(p.cell_cap.div_ceil(WORKGROUP), jobs.len() as u32, 1);
        drop(pass);
        vec![uniform, jobs_buf]
    }

    fn uniform(&self, shape: &PageShape) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shape"),
                contents: bytemuck::bytes_of(shape),
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    fn init<T: Pod>(&self, label: &str, data: &[T]) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let pad = [0u8; 16];
        let contents = if bytes.is_empty() { &pad[..] } else { bytes };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
    }

    /// Runs the requests `idx` (all on `page`) and returns their step outputs.
    fn run_page(&mut self, page: usize, requests: &[SimRequest], idx: &[usize]) -> Vec<StepOut> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let mut keep = self.solve_dirty(page, &mut encoder);
        // Requests per dispatch: bounded by the output binding and by 65,535 × 65,535
        // workgroups (never reached before the binding limit).
        let out_bytes = (MAX_STEPS as u64) * std::mem::size_of::<StepOut>() as u64;
        let max_binding = self.max_binding();
        let chunk = ((max_binding / out_bytes) as usize).clamp(1, 1 << 20);
        let mut readbacks = Vec::new();
        let p = &self.pages[page];
        for part in idx.chunks(chunk) {
            let mut words: Vec<u32> = vec![0; part.len()];
            for (k, &i) in part.iter().enumerate() {
                let r = &requests[i];
                words[k] = words.len() as u32;
                let b = self.belief(r.belief);
                words.extend_from_slice(&[b.local, r.path.len() as u32, r.rollout_depth, r.key]);
                words.extend_from_slice(&r.path);
            }
            let shape = PageShape {
                n_cap: p.n_cap,
                cell_cap: p.cell_cap,
                hash_cap: p.hash_cap,
                count: part.len() as u32,
            };
            let uniform = self.uniform(&shape);
            let jobs = self.init("requests", &words);
            let size = part.len() as u64 * out_bytes;
            let outs = self.storage("outs", size);
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("staging"),
                size: size.max(16),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("rollout"),
                layout: &self.rollout.get_bind_group_layout(0),
                entries: &[
                    entry(0, &uniform),
                    entry(1, &p.meta),
                    entry(2, &p.table_v),
                    entry(3, &p.table_c),
                    entry(6, &jobs),
                    entry(7, &p.hash),
                    entry(8, &outs),
                ],
            });
            let groups = (part.len() as u32).div_ceil(WORKGROUP);
            let gx = groups.min(self.limits.max_compute_workgroups_per_dimension.max(1));
            let gy = groups.div_ceil(gx);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rollout"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.rollout);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
            drop(pass);
            self.dispatches += 1;
            encoder.copy_buffer_to_buffer(&outs, 0, &staging, 0, size);
            readbacks.push((staging, size));
            keep.extend([uniform, jobs, outs]);
        }
        self.queue.submit([encoder.finish()]);
        let mut result = Vec::with_capacity(idx.len() * MAX_STEPS as usize);
        for (staging, size) in &readbacks {
            staging.map_async(wgpu::MapMode::Read, 0..*size, |r| {
                r.expect("mapping a staging buffer for reading succeeds");
            });
        }
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("the device finishes its work");
        for (staging, size) in &readbacks {
            let view = staging
                .get_mapped_range(0..*size)
                .expect("the staging buffer is mapped");
            result.extend_from_slice(bytemuck::cast_slice::<u8, StepOut>(&view));
            drop(view);
            staging.unmap();
        }
        drop(keep);
        result
    }

    /// Evaluates requests and returns, per request, (reward, cell) of every step.
    fn evaluate(&mut self, requests: &[SimRequest]) -> Vec<Vec<(f64, CellId)>> {
        let mut by_page: Vec<Vec<usize>> = vec![Vec::new(); self.pages.len()];
        for (i, r) in requests.iter().enumerate() {
            by_page[self.belief(r.belief).page].push(i);
        }
        let mut out = vec![Vec::new(); requests.len()];
        for (page, idx) in by_page.iter().enumerate() {
            if idx.is_empty() {
                continue;
            }
            let steps = self.run_page(page, requests, idx);
            for (k, &i) in idx.iter().enumerate() {
                let n = requests[i].num_steps();
                let row = &steps[k * MAX_STEPS as usize..k * MAX_STEPS as usize + n];
                for s in row {
                    assert!(
                        s.reward.is_finite(),
                        "GPU rollout visited cell {} outside the precomputed reach of its root (request {i}): begin_call's max_depth was too small",
                        s.cell
                    );
                }
                out[i] = row.iter().map(|s| (s.reward as f64, s.cell)).collect();
            }
        }
        out
    }
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

impl RolloutBackend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {}", self.adapter_name())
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
        // The largest reach of any root: from the grid's centre.
        let centre = grid.cell(grid.dims.map(|d| d / 2));
        let cell_cap = reachable_cells(grid, centre, self.max_depth).len() as u32;
        let page = match self
            .pages
            .iter()
            .position(|p| p.cell_cap >= cell_cap && p.slots.iter().any(|s| !s))
        {
            Some(p) => p,
            None => {
                let p = self.new_page(cell_cap);
                self.pages.push(p);
                self.pages.len() - 1
            }
        };
        let local = self.pages[page]
            .slots
            .iter()
            .position(|s| !s)
            .expect("the page has a free slot");
        self.pages[page].slots[local] = true;
        let mut actions = [[0i32; 4]; MAX_ACTIONS];
        for (a, off) in grid.actions.iter().enumerate() {
            actions[a] = [off[0], off[1], off[2], 0];
        }
        let f4 = |v: [f64; 3]| [v[0] as f32, v[1] as f32, v[2] as f32, 0.0];
        let meta = BeliefMeta {
            dims: [
                grid.dims[0],
                grid.dims[1],
                grid.dims[2],
                grid.num_actions() as u32,
            ],
            origin: f4(grid.origin),
            step: f4(grid.step),
            neg_half_inv_l2: f4(hyp.lengthscales.map(|l| -0.5 / (l * l))),
            mean: hyp.mean as f32,
            outputscale: hyp.outputscale as f32,
            noise: hyp.noise as f32,
            c: reward.c as f32,
            n: 0,
            reward_kind: match reward.kind {
                RewardKind::MeanPlusCStd => 0,
                RewardKind::MeanPlusCVar => 1,
            },
            hash_mask: self.pages[page].hash_cap - 1,
            num_cells: 0,
            actions,
        };
        let belief = GpuBelief {
            page,
            local: local as u32,
            grid: grid.clone(),
            gp,
            meta,
            dirty: false,
        };
        self.write_meta(&belief);
        let id = super::insert_slot(&mut self.beliefs, belief);
        Ok(BeliefId(id as u32))
    }

    fn observe(&mut self, id: BeliefId, cell: CellId, value: f64) -> Result<(), BackendError> {
        let b = self.beliefs[id.0 as usize]
            .as_mut()
            .ok_or(BackendError::UnknownBelief(id.0))?;
        let i = b.gp.len() as u32;
        let page = &self.pages[b.page];
        if i >= page.n_cap {
            return Err(BackendError::Capacity(format!(
                "the GPU backend was sized for {} samples per belief",
                page.n_cap
            )));
        }
        let p = b.grid.point(cell);
        b.gp.push(p, value)?;
        // Incremental upload: the new sample (with its β entry) and the new factor row.
        let beta = b.gp.beta()[i as usize];
        let sample = [p[0] as f32, p[1] as f32, p[2] as f32, beta as f32];
        let soff = (b.local as u64 * page.n_cap as u64 + i as u64) * 16;
        self.queue
            .write_buffer(&page.samples, soff, bytemuck::bytes_of(&sample));
        let row: Vec<f32> =
            b.gp.factor_row(i as usize)
                .iter()
                .map(|&v| v as f32)
                .collect();
        let tri = page.n_cap as u64 * (page.n_cap as u64 + 1) / 2;
        let loff = (b.local as u64 * tri + i as u64 * (i as u64 + 1) / 2) * 4;
        self.queue
            .write_buffer(&page.factor, loff, bytemuck::cast_slice(&row));
        b.meta.n = i + 1;
        let b = self.beliefs[id.0 as usize].as_ref().expect("checked above");
        self.write_meta(b);
        Ok(())
    }

    fn close_belief(&mut self, id: BeliefId) {
        if let Some(b) = self.beliefs.get_mut(id.0 as usize).and_then(Option::take) {
            self.pages[b.page].slots[b.local as usize] = false;
        }
    }

    fn begin_call(&mut self, id: BeliefId, root: CellId, max_depth: u32) {
        let Some(b) = self.beliefs.get(id.0 as usize).and_then(Option::as_ref) else {
            return;
        };
        let page = &self.pages[b.page];
        let cells = reachable_cells(&b.grid, root, max_depth.min(self.max_depth));
        let cells = &cells[..cells.len().min(page.cell_cap as usize)];
        let mask = page.hash_cap - 1;
        let mut hash = vec![[EMPTY, EMPTY]; page.hash_cap as usize];
        for (slot, &c) in cells.iter().enumerate() {
            let mut h = hash_slot(c, mask);
            while hash[h as usize][0] != EMPTY {
                h = (h + 1) & mask;
            }
            hash[h as usize] = [c, slot as u32];
        }
        let entries: Vec<CellEntry> = cells
            .iter()
            .map(|&cell| CellEntry {
                mean: 0.0,
                variance: 0.0,
                cell,
                pad: 0,
            })
            .collect();
        self.queue.write_buffer(
            &page.hash,
            b.local as u64 * page.hash_cap as u64 * 8,
            bytemuck::cast_slice(&hash),
        );
        self.queue.write_buffer(
            &page.table_c,
            b.local as u64 * page.cell_cap as u64 * 16,
            bytemuck::cast_slice(&entries),
        );
        let num_cells = cells.len() as u32;
        let b = self.beliefs[id.0 as usize].as_mut().expect("checked above");
        b.meta.num_cells = num_cells;
        b.dirty = true;
        let b = self.beliefs[id.0 as usize].as_ref().expect("checked above");
        self.write_meta(b);
    }

    fn simulate(&mut self, requests: &[SimRequest], out: &mut [Vec<f64>]) {
        assert_eq!(requests.len(), out.len(), "one output per request");
        for (o, steps) in out.iter_mut().zip(self.evaluate(requests)) {
            o.clear();
            o.extend(steps.iter().map(|s| s.0));
        }
    }

    /// The cells as the shader walked them (one dispatch).
    fn walk(&mut self, request: &SimRequest) -> Vec<CellId> {
        self.evaluate(std::slice::from_ref(request))
            .pop()
            .expect("one request in, one out")
            .iter()
            .map(|s| s.1)
            .collect()
    }
}
