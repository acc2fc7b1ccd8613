//! The sampling modes of the single-volume ray caster: exact (each trilinear sample blends its 8
//! voxels by hand, as the CPU does: the parity suite's mode) and fast (the texture unit's
//! trilinear filtering of a filterable copy of the volume through a linear sampler,
//! `shaders/voxel_filtered.wgsl`). Scenes of several layers and the path tracer always sample
//! exactly.

use voxray_core::VoxelSlice;

/// How a single volume's trilinear samples are taken (`GpuRenderer::set_sampling`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Sampling {
    /// Fast on hardware adapters, exact on software ones, where the parity suite runs and
    /// neither mode is faster in every scene (docs/gpu.md, "Sampling modes").
    #[default]
    Auto,
    /// The CPU's interpolation, bit for bit up to the shader compiler's rounding.
    Exact,
    /// Hardware trilinear filtering, where the voxel type has a filterable format on the adapter
    /// (else exact). Its images agree with the CPU's within the bound the parity test states.
    Fast,
}

impl Sampling {
    /// Whether this mode asks for the fast path on an adapter that is (`true`) or is not software.
    pub fn is_fast(self, software_adapter: bool) -> bool {
        match self {
            Sampling::Auto => !software_adapter,
            Sampling::Exact => false,
            Sampling::Fast => true,
        }
    }
}

/// The filterable texture format a volume is stored in for the fast mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum FilteredFormat {
    /// uint8 as R8Unorm: every adapter filters it.
    Unorm8,
    /// uint16 as R16Unorm (`Features::TEXTURE_FORMAT_16BIT_NORM`).
    Unorm16,
    /// Every other voxel type (and uint16 without 16-bit norm formats) as R32Float, converted with
    /// `Voxel::to_f32` as the exact path converts it (`Features::FLOAT32_FILTERABLE`).
    Float,
}

impl FilteredFormat {
    pub fn texture_format(self) -> wgpu::TextureFormat {
        match self {
            FilteredFormat::Unorm8 => wgpu::TextureFormat::R8Unorm,
            FilteredFormat::Unorm16 => wgpu::TextureFormat::R16Unorm,
            FilteredFormat::Float => wgpu::TextureFormat::R32Float,
        }
    }

    /// The shader's `TEXEL_SCALE`: a texel times this is the voxel value.
    pub fn texel_scale(self) -> f64 {
        match self {
            FilteredFormat::Unorm8 => 255.0,
            FilteredFormat::Unorm16 => 65535.0,
            FilteredFormat::Float => 1.0,
        }
    }
}

/// The device features the fast mode's formats need, of those the adapter has.
pub(crate) fn wanted_features(adapter: &wgpu::Adapter) -> wgpu::Features {
    adapter.features() & (wgpu::Features::FLOAT32_FILTERABLE | wgpu::Features::TEXTURE_FORMAT_16BIT_NORM)
}

/// The formats of [`FilteredFormat`] that a device with `features` on `adapter` can upload and
/// filter linearly.
pub(crate) fn filterable_formats(adapter: &wgpu::Adapter, features: wgpu::Features) -> Vec<wgpu::TextureFormat> {
    let needs = |f: wgpu::TextureFormat| match f {
        wgpu::TextureFormat::R16Unorm => wgpu::Features::TEXTURE_FORMAT_16BIT_NORM,
        wgpu::TextureFormat::R32Float => wgpu::Features::FLOAT32_FILTERABLE,
        _ => wgpu::Features::empty(),
    };
    [FilteredFormat::Unorm8, FilteredFormat::Unorm16, FilteredFormat::Float]
        .iter()
        .map(|f| f.texture_format())
        .filter(|&f| {
            let supported = adapter.get_texture_format_features(f);
            features.contains(needs(f))
                && supported.flags.contains(wgpu::TextureFormatFeatureFlags::FILTERABLE)
                && supported.allowed_usages.contains(wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST)
        })
        .collect()
}

/// The fast mode's format for `data` among `filterable`, if any holds its values exactly.
pub(crate) fn filtered_format(filterable: &[wgpu::TextureFormat], data: &VoxelSlice<'_>) -> Option<FilteredFormat> {
    let has = |f: FilteredFormat| filterable.contains(&f.texture_format()).then_some(f);
    match data {
        VoxelSlice::U8(_) => has(FilteredFormat::Unorm8).or_else(|| has(FilteredFormat::Float)),
        VoxelSlice::U16(_) => has(FilteredFormat::Unorm16).or_else(|| has(FilteredFormat::Float)),
        _ => has(FilteredFormat::Float),
    }
}
