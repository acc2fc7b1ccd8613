//! How a volume looks (classification, shading, blend mode) and how the image is taken (camera,
//! size, clipping, sample distance). Plain data with validation; the integrators live in `render`.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::light::{Light, Lighting};
use crate::math::{self, Vec3};
use crate::skip::SkipCache;
use crate::transfer::{Classifier, PiecewiseFunction};
use crate::volume::Volume;

/// How the scalar field is reconstructed between voxels (vtkVolumeProperty::InterpolationType).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    Nearest,
    Linear,
    /// For label fields: smooth, correctly coloured region boundaries. At each sample the
    /// trilinear weights of the 8 neighbouring voxels are summed per label; the visible labels'
    /// summed weight decides inside/outside (its iso-1/2 surface is smooth, not a staircase) and
    /// the dominant visible label gives colour and opacity, so no colour appears that belongs to
    /// neither neighbour. Needs a label table.
    SmoothLabels,
}

/// The order of interpolation and classification for composite blending.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClassifyOrder {
    /// Interpolate the scalar, then look up colour and opacity (VTK's mappers).
    InterpolateFirst,
    /// Look up colour and opacity at the 8 neighbouring voxels, then interpolate the
    /// opacity-weighted colours. Label fields need this: it never invents a label between two.
    ClassifyFirst,
}

/// How the samples along a ray become one pixel (vtkVolumeMapper blend modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlendMode {
    Composite,
    MaximumIntensity,
    MinimumIntensity,
    AverageIntensity,
    Additive,
    Isosurface,
}

impl BlendMode {
    /// Every blend mode.
    pub const ALL: [BlendMode; 6] = [
        BlendMode::Composite,
        BlendMode::MaximumIntensity,
        BlendMode::MinimumIntensity,
        BlendMode::AverageIntensity,
        BlendMode::Additive,
        BlendMode::Isosurface,
    ];
}

/// Phong shading coefficients; VTK's defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    pub enabled: bool,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub specular_power: f32,
}

impl Default for Shading {
    fn default() -> Self {
        Shading { enabled: false, ambient: 0.1, diffuse: 0.7, specular: 0.2, specular_power: 10.0 }
    }
}

/// Everything about how one volume is classified and composited (vtkVolumeProperty + blend mode).
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeProperty {
    pub classifier: Classifier,
    /// Multiplies the (corrected) scalar opacity by a function of the gradient magnitude, in scalar
    /// units per mean voxel spacing (VTK's GPU mapper). Applied with shading on or off.
    pub gradient_opacity: Option<PiecewiseFunction>,
    pub shading: Shading,
    pub interpolation: Interpolation,
    pub classify_order: ClassifyOrder,
    pub blend: BlendMode,
    /// Contour values for [`BlendMode::Isosurface`], in scalar units.
    pub iso_values: Vec<f64>,
    /// World distance over which the scalar opacity is the table's value
    /// (vtkVolumeProperty::ScalarOpacityUnitDistance, default 1).
    pub opacity_unit_distance: f64,
}

impl VolumeProperty {
    pub fn new(classifier: Classifier) -> Self {
        VolumeProperty {
            classifier,
            gradient_opacity: None,
            shading: Shading::default(),
            interpolation: Interpolation::Linear,
            classify_order: ClassifyOrder::InterpolateFirst,
            blend: BlendMode::Composite,
            iso_values: Vec::new(),
            opacity_unit_distance: 1.0,
        }
    }

    pub fn validate(&self) -> Result<()> {
        let u = self.opacity_unit_distance;
        if !(u.is_finite() && u > 0.0) {
            return Err(Error::setting("opacity_unit_distance", format!("{u} must be finite and > 0")));
        }
        let s = &self.shading;
        for (name, v) in
            [("ambient", s.ambient), ("diffuse", s.diffuse), ("specular", s.specular), ("specular_power", s.specular_power)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::setting(name, format!("{v} must be finite and >= 0")));
            }
        }
        if self.interpolation == Interpolation::SmoothLabels && !matches!(self.classifier, Classifier::Labels(_)) {
            return Err(Error::setting("interpolation", "smooth label interpolation needs a label table (labels=...)"));
        }
        if self.blend == BlendMode::Isosurface {
            if self.iso_values.is_empty() {
                return Err(Error::setting("iso_values", "isosurface blending needs at least one iso value"));
            }
            if let Some(v) = self.iso_values.iter().find(|v| !v.is_finite()) {
                return Err(Error::setting("iso_values", format!("{v} is not finite")));
            }
        }
        Ok(())
    }
}

/// A world-space clipping plane. Points with `normal · (p - origin) >= 0` are kept: the half-space
/// the normal points into (VTK's convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    pub origin: Vec3,
    pub normal: Vec3,
}

/// Largest image side, and largest pixel count, accepted (a 64-megapixel float image is 1 GiB).
pub const MAX_IMAGE_SIDE: usize = 16384;
pub const MAX_IMAGE_PIXELS: usize = 1 << 26;
/// Largest number of samples along the volume's diagonal (guards against a sample distance that
/// would take hours).
pub const MAX_SAMPLES_PER_RAY: f64 = 1.0e6;

/// How the image is taken.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    pub clip_planes: Vec<ClipPlane>,
    /// Cropping box in continuous voxel index coordinates `[i0, i1, j0, j1, k0, k1]`; only the
    /// part of the volume inside it is drawn.
    pub crop: Option<[f64; 6]>,
    /// World distance between samples along a ray. `None`: the smallest world voxel spacing
    /// (VTK's GPU mapper with AutoAdjustSampleDistances).
    pub sample_distance: Option<f64>,
    /// Multiplies the sample distance (given or default): a preview's coarser steps (1: full
    /// quality). The frame plan applies it (`plan::sample_step`).
    pub step_factor: f64,
    /// Jump over blocks that cannot contribute (on by default; the image is identical either way).
    pub empty_space_skipping: bool,
    /// The vectorised sample loops (batches of 8 samples, and AVX2 code chosen at run time where
    /// the CPU has it). On by default; off gives the plain per-sample loops, with the same bits
    /// (tests compare both).
    pub simd: bool,
    /// The frame's lighting model (default: VTK's headlight, as before lighting could be chosen).
    pub lighting: Lighting,
    /// The frame's light rig, used by every model but the headlight (one rig per scene).
    pub lights: Vec<Light>,
}

impl RenderSettings {
    pub fn new(width: usize, height: usize, camera: Camera) -> Self {
        RenderSettings {
            width,
            height,
            camera,
            clip_planes: Vec::new(),
            crop: None,
            sample_distance: None,
            step_factor: 1.0,
            empty_space_skipping: true,
            simd: true,
            lighting: Lighting::Headlight,
            lights: Vec::new(),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return Err(Error::setting("size", format!("{w}x{h}: width and height must be at least 1")));
        }
        if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE || w * h > MAX_IMAGE_PIXELS {
            return Err(Error::setting(
                "size",
                format!("{w}x{h} is too large: at most {MAX_IMAGE_SIDE} per side and {MAX_IMAGE_PIXELS} pixels"),
            ));
        }
        self.camera.validate()?;
        for (n, p) in self.clip_planes.iter().enumerate() {
            if p.origin.iter().chain(p.normal.iter()).any(|v| !v.is_finite()) {
                return Err(Error::setting("clip_planes", format!("plane {n} has non-finite values {p:?}")));
            }
            if math::norm(p.normal) == 0.0 {
                return Err(Error::setting("clip_planes", format!("plane {n} has a zero normal")));
            }
        }
        if let Some(c) = self.crop {
            for a in 0..3 {
                let (lo, hi) = (c[2 * a], c[2 * a + 1]);
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(Error::setting("crop", format!("axis {a}: [{lo}, {hi}] must be finite with min <= max")));
                }
            }
        }
        if let Some(d) = self.sample_distance {
            if !(d.is_finite() && d > 0.0) {
                return Err(Error::setting("sample_distance", format!("{d} must be finite and > 0")));
            }
        }
        let f = self.step_factor;
        if !(f.is_finite() && f >= 1.0) {
            return Err(Error::setting("step_factor", format!("{f} must be finite and at least 1")));
        }
        self.lighting.validate(&self.lights)
    }
}

/// How composite layers that have a sample at the same depth combine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Overlap {
    /// Co-located media: extinctions add; independent of layer order.
    #[default]
    Mix,
    /// Earlier layers in front of later ones.
    Over,
}

/// Hides a layer's samples by the labels of another layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    /// Index of the label layer in the scene.
    pub layer: usize,
    /// The label ids of the set.
    pub labels: Vec<i64>,
    /// `true`: show the layer only where the label is in the set; `false`: hide it there.
    pub show_inside: bool,
}

/// One volume of a scene with how it is drawn.
#[derive(Clone, Debug)]
pub struct Layer<'a> {
    pub volume: Volume<'a>,
    pub property: VolumeProperty,
    /// Cropping box in this layer's continuous voxel index coordinates `[i0, i1, j0, j1, k0, k1]`.
    pub crop: Option<[f64; 6]>,
    /// World clipping planes for this layer only (the scene's apply to every layer).
    pub clip_planes: Vec<ClipPlane>,
    pub mask: Option<Mask>,
    /// A hidden layer is not drawn; it can still mask others.
    pub visible: bool,
    /// The volume's skip data kept between frames by the caller (built per frame when `None`).
    pub skip: Option<&'a SkipCache>,
}

impl<'a> Layer<'a> {
    pub fn new(volume: Volume<'a>, property: VolumeProperty) -> Self {
        Layer { volume, property, crop: None, clip_planes: Vec::new(), mask: None, visible: true, skip: None }
    }
}

/// Scene-wide options beyond [`RenderSettings`].
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SceneOptions {
    pub overlap: Overlap,
    /// A world-space box `[x0, x1, y0, y1, z0, z1]` that crops every layer.
    pub world_crop: Option<[f64; 6]>,
}
