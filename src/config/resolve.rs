//! From a parsed config to what runs: a field's data read through [`crate::env::loaders`]
//! (with the one [`LoadOptions`] type) and its ground truth built, the domain values the
//! sections stand for, and [`Config::build`]'s [`Scenario`].

use std::path::Path;
use std::sync::Arc;

use super::file::{relative, value_error};
use super::{AllocationConfig, Config, ConfigError, EnvironmentConfig, InterpolationKind};
use super::{LoadedField, LoadedObstacles};
use crate::env::dynamic::DynamicFunction;
use crate::env::field::{FieldError, GridSize, Interpolation, StaticField};
use crate::env::loaders::{
    load_frames_as, load_gridded_as, load_samples_as, resolve_format, DataFormat, FileFormat,
    LoadError, LoadOptions, RasterOptions,
};
use crate::env::obstacles::sources::{self as obstacle_sources, NoData};
use crate::env::obstacles::{CellMask, Obstructed};
use crate::env::Environment;
use crate::gp::Hyperparams;
use crate::planner::allocation::RolloutAllocation;
use crate::planner::commit::PlanCommitment;
use crate::planner::SearchSettings;
use crate::rollout::RewardSpec;
use crate::scenario::Scenario;

impl Config {
    /// Loads a field environment's data and the environment's obstacles (relative to the
    /// config file's directory).
    pub(super) fn load_field(&mut self, path: &Path) -> Result<(), ConfigError> {
        let no_data = self.load_field_data(path)?;
        self.load_obstacles(path, no_data)
    }

    /// Loads a field environment's data; returns the raster's no-data cells as a mask
    /// when `no_data = "obstacle"`.
    fn load_field_data(&mut self, path: &Path) -> Result<Option<CellMask>, ConfigError> {
        let EnvironmentConfig::Field {
            data,
            format,
            time_step,
            ..
        } = &self.environment
        else {
            return Ok(None);
        };
        let (format, time_step) = (*format, *time_step);
        let file = relative(path, data);
        let opts = load_options(&self.environment, path)?;
        let name = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("field")
            .to_string();
        let (field, used, kind, no_data) = match time_step {
            Some(ts) => time_varying_field(&self.environment, &file, &name, ts, &opts, path)?,
            None => self.static_field(&file, &name, &opts, path)?,
        };
        if format == DataFormat::Auto {
            self.detected_format = Some((file, used));
        }
        // The written config says the kind resolved, so that the same file read again (a
        // resumed run, a summary's config) cannot mean another ground truth.
        if let EnvironmentConfig::Field { interpolation, .. } = &mut self.environment {
            self.interpolation_from_format = *interpolation == InterpolationKind::Auto;
            *interpolation = kind;
        }
        self.field = Some(LoadedField(Arc::new(field)));
        Ok(no_data)
    }

    /// Loads the obstacles file (if any), joins it with the raster's no-data `mask`, and
    /// checks that the start is free and not enclosed.
    fn load_obstacles(&mut self, path: &Path, mask: Option<CellMask>) -> Result<(), ConfigError> {
        let err = value_error(path);
        let file = self
            .environment
            .obstacles()
            .map(|(o, side)| (relative(path, o), side));
        let side_given = matches!(
            &self.environment,
            EnvironmentConfig::Dynamic {
                blocked: Some(_),
                ..
            } | EnvironmentConfig::Field {
                blocked: Some(_),
                ..
            }
        );
        if side_given && file.is_none() {
            return Err(err(
                "environment.blocked",
                "applies to GeoJSON `obstacles` only, and none are given".into(),
            ));
        }
        let base = match self.base_environment() {
            Some(env) if file.is_some() || mask.is_some() => env,
            _ => {
                self.obstacles = None;
                return Ok(());
            }
        };
        let grid = base.grid();
        let mut mask = mask;
        let file_abs = file.as_ref().and_then(|(f, _)| std::path::absolute(f).ok());
        if let Some((file, side)) = file {
            let opts = match &self.environment {
                EnvironmentConfig::Field { .. } => load_options(&self.environment, path)?,
                // A bare array's cells are the dynamic function's cells apart.
                EnvironmentConfig::Dynamic { .. } => LoadOptions {
                    raster: RasterOptions {
                        cell: grid.step[0],
                        ..RasterOptions::default()
                    },
                    ..LoadOptions::default()
                },
            };
            let key = "environment.obstacles";
            let geojson = obstacle_sources::is_geojson(&file)
                .map_err(|m| err(key, format!("{}: {m}", file.display())))?;
            if side.is_some() && !geojson {
                return Err(err(
                    "environment.blocked",
                    format!(
                        "applies to GeoJSON polygons; {} is a mask raster (non-zero = blocked)",
                        file.display()
                    ),
                ));
            }
            let m = obstacle_sources::load(&file, grid, side.unwrap_or_default(), &opts)
                .map_err(|m| err(key, format!("{}: {m}", file.display())))?;
            mask = Some(match mask {
                None => m,
                Some(nd) => CellMask::from_fn(m.cells(), |c| m.contains(c) || nd.contains(c)),
            });
        }
        // The written config names the file absolutely, so that a summary's config loads
        // the same obstacles from anywhere on this machine (its figures draw them).
        if let Some(abs) = file_abs {
            match &mut self.environment {
                EnvironmentConfig::Dynamic { obstacles, .. }
                | EnvironmentConfig::Field { obstacles, .. } => *obstacles = Some(abs),
            }
        }
        let mask = Arc::new(mask.expect("a file or a no-data mask"));
        let mut g = grid.clone();
        g.blocked = Some(mask.clone());
        let reach = crate::env::obstacles::reach(&g, base.start()).map_err(|e| {
            let key = match self.environment.obstacles() {
                Some(_) => "environment.obstacles",
                None => "environment.no_data",
            };
            err(key, e.to_string())
        })?;
        self.obstacles = Some(LoadedObstacles { mask, reach });
        Ok(())
    }

    /// A static field: the file's samples (or a raster's cells), the ground truth
    /// interpolated on the grid as `interpolation` says or, left out, as the format's
    /// default ([`interpolation_for`]); returns the field, the format and the kind used.
    fn static_field(
        &self,
        file: &Path,
        name: &str,
        opts: &LoadOptions,
        path: &Path,
    ) -> Result<(StaticField, FileFormat, InterpolationKind, Option<CellMask>), ConfigError> {
        let EnvironmentConfig::Field {
            cell_size,
            interpolation,
            k,
            format,
            frame_interval,
            cells,
            start,
            no_data,
            ..
        } = &self.environment
        else {
            unreachable!("only a field's data is loaded")
        };
        let err = value_error(path);
        if frame_interval.is_some() {
            return Err(err(
                "environment.frame_interval",
                "only with time_step (a time-varying field)".into(),
            ));
        }
        let data_err = |e: LoadError| err("environment.data", e.to_string());
        let used = resolve_format(file, *format).map_err(data_err)?;
        let kind = interpolation_for(*interpolation, used)
            .map_err(|m| err("environment.interpolation", m))?;
        let size = match cells {
            Some(c) => GridSize::Counts(*c),
            None => GridSize::CellSize(*cell_size),
        };
        if *no_data == NoData::Obstacle && !used.is_raster() {
            return Err(err(
                "environment.no_data",
                format!("\"obstacle\" needs a raster (its no-data cells); {} is {used} (scattered samples)", file.display()),
            ));
        }
        let limit = self.limits.truth_cost();
        let mut gridded = None;
        let field = match kind {
            InterpolationKind::Raster => {
                let data = load_gridded_as(file, used, opts).map_err(data_err)?;
                let field = StaticField::from_gridded(name, &data, size, *start, limit);
                gridded = Some(data);
                field
            }
            _ => {
                let samples = load_samples_as(file, used, opts).map_err(data_err)?;
                let how = match kind {
                    InterpolationKind::Gp => Interpolation::Gp(self.hyperparams()),
                    _ => Interpolation::Knn { k: *k },
                };
                StaticField::with_truth_limit(name, &samples, size, *start, how, limit)
            }
        }
        .map_err(|e| match e {
            FieldError::Limit(l) => err(&l.key, l.message),
            e => err("environment", e.to_string()),
        })?;
        let mask = match no_data {
            NoData::Interpolate => None,
            NoData::Obstacle => {
                let data = match gridded {
                    Some(d) => d,
                    None => load_gridded_as(file, used, opts).map_err(data_err)?,
                };
                // The grid spans the cells with data, so the raster covers it.
                let m = obstacle_sources::from_gridded(&data, field.grid(), f64::is_nan)
                    .map_err(|m| err("environment.no_data", m))?;
                Some(m)
            }
        };
        Ok((field, used, kind, mask))
    }

    /// The GP hyperparameters.
    pub fn hyperparams(&self) -> Hyperparams {
        self.gp.hyperparams()
    }

    /// The reward function.
    pub fn reward_spec(&self) -> RewardSpec {
        let d = RewardSpec::default();
        RewardSpec {
            kind: self.reward.kind,
            c: self.reward.c,
            incumbent: self.reward.incumbent.unwrap_or(d.incumbent),
            xi: self.reward.xi.unwrap_or(d.xi),
            samples: self.reward.samples.unwrap_or(d.samples),
        }
    }

    /// The tree-search settings.
    pub fn search_settings(&self) -> SearchSettings {
        self.planner.search_settings()
    }

    /// The plan-commitment policy.
    pub fn plan_commitment(&self) -> PlanCommitment {
        self.planner.commitment
    }

    /// The rollout allocation.
    pub fn rollout_allocation(&self) -> RolloutAllocation {
        match self.episode.allocation {
            AllocationConfig::Fixed {} => RolloutAllocation::Fixed,
            AllocationConfig::Beta { alpha, beta, mode } => {
                RolloutAllocation::Beta { alpha, beta, mode }
            }
            ref a @ AllocationConfig::Adaptive { .. } => {
                RolloutAllocation::Adaptive(super::adaptive::resolve(a).expect("validated"))
            }
        }
    }

    /// The environment the config names, with its obstacles; `None` for a field whose
    /// data is not loaded (a config assembled by hand rather than parsed).
    pub fn environment(&self) -> Option<Arc<dyn Environment>> {
        let base = self.base_environment()?;
        Some(match &self.obstacles {
            None => base,
            Some(o) => {
                Arc::new(Obstructed::new(base, o.mask.clone()).expect("checked when loaded"))
            }
        })
    }

    /// The environment without obstacles.
    fn base_environment(&self) -> Option<Arc<dyn Environment>> {
        match (&self.environment, &self.field) {
            (EnvironmentConfig::Dynamic { .. }, _) => Some(Arc::new(DynamicFunction::new())),
            (EnvironmentConfig::Field { .. }, Some(f)) => Some(f.0.clone()),
            (EnvironmentConfig::Field { .. }, None) => None,
        }
    }

    /// The scenario this config describes. A `kind = "field"` environment must have its
    /// data loaded (as [`Config::from_toml`] does); a config assembled by hand without it
    /// is an error naming the key, never a panic.
    pub fn build(&self) -> Result<Scenario, ConfigError> {
        let env = self.environment().ok_or_else(|| ConfigError::Value {
            path: self
                .source
                .clone()
                .unwrap_or_else(|| "<config>".into()),
            key: "environment.data".into(),
            message: "the field's data is not loaded (build the config with Config::from_toml or Config::from_path)".into(),
        })?;
        let path = self.source.clone().unwrap_or_else(|| "<config>".into());
        let fleet = self
            .fleet
            .spec(&*env)
            .map_err(super::file::limit_error(&path))?;
        Ok(Scenario {
            fleet,
            env,
            hyperparams: self.hyperparams(),
            reward: self.reward_spec(),
            planner: self.planner.kind,
            settings: self.search_settings(),
            allocation: self.rollout_allocation(),
            commitment: self.plan_commitment(),
            steps: self.episode.steps,
            total_simulations: self.episode.total_simulations,
            seed: self.seed,
            backend: self.backend,
            gpu_precision: self.gpu_precision,
            gpu_table_cells: self.gpu.table_cells,
            sensor_noise: self.environment.sensor_noise(),
            config_toml: self.to_toml().into(),
        })
    }
}

/// The reading options a field's keys give, checked: an error names the key the value
/// came from (the raster cell defaults to `cell_size`).
fn load_options(env: &EnvironmentConfig, path: &Path) -> Result<LoadOptions, ConfigError> {
    let EnvironmentConfig::Field {
        cell_size,
        columns,
        nodata,
        npz_array,
        time_step,
        frame_interval,
        variable,
        mission_steps,
        raster_cell_size,
        ..
    } = env
    else {
        unreachable!("only a field's data is loaded")
    };
    let opts = LoadOptions {
        columns: columns.clone(),
        mission_steps: *mission_steps,
        raster: RasterOptions {
            cell: raster_cell_size.unwrap_or(*cell_size),
            nodata: *nodata,
            npz_array: npz_array.clone(),
        },
        variable: variable.clone(),
        // Without time_step the key is refused with its own message (static_field).
        frame_interval: time_step.and(*frame_interval),
    };
    opts.validate().map_err(|l| {
        let key = match l.key.as_str() {
            "raster_cell_size" if raster_cell_size.is_none() => "cell_size",
            k => k,
        };
        value_error(path)(&format!("environment.{key}"), l.message)
    })?;
    Ok(opts)
}

/// The interpolation of a static field of format `used`: the one named, or for `Auto`
/// the format's default ("raster" for a raster, "knn" for scattered samples). "raster" of
/// scattered samples is an error (the message, for `environment.interpolation`).
fn interpolation_for(
    named: InterpolationKind,
    used: FileFormat,
) -> Result<InterpolationKind, String> {
    Ok(match named {
        InterpolationKind::Auto if used.is_raster() => InterpolationKind::Raster,
        InterpolationKind::Auto => InterpolationKind::Knn,
        InterpolationKind::Raster if !used.is_raster() => {
            return Err(format!(
                "\"raster\" needs a raster (raster_csv, npy, npz, geotiff, asc, netcdf); this file is {used} (scattered samples): use \"knn\" or \"gp\""
            ))
        }
        other => other,
    })
}

/// A time-varying field: the file's frames, `time_step` apart per robot step. Its ground
/// truth is always the frames' own cells, linear in time: `interpolation` must be
/// "raster" or left out.
fn time_varying_field(
    env: &EnvironmentConfig,
    file: &Path,
    name: &str,
    time_step: f64,
    opts: &LoadOptions,
    path: &Path,
) -> Result<(StaticField, FileFormat, InterpolationKind, Option<CellMask>), ConfigError> {
    let EnvironmentConfig::Field {
        format,
        interpolation,
        frame_interval,
        cells,
        start,
        no_data,
        ..
    } = env
    else {
        unreachable!("only a field's data is loaded")
    };
    let err = value_error(path);
    if !matches!(
        interpolation,
        InterpolationKind::Auto | InterpolationKind::Raster
    ) {
        return Err(err(
            "environment.interpolation",
            "a time-varying field's ground truth is its frames' cells, linear in time: \"raster\" (the default)".into(),
        ));
    }
    if cells.is_some() {
        return Err(err(
            "environment.cells",
            "a time-varying field's grid is its data's cells".into(),
        ));
    }
    let data_err = |e: LoadError| err("environment.data", e.to_string());
    let used = resolve_format(file, *format).map_err(data_err)?;
    if cfg!(feature = "netcdf") && used == FileFormat::Netcdf && frame_interval.is_some() {
        return Err(err(
            "environment.frame_interval",
            "a NetCDF file's time coordinate gives the frame interval".into(),
        ));
    }
    let frames = load_frames_as(file, used, opts).map_err(data_err)?;
    let field = StaticField::time_varying(name, &frames, time_step, *start)
        .map_err(|e| err("environment.time_step", e.to_string()))?;
    let mask = (*no_data == NoData::Obstacle)
        .then(|| obstacle_sources::from_frames(&frames, field.grid()));
    Ok((field, used, InterpolationKind::Raster, mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.0
outputscale = 1.0
lengthscale = 2.0
noise = 0.01
[episode]
steps = 7
total_simulations = 60
"#;

    #[test]
    fn build_resolves_the_config() {
        let cfg = Config::from_toml(SMALL, "small.toml".as_ref()).unwrap();
        let s = cfg.build().unwrap();
        assert_eq!(s.env.name(), "dynamic");
        assert_eq!((s.steps, s.total_simulations), (7, 60));
        assert_eq!(s.hyperparams.lengthscales, [2.0; 3]);
        // The defaults gamma 0.8, threshold 0.005: 0.8^23 = 0.0059 >= 0.005 > 0.8^24 =
        // 0.0047, so 24 rewarded steps.
        assert_eq!(s.settings.horizon, 24);
        assert!(s.config_toml.contains("total_simulations = 60"));
    }

    #[test]
    fn a_field_without_its_data_is_an_error_not_a_panic() {
        let mut cfg = Config::from_toml(SMALL, "small.toml".as_ref()).unwrap();
        cfg.environment = toml::from_str(
            r#"kind = "field"
data = "nowhere.csv"
cell_size = 1.0"#,
        )
        .unwrap();
        let e = cfg.build().unwrap_err().to_string();
        assert!(e.contains("environment.data"), "{e}");
    }
}
