//! A wave on the device: the requests of every page encoded into one submission (each
//! page's table solves for the cells the wave touches, then its rollout dispatches, split
//! at the output binding's limit; more submissions only when the wave's cells overflow a
//! belief's table), submitted, and later waited for and decoded. Submitting and collecting are
//! apart so the caller can plan the next wave while the device runs this one.

use std::time::Instant;

use super::cells::{self, PlanError, Round};
use super::layout::{self, MAX_STEPS, WORKGROUP};
use super::page::PageDims;
use super::pool::Kind;
use super::{entry, table, BeliefTables, GpuBackend};
use crate::env::CellId;
use crate::rollout::{BackendError, SimRequest};

/// A staging buffer and the bytes of it to read back.
pub(super) type Staged = (wgpu::Buffer, u64);

/// A submitted wave: what [`GpuBackend::collect`] needs to wait for and decode it.
pub(super) struct InFlight {
    /// The last round's submission (`None` for an empty wave): submissions complete in
    /// order, so waiting for it waits for the earlier rounds too.
    index: Option<wgpu::SubmissionIndex>,
    readbacks: Vec<Staged>,
    /// Buffers the submission reads, alive until it is done.
    keep: Vec<wgpu::Buffer>,
    /// (the requests of one page in one round, their staging buffers), in submission
    /// order.
    staged: Vec<(Vec<usize>, usize)>,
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

    /// Encodes the solves `jobs` of `page` (words [belief, slot, from, cell] each: v's
    /// entries from..n, then μ and σ²) as one dispatch.
    fn solve_jobs(
        &mut self,
        page: usize,
        jobs: &[u32],
        encoder: &mut wgpu::CommandEncoder,
    ) -> Vec<wgpu::Buffer> {
        let count = jobs.len() as u32 / 4;
        if count == 0 {
            return Vec::new();
        }
        let dims = self.pages[page].dims;
        let uniform = self.wave_uniform(&dims, count);
        let jobs_buf = self.wave_words(jobs);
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
        let (gx, gy) = self.groups(count);
        pass.dispatch_workgroups(gx, gy, 1);
        drop(pass);
        vec![uniform, jobs_buf]
    }

    /// Workgroups for `count` threads, folded into y past the per-dimension limit.
    fn groups(&self, count: u32) -> (u32, u32) {
        let groups = count.div_ceil(WORKGROUP);
        let gx = groups.min(self.dev.limits.max_compute_workgroups_per_dimension.max(1));
        (gx, groups.div_ceil(gx))
    }

    /// Encodes the requests `idx` (all on `page`): the rollout dispatches (split at the
    /// output binding's limit) and the copies of their outputs to staging buffers,
    /// returned with the buffers the submission must keep.
    fn encode_page(
        &mut self,
        page: usize,
        requests: &[SimRequest],
        idx: &[usize],
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<(Vec<Staged>, Vec<wgpu::Buffer>), BackendError> {
        let prec = self.dev.precision;
        let mut keep = Vec::new();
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
                let n = b.gp.len() as u32;
                self.counts.add_simulation(n, r.num_steps());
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
            let (gx, gy) = self.groups(part.len() as u32);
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

    /// Plans `requests` into rounds ([`cells::plan_rounds`]: a wave is one unless its
    /// cells overflow a belief's table) and submits each: its beliefs' hashes written,
    /// then per page the solves its cells need and its rollouts. Submissions run in
    /// order, so a round's solves never overwrite a slot an earlier round still reads.
    pub(super) fn submit(&mut self, requests: &[SimRequest]) -> Result<InFlight, BackendError> {
        self.timings.waves += 1;
        for r in requests {
            if r.num_steps() > self.max_depth as usize {
                return Err(BackendError::Capacity(format!(
                    "a simulation of {} steps; the GPU backend was sized for {}",
                    r.num_steps(),
                    self.max_depth
                )));
            }
        }
        let t = Instant::now();
        let rounds = cells::plan_rounds(
            &mut BeliefTables(&mut self.beliefs),
            requests,
            MAX_STEPS as usize,
            &mut self.stamp,
        )
        .map_err(|e| match e {
            PlanError::UnknownBelief(b) => BackendError::UnknownBelief(b),
            PlanError::TooFewSlots { cells, walls, cap } => BackendError::Capacity(format!(
                "a simulation touches {cells} cells and {walls} walls; the belief's table holds {cap} (gpu.table_cells)"
            )),
        })?;
        let mut staged = Vec::new();
        let mut keep = Vec::new();
        let mut readbacks = Vec::new();
        let mut index = None;
        for round in &rounds {
            index =
                Some(self.submit_round(requests, round, &mut staged, &mut keep, &mut readbacks)?);
        }
        self.timings.upload += t.elapsed();
        Ok(InFlight {
            index,
            readbacks,
            keep,
            staged,
            steps: requests.iter().map(SimRequest::num_steps).collect(),
        })
    }

    /// Writes one round's hashes and encodes and submits its solves and rollouts.
    fn submit_round(
        &mut self,
        requests: &[SimRequest],
        round: &Round,
        staged: &mut Vec<(Vec<usize>, usize)>,
        keep: &mut Vec<wgpu::Buffer>,
        readbacks: &mut Vec<Staged>,
    ) -> Result<wgpu::SubmissionIndex, BackendError> {
        self.counts.rounds += 1;
        let mut jobs: Vec<Vec<u32>> = vec![Vec::new(); self.pages.len()];
        for part in &round.beliefs {
            let b = self.belief(part.belief)?;
            let (page, local, n) = (b.page, b.local, b.gp.len() as u32);
            let dims = self.pages[page].dims;
            // Sized to the round (what is uploaded per round), behind its mask.
            let entries = part.entries.len() + part.walls.len();
            let slots = (2 * entries as u32)
                .next_power_of_two()
                .clamp(2, dims.hash_cap - 1);
            let mut hash = vec![[slots - 1, 0]];
            hash.extend(table::hash_entries(&part.entries, &part.walls, slots));
            self.dev.queue.write_buffer(
                &self.pages[page].hash,
                dims.hash_offset(local),
                bytemuck::cast_slice(&hash),
            );
            for j in &part.jobs {
                jobs[page].extend_from_slice(&[local, j.slot, j.from, j.cell]);
                self.counts.add_job(j.from, n);
            }
        }
        let mut by_page: Vec<Vec<usize>> = vec![Vec::new(); self.pages.len()];
        for &i in &round.requests {
            by_page[self.belief(requests[i].belief)?.page].push(i);
        }
        let mut encoder = self.dev.device.create_command_encoder(&Default::default());
        for (page, idx) in by_page.into_iter().enumerate() {
            keep.extend(self.solve_jobs(page, &jobs[page], &mut encoder));
            if idx.is_empty() {
                continue;
            }
            let (r, k) = self.encode_page(page, requests, &idx, &mut encoder)?;
            staged.push((idx, r.len()));
            keep.extend(k);
            readbacks.extend(r);
        }
        Ok(self.dev.queue.submit([encoder.finish()]))
    }

    /// Waits for one submission (not for later ones) and decodes its outputs.
    pub(super) fn collect(&mut self, f: InFlight) -> Result<Vec<Vec<(f64, CellId)>>, BackendError> {
        let bytes = self.read_back(&f.readbacks, f.index)?;
        // The submission is done: its buffers go back to the pool for the next waves.
        self.pool.give(f.keep);
        self.pool.give(f.readbacks.into_iter().map(|(b, _)| b));
        let t = Instant::now();
        let prec = self.dev.precision;
        let mut out = vec![Vec::new(); f.steps.len()];
        let mut chunks = bytes.iter();
        for (idx, parts) in f.staged {
            let mut steps = Vec::with_capacity(idx.len() * MAX_STEPS as usize);
            for b in chunks.by_ref().take(parts) {
                steps.extend(layout::decode_step_outs(prec, b));
            }
            for (k, &i) in idx.iter().enumerate() {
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
