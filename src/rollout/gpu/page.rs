//! Belief pages: groups of beliefs sharing one set of device buffers, sized to fit the
//! adapter's per-binding limit. All offset arithmetic into the flat per-page arrays lives
//! here (the shader indexes them the same way through `PageShape`).

use super::layout::Precision;

/// The capacities of a page, in elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PageDims {
    /// Real samples per belief.
    pub n_cap: u32,
    /// Table cells per belief.
    pub cell_cap: u32,
    /// Hash entries per belief: a header (the round's mask) and up to a power of two
    /// of slots, at least twice the most entries a round puts in it (its cells and
    /// walls, see [`super::cells::plan_rounds`]).
    pub hash_cap: u32,
    /// Beliefs per page.
    pub beliefs: u32,
}

impl PageDims {
    /// The most beliefs of table size `cell_cap` and `n_cap` samples whose buffers fit
    /// `max_binding` bytes each (at least one, at most 256), or `None` when not even one
    /// belief's cell table fits (the caller reports it).
    pub fn fit(n_cap: u32, cell_cap: u32, max_binding: u64, p: Precision) -> Option<Self> {
        let hash_cap = (2 * (cell_cap.max(1) + super::cells::WALL_ROOM)).next_power_of_two() + 1;
        let probe = Self {
            n_cap,
            cell_cap,
            hash_cap,
            beliefs: 1,
        };
        let per_belief = probe.largest_per_belief(p);
        if per_belief > max_binding {
            return None;
        }
        let beliefs = (max_binding / per_belief.max(1)).clamp(1, 256) as u32;
        Some(Self { beliefs, ..probe })
    }

    /// Packed lower triangle of one belief's factor, in reals.
    pub fn tri(&self) -> u64 {
        self.n_cap as u64 * (self.n_cap as u64 + 1) / 2
    }

    /// The largest of one belief's per-binding byte counts.
    fn largest_per_belief(&self, p: Precision) -> u64 {
        [
            self.cell_cap as u64 * self.n_cap as u64 * p.bytes(),
            self.tri() * p.bytes(),
            self.cell_cap as u64 * p.cell_entry_bytes(),
            self.hash_cap as u64 * 8,
            self.n_cap as u64 * p.sample_bytes(),
        ]
        .into_iter()
        .max()
        .expect("non-empty")
    }

    /// Byte offset of belief `local`'s sample `i`.
    pub fn sample_offset(&self, local: u32, i: u32, p: Precision) -> u64 {
        (local as u64 * self.n_cap as u64 + i as u64) * p.sample_bytes()
    }

    /// Byte offset of row `i` of belief `local`'s packed factor.
    pub fn factor_row_offset(&self, local: u32, i: u32, p: Precision) -> u64 {
        (local as u64 * self.tri() + i as u64 * (i as u64 + 1) / 2) * p.bytes()
    }

    /// Byte offset of belief `local`'s cell table.
    pub fn table_offset(&self, local: u32, p: Precision) -> u64 {
        local as u64 * self.cell_cap as u64 * p.cell_entry_bytes()
    }

    /// Byte offset of belief `local`'s hash.
    pub fn hash_offset(&self, local: u32) -> u64 {
        local as u64 * self.hash_cap as u64 * 8
    }

    /// Byte offset of belief `local`'s meta.
    pub fn meta_offset(&self, local: u32, p: Precision) -> u64 {
        local as u64 * p.meta_bytes()
    }
}

/// A page's buffers and which of its belief slots are taken.
pub struct Page {
    pub dims: PageDims,
    pub taken: Vec<bool>,
    pub meta: wgpu::Buffer,
    pub samples: wgpu::Buffer,
    pub factor: wgpu::Buffer,
    pub table_v: wgpu::Buffer,
    pub table_c: wgpu::Buffer,
    pub hash: wgpu::Buffer,
}

impl Page {
    pub fn new(device: &wgpu::Device, dims: PageDims, p: Precision) -> Self {
        let b = dims.beliefs as u64;
        let storage = |label: &str, bytes: u64| super::storage(device, label, bytes);
        Self {
            dims,
            taken: vec![false; dims.beliefs as usize],
            meta: storage("meta", b * p.meta_bytes()),
            samples: storage("samples", b * dims.n_cap as u64 * p.sample_bytes()),
            factor: storage("factor", b * dims.tri() * p.bytes()),
            table_v: storage(
                "table_v",
                b * dims.cell_cap as u64 * dims.n_cap as u64 * p.bytes(),
            ),
            table_c: storage("table_c", b * dims.cell_cap as u64 * p.cell_entry_bytes()),
            hash: storage("hash", b * dims.hash_cap as u64 * 8),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pages_fill_the_binding_limit() {
        // 231 cells × 256 samples × 8 B = 473,088 B of v per f64 belief: a 1 MB binding
        // holds two.
        let d = PageDims::fit(256, 231, 1_000_000, Precision::F64).unwrap();
        assert_eq!(d.beliefs, 2);
        // 2 × (231 cells + 64 walls) = 590 slots, rounded up, and the header.
        assert_eq!(d.hash_cap, 1025);
        assert!(PageDims::fit(256, 231, 400_000, Precision::F64).is_none());
        let d = PageDims::fit(256, 231, 1_000_000, Precision::F32).unwrap();
        assert_eq!(d.beliefs, 4);
    }

    #[test]
    fn offsets_are_packed_per_belief() {
        let d = PageDims::fit(10, 5, 1 << 20, Precision::F64).unwrap();
        assert_eq!(d.tri(), 55);
        assert_eq!(d.factor_row_offset(1, 3, Precision::F64), (55 + 6) * 8);
        assert_eq!(d.sample_offset(2, 1, Precision::F32), (2 * 10 + 1) * 16);
        assert_eq!(d.table_offset(1, Precision::F64), 5 * 24);
    }
}
