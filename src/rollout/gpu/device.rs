//! Opening an adapter and a device, and compiling the shader in the chosen precision.

use super::layout::{shader_source, Precision};

/// How to choose an adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Only a hardware (discrete, integrated or virtual) GPU.
    HardwareOnly,
    /// Any adapter, software ones (Mesa lavapipe) included; hardware preferred.
    Any,
}

/// Which precision the shaders run in (`--gpu-precision`, config key `gpu_precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PrecisionChoice {
    /// f64 where the adapter has `SHADER_F64`, else f32.
    #[default]
    Auto,
    /// f64; an error on an adapter without it.
    F64,
    /// f32 even where f64 exists (faster on consumer GPUs; see the README's f32 section).
    F32,
}

/// Errors of creating the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no {wanted}GPU adapter found (tried wgpu's Vulkan, Metal and DX12 backends; adapters seen: {seen}); install a Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers libvulkan1` for the software adapter")]
    NoAdapter { wanted: &'static str, seen: String },
    #[error("cannot open a device on adapter {adapter}: {message}")]
    Device { adapter: String, message: String },
    #[error("gpu_precision = \"f64\" but adapter {adapter} has no 64-bit float shaders (SHADER_F64); use gpu_precision = \"f32\" or \"auto\", or the CPU backend")]
    NoF64 { adapter: String },
    #[error("adapter {adapter}: {message}")]
    Capacity { adapter: String, message: String },
    #[error("the {precision:?} rollout shader does not compile on adapter {adapter}: {message}")]
    Shader {
        adapter: String,
        precision: Precision,
        message: String,
    },
    /// `make_backend` also builds CPU backends, whose kernels `GPOMCP_SIMD` picks.
    #[error(transparent)]
    Simd(#[from] crate::simd::SimdError),
}

pub(super) fn is_hardware(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// An open device with the compiled pipelines.
pub(super) struct Device {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub precision: Precision,
    pub solve: wgpu::ComputePipeline,
    pub rollout: wgpu::ComputePipeline,
    pub probe: wgpu::ComputePipeline,
    /// The objectives' `ln`, ln Φ, EI and MES terms of every element (pins them to the CPU's).
    pub probe_special: wgpu::ComputePipeline,
}

/// The adapters wgpu sees on [`BACKENDS`], as "name (type)" for messages.
fn describe(adapters: &[wgpu::Adapter]) -> String {
    if adapters.is_empty() {
        return "none".to_string();
    }
    adapters
        .iter()
        .map(|a| {
            let i = a.get_info();
            format!("{} ({:?})", i.name, i.device_type)
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The graphics APIs the GPU backend looks for adapters on: Vulkan (Linux, Windows, and
/// Android; CI tests it on Mesa lavapipe), Metal (macOS; Apple GPUs have no f64, so
/// `auto` picks f32 there) and DX12 (Windows without a Vulkan driver). wgpu compiles
/// Metal only on Apple targets and DX12 only on Windows; elsewhere these bits find
/// nothing. OpenGL ES is left out: it has no f64 and no storage-buffer guarantees a
/// compute workload of this size needs, and where it would be the only API, lavapipe
/// (software Vulkan) runs the same shaders with f64.
pub const BACKENDS: wgpu::Backends = wgpu::Backends::VULKAN
    .union(wgpu::Backends::METAL)
    .union(wgpu::Backends::DX12);

/// One adapter as wgpu reports it.
#[derive(Debug, Clone)]
pub struct AdapterReport {
    /// The graphics API it was found on (`Vulkan`, `Metal`, `Dx12`).
    pub backend: String,
    pub name: String,
    pub device_type: String,
    pub driver: String,
    pub hardware: bool,
    /// Whether the adapter offers 64-bit float shaders (`SHADER_F64`).
    pub f64: bool,
    /// Whether `--backend gpu` would use it (the best-ranked adapter).
    pub chosen: bool,
}

/// Every adapter wgpu sees on [`BACKENDS`], the one `--backend gpu` picks marked.
pub fn list_adapters() -> Vec<AdapterReport> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: BACKENDS,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapters = pollster::block_on(instance.enumerate_adapters(BACKENDS));
    let best = adapters
        .iter()
        .enumerate()
        .min_by_key(|(_, a)| rank(a))
        .map(|(i, _)| i);
    adapters
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let info = a.get_info();
            AdapterReport {
                backend: format!("{:?}", info.backend),
                name: info.name.clone(),
                device_type: format!("{:?}", info.device_type),
                driver: format!("{} {}", info.driver, info.driver_info),
                hardware: is_hardware(info.device_type),
                f64: a.features().contains(wgpu::Features::SHADER_F64),
                chosen: Some(i) == best,
            }
        })
        .collect()
}

/// Adapters in order of preference: discrete, integrated, virtual, then software.
fn rank(a: &wgpu::Adapter) -> u8 {
    match a.get_info().device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        _ => 3,
    }
}

pub(super) fn open(choice: AdapterChoice, precision: PrecisionChoice) -> Result<Device, GpuError> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: BACKENDS,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapters = pollster::block_on(instance.enumerate_adapters(BACKENDS));
    let seen = describe(&adapters);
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
    let has_f64 = adapter.features().contains(wgpu::Features::SHADER_F64);
    let precision = match (precision, has_f64) {
        (PrecisionChoice::F32, _) | (PrecisionChoice::Auto, false) => Precision::F32,
        (PrecisionChoice::F64, true) | (PrecisionChoice::Auto, true) => Precision::F64,
        (PrecisionChoice::F64, false) => {
            return Err(GpuError::NoF64 {
                adapter: info.name.clone(),
            })
        }
    };
    let limits = adapter.limits();
    let features = match precision {
        Precision::F64 => wgpu::Features::SHADER_F64,
        Precision::F32 => wgpu::Features::empty(),
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("gpomcp"),
        required_features: features,
        required_limits: limits.clone(),
        ..Default::default()
    }))
    .map_err(|e| GpuError::Device {
        adapter: info.name.clone(),
        message: e.to_string(),
    })?;
    // Validation errors come back as values, not as wgpu's default panic.
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("rollout.wgsl"),
        source: wgpu::ShaderSource::Wgsl(shader_source(precision).into()),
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
    let probe = pipeline("probe_exp");
    let probe_special = pipeline("probe_special");
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(GpuError::Shader {
            adapter: info.name.clone(),
            precision,
            message: e.to_string(),
        });
    }
    Ok(Device {
        device,
        queue,
        info,
        limits,
        precision,
        solve,
        rollout,
        probe,
        probe_special,
    })
}
