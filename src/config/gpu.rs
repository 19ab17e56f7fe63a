//! `[gpu]`: how the GPU backend holds a belief — its memory, never its numbers.

use serde::{Deserialize, Serialize};

/// `[gpu]`: how the GPU backend holds a belief (never what it computes).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct GpuConfig {
    /// Cells a belief's device table keeps across planning calls (the least recently
    /// used make room): 2,048 keeps a 200-sample f64 belief under 4 MB.
    #[serde(default = "default_table_cells")]
    pub table_cells: u32,
}

fn default_table_cells() -> u32 {
    crate::rollout::gpu::DEFAULT_TABLE_CELLS
}

impl Default for GpuConfig {
    fn default() -> Self {
        Self {
            table_cells: default_table_cells(),
        }
    }
}

impl GpuConfig {
    pub(super) fn is_default(&self) -> bool {
        *self == Self::default()
    }
}
