//! Packed cells (`packed.rs`, `PACKED_CELLS` in shaders/sample.wgsl): a volume whose texels hold
//! the 2 x 2 voxels of a cell face gives the same bits as one voxel a texel, for every texel
//! kind, blend and sampling path that reads cells (trilinear, classify-first, shaded gradients,
//! MIP, nearest), and for axes of two voxels (one cell: every face texel is at the edge);
//! `Packing::Auto` packs on the software adapter the tests run on.

use crate::common::*;
use voxray_core::{BlendMode, ClassifyOrder, Grid, Interpolation, Volume, VolumeProperty, VoxelSlice};
use voxray_gpu::Packing;

const SIZE: usize = 24;

/// Renders `volume` with packing forced on and off: the same bits, and the textures named.
fn same_bits(name: &str, volume: &Volume<'_>, property: &VolumeProperty, packed_format: wgpu::TextureFormat) {
    let mut packed = gpu_or_skip!();
    let mut plain = gpu_or_skip!();
    packed.set_packing(Packing::Always);
    plain.set_packing(Packing::Never);
    let settings = settings(volume, SIZE);
    let a = packed.render(volume, property, &settings).expect("packed render");
    let b = plain.render(volume, property, &settings).expect("render");
    assert_eq!(packed.cached_volumes()[0].1, packed_format, "{name}");
    assert_ne!(plain.cached_volumes()[0].1, packed_format, "{name}");
    let drawn = b.rgba.iter().filter(|p| p[3] > 0.0).count();
    assert!(drawn > b.rgba.len() / 10, "{name}: nearly empty ({drawn} pixels drawn)");
    let differing = a.rgba.iter().zip(&b.rgba).filter(|(x, y)| x.map(f32::to_bits) != y.map(f32::to_bits)).count();
    assert_eq!(differing, 0, "{name}: {differing} pixels differ between packed and one voxel a texel");
}

#[test]
fn packed_cells_give_the_same_bits_for_each_texel_kind_and_mode() {
    let dims = [30, 26, 22];
    let u16s = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&u16s)).expect("volume");
    let mut shaded = property(1000.0);
    shaded.shading.enabled = true;
    same_bits("u16 composite shaded", &volume, &shaded, wgpu::TextureFormat::Rgba16Uint);
    let mut first = shaded.clone();
    first.classify_order = ClassifyOrder::ClassifyFirst;
    same_bits("u16 classify-first shaded", &volume, &first, wgpu::TextureFormat::Rgba16Uint);
    let mut nearest = shaded.clone();
    nearest.interpolation = Interpolation::Nearest;
    same_bits("u16 nearest shaded", &volume, &nearest, wgpu::TextureFormat::Rgba16Uint);
    let floats: Vec<f32> = field(dims, 1000.0).iter().map(|&v| v as f32).collect();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::F32(&floats)).expect("volume");
    let mut mip = property(1000.0);
    mip.blend = BlendMode::MaximumIntensity;
    same_bits("f32 MIP", &volume, &mip, wgpu::TextureFormat::Rgba32Float);
    same_bits("f32 composite", &volume, &property(1000.0), wgpu::TextureFormat::Rgba32Float);
    // Inverted, so that the minimum along a ray is drawn (the table is transparent near 0).
    let i16s: Vec<i16> = u16s.iter().map(|&v| 1000 - v as i16).collect();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::I16(&i16s)).expect("volume");
    let mut minip = property(1000.0);
    minip.blend = BlendMode::MinimumIntensity;
    same_bits("i16 MinIP", &volume, &minip, wgpu::TextureFormat::Rgba16Sint);
}

#[test]
fn packed_cells_hold_along_axes_of_two_voxels() {
    for dims in [[28, 2, 24], [28, 24, 2], [2, 26, 24]] {
        // A field that varies along every axis, however thin (the smooth field is near 0 in a
        // slab of two voxels).
        let data: Vec<u16> = (0..dims.iter().product::<usize>())
            .map(|n| ((n % dims[0]) * 53 + (n / dims[0] % dims[1]) * 29 + (n / (dims[0] * dims[1])) * 41) as u16 % 1000)
            .collect();
        let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
        let mut mip = property(1000.0);
        mip.blend = BlendMode::MaximumIntensity;
        same_bits(&format!("u16 MIP {dims:?}"), &volume, &mip, wgpu::TextureFormat::Rgba16Uint);
    }
}

#[test]
fn auto_packs_on_the_software_adapter() {
    let mut renderer = gpu_or_skip!();
    let dims = [20, 18, 16];
    let data = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    renderer.render(&volume, &property(1000.0), &settings(&volume, 16)).expect("render");
    assert!(renderer.context().adapter().is_software);
    assert_eq!(renderer.cached_volumes()[0].1, wgpu::TextureFormat::Rgba16Uint);
    renderer.set_packing(Packing::Never);
    renderer.render(&volume, &property(1000.0), &settings(&volume, 16)).expect("render");
    assert_eq!(renderer.cached_volumes()[0].1, wgpu::TextureFormat::R16Uint, "a change of packing uploads again");
    // Auto keeps a cached volume in the form it has: its rule reads the available memory, which
    // changes between frames, so it decides once per upload, not once per frame.
    let uploads = renderer.stats().volume_uploads;
    renderer.set_packing(Packing::Auto);
    renderer.render(&volume, &property(1000.0), &settings(&volume, 16)).expect("render");
    assert_eq!(renderer.cached_volumes()[0].1, wgpu::TextureFormat::R16Uint);
    assert_eq!(renderer.stats().volume_uploads, uploads);
    renderer.forget_volumes();
    renderer.render(&volume, &property(1000.0), &settings(&volume, 16)).expect("render");
    assert_eq!(renderer.cached_volumes()[0].1, wgpu::TextureFormat::Rgba16Uint, "a new upload packs again");
}
