//! What a config's environment keys mean beyond their types, and what loading them
//! keeps: the keys of an in-memory field, the obstacles and sensor accessors, and the
//! loaded field and obstacles a config carries (shared by every scenario a sweep builds).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{EnvironmentConfig, InterpolationKind};
use crate::env::field::StaticField;
use crate::env::loaders::{CsvColumns, DataFormat};
use crate::env::obstacles::sources::{BlockedSide, NoData};
use crate::env::obstacles::{CellMask, Reach};
use crate::env::Environment;

impl EnvironmentConfig {
    /// The keys of a field whose samples come from no file (the Python binding's arrays):
    /// `data` names them, the grid and interpolation keys are as given and every other key
    /// is at the default a config file leaving it out gets (what summaries record).
    pub fn in_memory_field(
        data: PathBuf,
        cell_size: f64,
        interpolation: InterpolationKind,
        k: usize,
        cells: Option<[u32; 3]>,
        start: Option<[u32; 3]>,
    ) -> Self {
        Self::Field {
            data,
            cell_size,
            interpolation,
            k,
            columns: CsvColumns::default(),
            format: DataFormat::default(),
            nodata: None,
            npz_array: None,
            time_step: None,
            frame_interval: None,
            variable: None,
            mission_steps: None,
            raster_cell_size: None,
            cells,
            start,
            obstacles: None,
            blocked: None,
            no_data: NoData::default(),
            sensor_noise: 0.0,
        }
    }

    /// The obstacles file and the side of its polygons that is blocked, if any.
    pub fn obstacles(&self) -> Option<(&Path, Option<BlockedSide>)> {
        match self {
            Self::Dynamic {
                obstacles, blocked, ..
            }
            | Self::Field {
                obstacles, blocked, ..
            } => obstacles.as_deref().map(|o| (o, *blocked)),
        }
    }

    /// The simulated sensor's noise σ (`sensor_noise`, either kind; 0 = noiseless).
    pub fn sensor_noise(&self) -> f64 {
        match self {
            Self::Dynamic { sensor_noise, .. } | Self::Field { sensor_noise, .. } => *sensor_noise,
        }
    }
}

/// A field environment built once per config (its ground truth is precomputed).
#[derive(Clone)]
pub struct LoadedField(pub Arc<StaticField>);

impl std::fmt::Debug for LoadedField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LoadedField({})", self.0.name())
    }
}

impl PartialEq for LoadedField {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// A config's blocked cells, loaded once (a sweep shares them like the field).
#[derive(Clone, Debug)]
pub struct LoadedObstacles {
    pub mask: Arc<CellMask>,
    pub reach: Reach,
}

impl PartialEq for LoadedObstacles {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.mask, &other.mask)
    }
}
