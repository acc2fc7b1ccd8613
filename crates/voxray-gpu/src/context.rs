//! The GPU context: instance, adapter, device and queue, created once and shared; the adapter
//! choice (hardware first, software only when asked); the compiled pipelines.

use crate::gpu_data::SLOTS_PER_KIND;
use crate::sampling::{self, FilteredFormat};
use crate::shaders::{self, TexelKind};
use std::borrow::Cow;
use std::collections::HashMap;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};
use voxray_core::{Error, Result};

/// Which adapter a context runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AdapterChoice {
    /// A hardware GPU (discrete, then integrated, then virtual, then other), or an error, so the
    /// caller can fall back to the CPU engine. A software rasteriser (Mesa's lavapipe/llvmpipe,
    /// SwiftShader, WARP) is never picked: the CPU engine beats it.
    Auto,
    /// Like `Auto`: a hardware GPU or an error.
    Hardware,
    /// Only a software adapter (what the parity tests force on machines without a GPU).
    Software,
    /// The best hardware GPU, else a software adapter.
    Any,
}

/// One adapter as `voxray info --gpu` reports it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterSummary {
    pub name: String,
    /// "Vulkan", "Metal", "Dx12", ...
    pub backend: String,
    /// "DiscreteGpu", "IntegratedGpu", "VirtualGpu", "Cpu", "Other".
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
    pub is_software: bool,
    /// The largest 3D texture side: bigger volumes are refused (see `GpuRenderer`).
    pub max_texture_dimension_3d: u32,
    /// The largest storage buffer binding: bounds the image and the lookup tables.
    pub max_storage_buffer_binding_size: u64,
}

fn summarize(adapter: &wgpu::Adapter) -> AdapterSummary {
    let info = adapter.get_info();
    let limits = adapter.limits();
    AdapterSummary {
        is_software: is_software(&info),
        name: info.name,
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
        max_texture_dimension_3d: limits.max_texture_dimension_3d,
        max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
    }
}

/// A CPU implementation of the API, whatever type the driver reports.
fn is_software(info: &wgpu::AdapterInfo) -> bool {
    const SOFTWARE: [&str; 6] = ["llvmpipe", "lavapipe", "softpipe", "swiftshader", "microsoft basic render", "warp"];
    let name = info.name.to_lowercase();
    info.device_type == wgpu::DeviceType::Cpu || SOFTWARE.iter().any(|s| name.contains(s))
}

/// Preference among hardware adapters: lower is better.
fn hardware_rank(device_type: &str) -> u8 {
    match device_type {
        "DiscreteGpu" => 0,
        "IntegratedGpu" => 1,
        "VirtualGpu" => 2,
        _ => 3,
    }
}

impl AdapterChoice {
    /// The index of the adapter this choice takes from `adapters`, if any (first best wins).
    pub fn pick(self, adapters: &[AdapterSummary]) -> Option<usize> {
        let best_hardware = || {
            (0..adapters.len())
                .filter(|&i| !adapters[i].is_software)
                .min_by_key(|&i| (hardware_rank(&adapters[i].device_type), i))
        };
        let first_software = || (0..adapters.len()).find(|&i| adapters[i].is_software);
        match self {
            AdapterChoice::Auto | AdapterChoice::Hardware => best_hardware(),
            AdapterChoice::Software => first_software(),
            AdapterChoice::Any => best_hardware().or_else(first_software),
        }
    }
}

fn new_instance() -> wgpu::Instance {
    // WGPU_BACKEND and friends are honoured (e.g. WGPU_BACKEND=vulkan).
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn enumerate(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
}

/// Every adapter the system offers, for `voxray info --gpu`; with [`AdapterChoice::pick`] it
/// tells which one a choice would use.
pub fn adapters() -> Vec<AdapterSummary> {
    enumerate(&new_instance()).iter().map(summarize).collect()
}

pub(crate) fn gpu_error(message: impl Into<String>) -> Error {
    Error::setting("gpu", message)
}

/// Which ray caster: a single volume of one texel kind, or a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum PipelineKind {
    /// A single volume of one texel kind, specialised for one mode.
    Volume(TexelKind, Specialization),
    /// A volume in a brick pool: the same module with `BRICKED` set (shaders/voxel_bricks.wgsl),
    /// sampled exactly (hardware filtering would blend across brick faces).
    BrickedVolume(TexelKind, Specialization),
    Scene,
    /// A scene with the lighting rays (`shaders::LIT_FILES`), for frames with shadows or AO,
    /// specialised for the modes its layers share ([`Specialization::common`]): the lighting
    /// rays make the scene module the largest to compile.
    LitScene(Specialization),
    /// A single volume in the fast sampling mode, stored in a filterable format
    /// (`shaders/voxel_filtered.wgsl`), specialised for one mode.
    Filtered(FilteredFormat, Specialization),
    /// The path tracer (`path.rs`, `shaders/path_*.wgsl`).
    Path,
}

/// The blend mode, interpolation (`gpu_data::BLEND_*`, `INTERPOLATION_*`), shading, classify
/// order (0 or 1, as in `Layer`) and gradient opacity a single volume's pipeline is built for (`shaders/specialize.wgsl`): one pipeline per mode, so that the compiler
/// drops the other modes' code, which lavapipe otherwise pays for on every sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct Specialization {
    pub blend: u32,
    pub interpolation: u32,
    pub shade: u32,
    pub classify_first: u32,
    /// 1 when the layer has a gradient-opacity function (`Layer::go_count` > 0), else 0.
    pub gradient_opacity: u32,
    /// 1 when the volume is uploaded with packed cells (packed.rs), else 0.
    pub packed: u32,
    /// Whether the frame has lighting rays (`lighting="shadows"`, `"ao"`): not a constant but the
    /// module, which then holds `shaders::LIT_FILES` in place of the headlight's hook, so that the
    /// headlight's pipelines hold none of the rays' code to compile.
    pub lit: bool,
}

impl Specialization {
    /// What the layer records `layers` share, for a lit scene: each mode all of them have, or
    /// `ANY_MODE` (shaders/specialize.wgsl: read from each layer's record) where they differ.
    /// The scene integrator reads each layer's blend from its record, so that stays `ANY_MODE`.
    pub(crate) fn common(layers: &[crate::gpu_data::Layer]) -> Self {
        let shared = |f: fn(&crate::gpu_data::Layer) -> u32| {
            let first = layers.first().map(f).unwrap_or(ANY_MODE);
            if layers.iter().all(|l| f(l) == first) {
                first
            } else {
                ANY_MODE
            }
        };
        Specialization {
            blend: ANY_MODE,
            interpolation: shared(|l| l.interpolation),
            shade: shared(|l| l.shade),
            classify_first: shared(|l| l.classify_first),
            gradient_opacity: shared(|l| u32::from(l.go_count > 0)),
            // Scenes are never packed (packed.rs).
            packed: 0,
            lit: true,
        }
    }

    /// The pipeline constants that set it.
    fn constants(self) -> [(&'static str, f64); 6] {
        [
            ("PIPELINE_BLEND", f64::from(self.blend)),
            ("PIPELINE_INTERPOLATION", f64::from(self.interpolation)),
            ("PIPELINE_SHADE", f64::from(self.shade)),
            ("PIPELINE_CLASSIFY_FIRST", f64::from(self.classify_first)),
            ("PIPELINE_GRADIENT_OPACITY", f64::from(self.gradient_opacity)),
            ("PACKED_CELLS", f64::from(self.packed)),
        ]
    }
}

/// The value of a pipeline constant that leaves the mode to the layer record
/// (`ANY_MODE` in shaders/specialize.wgsl).
pub(crate) const ANY_MODE: u32 = u32::MAX;

/// The binding of scene texture slot `slot` (`shaders/voxel_scene.wgsl`: 10 onwards).
pub(crate) fn scene_texture_binding(slot: usize) -> u32 {
    10 + slot as u32
}

/// A compiled ray caster.
pub(crate) struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
    /// The linear sampler of the fast sampling mode (binding 9), for its pipelines only.
    pub sampler: Option<wgpu::Sampler>,
}

/// Instance, adapter, device and queue: created once, shared by every renderer on it.
pub struct GpuContext {
    // Kept alive for the adapter's sake.
    _instance: wgpu::Instance,
    _adapter: wgpu::Adapter,
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    summary: AdapterSummary,
    pub(crate) limits: wgpu::Limits,
    /// Which native integer formats the adapter can bind as 3D textures.
    pub(crate) integer_formats: HashMap<wgpu::TextureFormat, bool>,
    /// The fast sampling mode's formats the device can filter (`sampling::filterable_formats`).
    pub(crate) filterable_formats: Vec<wgpu::TextureFormat>,
    pipelines: Mutex<HashMap<PipelineKind, Arc<Pipeline>>>,
    /// Errors nobody captured (wgpu's default handler would panic): reported by the next render.
    uncaptured: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext").field("adapter", &self.summary).finish_non_exhaustive()
    }
}

/// Bytes of the array of layer records.
pub(crate) const LAYERS_BYTES: u64 = (crate::gpu_data::MAX_LAYERS * std::mem::size_of::<crate::gpu_data::Layer>()) as u64;

/// The integer formats voxray stores voxels in natively (`upload.rs`).
pub(crate) const NATIVE_INTEGER_FORMATS: [wgpu::TextureFormat; 4] =
    [wgpu::TextureFormat::R8Uint, wgpu::TextureFormat::R8Sint, wgpu::TextureFormat::R16Uint, wgpu::TextureFormat::R16Sint];

impl GpuContext {
    /// Opens the adapter `choice` picks and a device with that adapter's full limits.
    pub fn new(choice: AdapterChoice) -> Result<Self> {
        Self::with_limits(choice, |_| {})
    }

    /// Like [`GpuContext::new`], with the device's limits adjusted from the adapter's by `adjust`
    /// (lower limits make the renderer refuse what the adapter could do, and limits beyond the
    /// adapter's fail to open a device: how the CPU fallback is tested without a huge volume).
    pub fn with_limits(choice: AdapterChoice, adjust: impl FnOnce(&mut wgpu::Limits)) -> Result<Self> {
        let instance = new_instance();
        let adapters = enumerate(&instance);
        let summaries: Vec<AdapterSummary> = adapters.iter().map(summarize).collect();
        let Some(index) = choice.pick(&summaries) else {
            let found = if summaries.is_empty() {
                "no adapters at all".to_string()
            } else {
                summaries.iter().map(|s| format!("{} ({}, {})", s.name, s.backend, s.device_type)).collect::<Vec<_>>().join(", ")
            };
            let wanted = match choice {
                AdapterChoice::Auto | AdapterChoice::Hardware => "a hardware GPU",
                AdapterChoice::Software => "a software adapter",
                AdapterChoice::Any => "any adapter",
            };
            return Err(gpu_error(format!("{choice:?} needs {wanted}; found {found}")));
        };
        let adapter = adapters.into_iter().nth(index).ok_or_else(|| gpu_error("adapter list changed"))?;
        let summary = summaries[index].clone();
        let mut limits = adapter.limits();
        adjust(&mut limits);
        // Timestamp queries where the adapter has them: a renderer uses them only when asked to
        // time its frames (`GpuRenderer::set_gpu_timing`).
        let features = sampling::wanted_features(&adapter) | (adapter.features() & wgpu::Features::TIMESTAMP_QUERY);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("voxray"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| gpu_error(format!("cannot open a device on {}: {e}", summary.name)))?;
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let lost = Arc::new(Mutex::new(None));
        let lost_sink = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = lost_sink.lock() {
                *l = Some(format!("{reason:?}: {message}"));
            }
        });
        let integer_formats = NATIVE_INTEGER_FORMATS
            .iter()
            .map(|&f| {
                let usages = adapter.get_texture_format_features(f).allowed_usages;
                (f, usages.contains(wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST))
            })
            .collect();
        let filterable_formats = sampling::filterable_formats(&adapter, features);
        Ok(GpuContext {
            _instance: instance,
            _adapter: adapter,
            device,
            queue,
            summary,
            limits,
            integer_formats,
            filterable_formats,
            pipelines: Mutex::new(HashMap::new()),
            uncaptured,
            lost,
        })
    }

    /// One context per process and choice, created on first use (creating a device takes from
    /// milliseconds to a second, and each holds driver memory).
    pub fn shared(choice: AdapterChoice) -> Result<Arc<GpuContext>> {
        static SHARED: Mutex<Vec<(AdapterChoice, Arc<GpuContext>)>> = Mutex::new(Vec::new());
        let mut shared = SHARED.lock().map_err(|_| gpu_error("the shared GPU context lock is poisoned"))?;
        // A lost device is replaced by a new one.
        shared.retain(|(_, ctx)| !ctx.is_lost());
        if let Some((_, ctx)) = shared.iter().find(|(c, _)| *c == choice) {
            return Ok(ctx.clone());
        }
        let ctx = Arc::new(GpuContext::new(choice)?);
        shared.push((choice, ctx.clone()));
        Ok(ctx)
    }

    /// The adapter this context runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.summary
    }

    /// Whether the device filters `format` linearly (the fast sampling mode's formats:
    /// R8Unorm, R16Unorm, R32Float).
    pub fn filters(&self, format: wgpu::TextureFormat) -> bool {
        self.filterable_formats.contains(&format)
    }

    /// The device's limits (the adapter's best).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// Whether the device was lost (a driver reset, or [`GpuContext::destroy_device`]): every
    /// later frame on this context fails, so a new one must be opened.
    pub fn is_lost(&self) -> bool {
        self.lost.lock().map(|l| l.is_some()).unwrap_or(true)
    }

    /// Destroys the device, as a driver reset would lose it (for tests of what follows a lost
    /// device); returns once the loss is recorded.
    pub fn destroy_device(&self) {
        self.device.destroy();
        // wgpu reports the loss from a poll once the queue is empty.
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
        if let Ok(mut l) = self.lost.lock() {
            l.get_or_insert_with(|| "Destroyed: destroy_device".to_string());
        }
    }

    /// An error if the device was lost or reported an error nobody captured since the last call.
    pub(crate) fn check_health(&self) -> Result<()> {
        if let Some(reason) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(gpu_error(format!("the GPU device on {} was lost ({reason})", self.summary.name)));
        }
        let errors: Vec<String> = self.uncaptured.lock().map(|mut v| std::mem::take(&mut *v)).unwrap_or_default();
        if !errors.is_empty() {
            return Err(gpu_error(format!("GPU error on {}: {}", self.summary.name, errors.join("; "))));
        }
        Ok(())
    }

    /// The pipeline for `kind`, compiled on first use and kept.
    pub(crate) fn pipeline(&self, kind: PipelineKind) -> Result<Arc<Pipeline>> {
        let mut pipelines = self.pipelines.lock().map_err(|_| gpu_error("the pipeline cache lock is poisoned"))?;
        if let Some(p) = pipelines.get(&kind) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = Arc::new(self.create_pipeline(kind));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_error(format!("the ray caster ({kind:?}) does not compile on {}: {e}", self.summary.name)));
        }
        pipelines.insert(kind, pipeline.clone());
        Ok(pipeline)
    }

    fn create_pipeline(&self, kind: PipelineKind) -> Pipeline {
        let device = &self.device;
        let (label, source, entry_point) = match kind {
            PipelineKind::Volume(k, m) | PipelineKind::BrickedVolume(k, m) => {
                (k.prelude().0, shaders::compose_volume(k, m.lit), shaders::ENTRY_POINT)
            }
            PipelineKind::Scene => ("scene", shaders::compose_scene(), shaders::SCENE_ENTRY_POINT),
            PipelineKind::LitScene(_) => ("scene, lit", shaders::compose_lit_scene(), shaders::SCENE_ENTRY_POINT),
            PipelineKind::Filtered(_, m) => (shaders::FILTERED_PRELUDE, shaders::compose_filtered(m.lit), shaders::ENTRY_POINT),
            PipelineKind::Path => ("path", shaders::compose_path(), shaders::PATH_ENTRY_POINT),
        };
        let texture = |binding: u32, kind: TexelKind| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Texture {
                sample_type: match kind {
                    TexelKind::Float => wgpu::TextureSampleType::Float { filterable: false },
                    TexelKind::Uint => wgpu::TextureSampleType::Uint,
                    TexelKind::Sint => wgpu::TextureSampleType::Sint,
                },
                view_dimension: wgpu::TextureViewDimension::D3,
                multisampled: false,
            },
            count: None,
        };
        let record = |binding: u32, size: u64| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: NonZeroU64::new(size),
            },
            count: None,
        };
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        // Keep in sync with the bindings listed at the top of shaders/path_frame.wgsl.
        let path_entries = || {
            let mut entries = vec![record(2, LAYERS_BYTES), storage(3, true), storage(4, true), storage(5, true)];
            entries.push(record(22, std::mem::size_of::<crate::path::PathFrame>() as u64));
            entries.extend((23..28).map(|b| storage(b, true)));
            entries.push(storage(28, false));
            entries
        };
        // Keep in sync with the bindings listed at the top of shaders/frame.wgsl and voxel_scene.wgsl.
        let mut entries = vec![
            // Storage, not uniform: see the bindings in shaders/frame.wgsl (lavapipe recompiles a
            // shader whose uniform values change).
            record(1, std::mem::size_of::<crate::gpu_data::Frame>() as u64),
            record(2, LAYERS_BYTES),
            storage(3, true),
            storage(4, true),
            storage(5, true),
            storage(6, false),
            storage(7, true),
            storage(8, true),
        ];
        // The lighting rays' records (shaders/lightrays.wgsl; bound for the headlight's modules too,
        // which do not read them, so that every frame binds the same).
        entries.push(record(30, std::mem::size_of::<crate::lightrays::LitFrame>() as u64));
        entries.push(record(31, crate::lightrays::DIRECTIONS_BYTES));
        match kind {
            PipelineKind::Volume(k, _) | PipelineKind::BrickedVolume(k, _) => {
                entries.push(texture(0, k));
                // The page table of bricked volumes (shaders/voxel_bricks.wgsl, bricks.rs).
                entries.push(record(9, crate::bricks::BRICK_TABLES_BYTES));
                entries.push(storage(29, true));
            }
            PipelineKind::Scene | PipelineKind::LitScene(_) => {
                for k in TexelKind::ALL {
                    for n in 0..SLOTS_PER_KIND {
                        entries.push(texture(scene_texture_binding(k.slot_base() * SLOTS_PER_KIND + n), k));
                    }
                }
            }
            PipelineKind::Filtered(..) => {
                entries.push(wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D3,
                        multisampled: false,
                    },
                    count: None,
                });
                entries.push(wgpu::BindGroupLayoutEntry {
                    binding: 9,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                });
            }
            PipelineKind::Path => entries = path_entries(),
        }
        let constants: Vec<(&str, f64)> = match kind {
            PipelineKind::Volume(_, s) => s.constants().to_vec(),
            PipelineKind::BrickedVolume(_, s) => s.constants().into_iter().chain([("BRICKED", 1.0)]).collect(),
            PipelineKind::Filtered(f, s) => [("TEXEL_SCALE", f.texel_scale())].into_iter().chain(s.constants()).collect(),
            PipelineKind::LitScene(s) => s.constants().to_vec(),
            PipelineKind::Scene | PipelineKind::Path => Vec::new(),
        };
        // The module with its constants set and the branches they decide folded away
        // (specialize.rs); where that fails, wgpu gets the source and reports why.
        let (source, constants) = match crate::specialize::specialized_module(&source, entry_point, &constants) {
            Ok(module) => (wgpu::ShaderSource::Naga(Cow::Owned(module)), Vec::new()),
            Err(_) => (wgpu::ShaderSource::Wgsl(Cow::Owned(source)), constants),
        };
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source });
        let layout = device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("voxray ray caster"), entries: &entries });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("voxray ray caster"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("voxray ray caster"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
            cache: None,
        });
        // Clamp-to-edge as the CPU clamps sample positions to the point bounds; one level.
        let sampler = matches!(kind, PipelineKind::Filtered(..)).then(|| {
            device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("voxray linear"),
                address_mode_u: wgpu::AddressMode::ClampToEdge,
                address_mode_v: wgpu::AddressMode::ClampToEdge,
                address_mode_w: wgpu::AddressMode::ClampToEdge,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            })
        });
        Pipeline { layout, pipeline, sampler }
    }
}
