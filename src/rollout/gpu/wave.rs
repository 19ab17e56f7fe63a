//! A wave on the device: the requests of every page encoded into one submission (each
//! page's pending table solve, then its rollout dispatches, split at the output binding's
//! limit), submitted, and later waited for and decoded. Submitting and collecting are
//! apart so the caller can plan the next wave while the device runs this one.

use std::time::Instant;

use super::layout::{self, MAX_STEPS, WORKGROUP};
use super::page::PageDims;
use super::pool::Kind;
use super::{entry, GpuBackend};
use crate::env::CellId;
use crate::rollout::{BackendError, SimRequest};

/// A staging buffer and the bytes of it to read back.
pub(super) type Staged = (wgpu::Buffer, u64);

/// A submitted wave: what [`GpuBackend::collect`] needs to wait for and decode it.
pub(super) struct InFlight {
    index: wgpu::SubmissionIndex,
    readbacks: Vec<Staged>,
    /// Buffers the submission reads, alive until it is done.
    keep: Vec<wgpu::Buffer>,
    /// (page, staging buffers of that page), in submission order.
    staged: Vec<(usize, usize)>,
    by_page: Vec<Vec<usize>>,
    /// Steps of each request.
    steps: Vec<usize>,
}

fn device_error(what: &str, e: impl std::fmt::Display) -> BackendError {
    BackendError::Device(format!("{what}: {e}"))
}

impl GpuBackend {
    /// A wave's shape uniform (page capacities and this dispatch's count), from the pool.
    fn wave_uniform(&mut self, d: &PageDims, count: u32) -> wgpu::Buffer {
        let shape = [d.n_cap, d.cell_cap, d.hash_cap, count];
        let b = self
            .pool
            .take(&self.dev.device, Kind::Uniform, 16, u64::MAX);
        self.dev
            .queue
            .write_buffer(&b, 0, bytemuck::cast_slice(&shape));
        b
    }

    /// A storage buffer holding `words`, from the pool.
    fn wave_words(&mut self, words: &[u32]) -> wgpu::Buffer {
        let bytes = (words.len() as u64 * 4).max(16);
        let max = self.max_binding().max(bytes);
        let b = self.pool.take(&self.dev.device, Kind::Storage, bytes, max);
        if !words.is_empty() {
            self.dev
                .queue
                .write_buffer(&b, 0, bytemuck::cast_slice(words));
        }
        b
    }

    /// Waits for the device and reads `buffers` (each fully mapped) back.
    pub(super) fn read_back(
        &mut self,
        buffers: &[Staged],
        index: Option<wgpu::SubmissionIndex>,
    ) -> Result<Vec<Vec<u8>>, BackendError> {
        let t = Instant::now();
        for (staging, size) in buffers {
            staging.map_async(wgpu::MapMode::Read, 0..*size, |_| {});
        }
        self.dev
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .map_err(|e| device_error("waiting for the device", e))?;
        self.timings.dispatch += t.elapsed();
        let t = Instant::now();
        let mut out = Vec::with_capacity(buffers.len());
        for (staging, size) in buffers {
            let view = staging
                .get_mapped_range(0..*size)
                .map_err(|e| device_error("reading results back", e))?;
            out.push(view.to_vec());
            drop(view);
            staging.unmap();
        }
        self.timings.readback += t.elapsed();
        Ok(out)
    }

    /// Solves the tables of every dirty belief of `page` (one dispatch).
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
        let dims = self.pages[page].dims;
        let uniform = self.wave_uniform(&dims, jobs.len() as u32);
        let jobs_buf = self.wave_words(&jobs);
        let p = &self.pages[page];
        let bind = self
            .dev
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("solve"),
                layout: &self.dev.solve.get_bind_group_layout(0),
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
        pass.set_pipeline(&self.dev.solve);
        pass.set_bind_group(0, &bind, &[]);
        // One y row per belief; jobs.len() ≤ page capacity ≤ 256 < the 65,535 limit.
        pass.dispatch_workgroups(p.dims.cell_cap.div_ceil(WORKGROUP), jobs.len() as u32, 1);
        drop(pass);
        vec![uniform, jobs_buf]
    }

    /// Encodes the requests `idx` (all on `page`): the page's pending table solve, then
    /// the rollout dispatches (split at the output binding's limit) and the copies of their
    /// outputs to staging buffers, returned with the buffers the submission must keep.
    fn encode_page(
        &mut self,
        page: usize,
        requests: &[SimRequest],
        idx: &[usize],
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<(Vec<Staged>, Vec<wgpu::Buffer>), BackendError> {
        let prec = self.dev.precision;
        let mut keep = self.solve_dirty(page, encoder);
        // Requests per dispatch: bounded by the output binding and by 65,535 × 65,535
        // workgroups (never reached before the binding limit).
        let out_bytes = MAX_STEPS as u64 * prec.step_out_bytes();
        let chunk = ((self.max_binding() / out_bytes) as usize).clamp(1, 1 << 20);
        let mut readbacks = Vec::new();
        let dims = self.pages[page].dims;
        for part in idx.chunks(chunk) {
            let mut words: Vec<u32> = vec![0; part.len()];
            for (k, &i) in part.iter().enumerate() {
                let r = &requests[i];
                words[k] = words.len() as u32;
                let b = self.belief(r.belief)?;
                words.extend_from_slice(&[b.local, r.path.len() as u32, r.rollout_depth, r.key]);
                words.extend_from_slice(&r.path);
            }
            let uniform = self.wave_uniform(&dims, part.len() as u32);
            let jobs = self.wave_words(&words);
            let size = part.len() as u64 * out_bytes;
            let max = self.max_binding();
            let outs = self.pool.take(&self.dev.device, Kind::Storage, size, max);
            let staging = self
                .pool
                .take(&self.dev.device, Kind::Staging, size, u64::MAX);
            let p = &self.pages[page];
            let bind = self
                .dev
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("rollout"),
                    layout: &self.dev.rollout.get_bind_group_layout(0),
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
            let gx = groups.min(self.dev.limits.max_compute_workgroups_per_dimension.max(1));
            let gy = groups.div_ceil(gx);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rollout"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.dev.rollout);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
            drop(pass);
            self.dispatches += 1;
            encoder.copy_buffer_to_buffer(&outs, 0, &staging, 0, size);
            readbacks.push((staging, size));
            keep.extend([uniform, jobs, outs]);
        }
        Ok((readbacks, keep))
    }

    /// Evaluates requests and returns, per request, (reward, cell) of every step.
    pub(super) fn evaluate(
        &mut self,
        requests: &[SimRequest],
    ) -> Result<Vec<Vec<(f64, CellId)>>, BackendError> {
        let pending = self.submit(requests)?;
        self.collect(pending)
    }

    /// Encodes every page's work for `requests` into one submission and submits it.
    pub(super) fn submit(&mut self, requests: &[SimRequest]) -> Result<InFlight, BackendError> {
        self.timings.waves += 1;
        let mut by_page: Vec<Vec<usize>> = vec![Vec::new(); self.pages.len()];
        for (i, r) in requests.iter().enumerate() {
            if r.num_steps() > self.max_depth as usize {
                return Err(BackendError::Capacity(format!(
                    "a simulation of {} steps; the GPU backend was sized for {}",
                    r.num_steps(),
                    self.max_depth
                )));
            }
            by_page[self.belief(r.belief)?.page].push(i);
        }
        let t = Instant::now();
        let mut encoder = self.dev.device.create_command_encoder(&Default::default());
        let mut staged = Vec::new();
        let mut keep = Vec::new();
        let mut readbacks = Vec::new();
        for (page, idx) in by_page.iter().enumerate() {
            if idx.is_empty() {
                continue;
            }
            let (r, k) = self.encode_page(page, requests, idx, &mut encoder)?;
            staged.push((page, r.len()));
            keep.extend(k);
            readbacks.extend(r);
        }
        let index = self.dev.queue.submit([encoder.finish()]);
        self.timings.upload += t.elapsed();
        Ok(InFlight {
            index,
            readbacks,
            keep,
            staged,
            by_page,
            steps: requests.iter().map(SimRequest::num_steps).collect(),
        })
    }

    /// Waits for one submission (not for later ones) and decodes its outputs.
    pub(super) fn collect(&mut self, f: InFlight) -> Result<Vec<Vec<(f64, CellId)>>, BackendError> {
        let bytes = self.read_back(&f.readbacks, Some(f.index))?;
        // The submission is done: its buffers go back to the pool for the next waves.
        self.pool.give(f.keep);
        self.pool.give(f.readbacks.into_iter().map(|(b, _)| b));
        let t = Instant::now();
        let prec = self.dev.precision;
        let mut out = vec![Vec::new(); f.steps.len()];
        let mut chunks = bytes.iter();
        for (page, parts) in f.staged {
            let mut steps = Vec::with_capacity(f.by_page[page].len() * MAX_STEPS as usize);
            for b in chunks.by_ref().take(parts) {
                steps.extend(layout::decode_step_outs(prec, b));
            }
            for (k, &i) in f.by_page[page].iter().enumerate() {
                let n = f.steps[i];
                let row = &steps[k * MAX_STEPS as usize..k * MAX_STEPS as usize + n];
                if let Some(s) = row.iter().find(|s| !s.0.is_finite()) {
                    return Err(BackendError::Device(format!(
                        "GPU rollout of request {i} visited cell {} outside the precomputed reach of its root (begin_call's max_depth was too small)",
                        s.1
                    )));
                }
                out[i] = row.to_vec();
            }
        }
        self.timings.readback += t.elapsed();
        Ok(out)
    }
}
