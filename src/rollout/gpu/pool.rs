//! The wave buffers (a dispatch's shape uniform, its request words, its outputs and their
//! staging copy), kept between waves and handed out again instead of allocated per wave:
//! creating device buffers is a driver call per buffer, and a planning call submits many
//! waves of the same sizes.
//!
//! A buffer is taken for one submission and given back when that submission has been
//! waited for ([`super::GpuBackend::collect`]), so a buffer in the pool is never in use
//! by the device; writing it with `queue.write_buffer` before the next submission is
//! therefore safe. Sizes are rounded up to a power of two (within the binding limit), so
//! waves of varying size soon find a free buffer large enough. A shader reads only the
//! part its uniform's count covers, so a larger buffer than asked for changes nothing.

/// What a wave buffer is for (its usage flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    /// The per-dispatch shape (`var<uniform>`).
    Uniform,
    /// Request words and step outputs (`var<storage>`).
    Storage,
    /// The host-readable copy of the outputs.
    Staging,
}

impl Kind {
    fn usage(self) -> wgpu::BufferUsages {
        use wgpu::BufferUsages as U;
        match self {
            Kind::Uniform => U::UNIFORM | U::COPY_DST,
            Kind::Storage => U::STORAGE | U::COPY_DST | U::COPY_SRC,
            Kind::Staging => U::MAP_READ | U::COPY_DST,
        }
    }
}

/// Free wave buffers, and how many were ever created.
#[derive(Debug, Default)]
pub(super) struct BufferPool {
    free: Vec<wgpu::Buffer>,
    created: u64,
}

impl BufferPool {
    /// A buffer of `kind` of at least `bytes` bytes (16 at least, 4-byte aligned, as wgpu
    /// wants): the smallest free one that fits, else a new one of the next power of two
    /// (at most `max_bytes`, the binding limit, when that is smaller).
    pub fn take(
        &mut self,
        device: &wgpu::Device,
        kind: Kind,
        bytes: u64,
        max_bytes: u64,
    ) -> wgpu::Buffer {
        let need = bytes.max(16).next_multiple_of(4);
        let usage = kind.usage();
        let best = self
            .free
            .iter()
            .enumerate()
            .filter(|(_, b)| b.usage() == usage && b.size() >= need)
            .min_by_key(|(_, b)| b.size())
            .map(|(i, _)| i);
        if let Some(i) = best {
            return self.free.swap_remove(i);
        }
        self.created += 1;
        let size = need.next_power_of_two().min(max_bytes / 4 * 4).max(need);
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(match kind {
                Kind::Uniform => "wave shape",
                Kind::Storage => "wave storage",
                Kind::Staging => "wave staging",
            }),
            size,
            usage,
            mapped_at_creation: false,
        })
    }

    /// Returns buffers whose submission is done.
    pub fn give(&mut self, buffers: impl IntoIterator<Item = wgpu::Buffer>) {
        self.free.extend(buffers);
    }

    /// Wave buffers created so far (the rest were reused).
    pub fn created(&self) -> u64 {
        self.created
    }
}
