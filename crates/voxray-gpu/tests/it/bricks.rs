//! Bricked volumes (`bricks.rs`, `shaders/voxel_bricks.wgsl`): with bricking forced on small
//! volumes, the image is the same bits as the same volume in one texture, for every sampling
//! path that fetches voxels (trilinear, nearest, shaded gradients, MIP, label fields), and within
//! the CPU parity bounds; volumes whose pool does not fit the limit are refused with the limit
//! named.

use crate::common::*;
use voxray_core::{
    BlendMode, Classifier, ClassifyOrder, Grid, Interpolation, RenderSettings, Volume, VolumeProperty, VoxelSlice,
};
use voxray_gpu::{AdapterChoice, Bricking, GpuContext, GpuRenderer};

const SIZE: usize = 32;

/// Bricks of `brick` voxels for any volume longer than `max` along an axis.
fn forced(max: u32, brick: Option<u32>) -> Bricking {
    Bricking { max_volume_voxels: Some(max), brick_voxels: brick }
}

/// Renders `volume` bricked (`bricking`) and as one texture: the same bits (with `cpu_parity`,
/// the bricked one within the CPU parity bounds too; the same bits imply it, the parity suite
/// bounds the one-texture image), and the volume in the pool as `bricks` bricks of `brick`³, of
/// which at least `min_constant` hold one value (no pool slot).
fn same_bits(
    name: &str,
    volume: &Volume<'_>,
    property: &VolumeProperty,
    settings: &RenderSettings,
    bricking: Bricking,
    expect: ([u32; 3], u32, usize),
    cpu_parity: bool,
) {
    let mut whole = gpu_or_skip!();
    let mut bricked = gpu_or_skip!();
    bricked.set_bricking(bricking);
    let in_pool = bricked.render(volume, property, settings).expect("bricked render");
    if cpu_parity {
        let cpu = voxray_cpu::render(volume, property, settings, None).expect("CPU render");
        let d = diff(&cpu.rgba, &in_pool.rgba);
        eprintln!("parity {name:<28} mean {:.4}/255  p99 {:.4}/255  max {:.4}/255", d.mean * 255.0, d.p99 * 255.0, d.max * 255.0);
        assert!(d.drawn > cpu.rgba.len() / 10, "{name}: nearly empty ({d:?})");
        assert!(d.mean <= MEAN_BOUND && d.p99 <= P99_BOUND && d.max <= MAX_BOUND, "{name}: {d:?}");
    }
    let in_texture = whole.render(volume, property, settings).expect("render");
    assert!(whole.bricked_volumes().is_empty(), "{name}: the default renderer bricked a small volume");
    let info = bricked.bricked_volumes();
    assert_eq!(info.len(), 1, "{name}: {info:?}");
    let (bricks, brick, min_constant) = expect;
    assert_eq!((info[0].bricks, info[0].brick_voxels), (bricks, brick), "{name}: {info:?}");
    assert_eq!(info[0].resident + info[0].constant, bricks.iter().product::<u32>() as usize);
    assert!(info[0].constant >= min_constant, "{name}: {info:?}");
    let differing = in_pool.rgba.iter().zip(&in_texture.rgba).filter(|(a, b)| a.map(f32::to_bits) != b.map(f32::to_bits)).count();
    assert_eq!(differing, 0, "{name}: {differing} pixels differ between the bricked and the whole volume");
}

/// The parity suite's smooth field, 40 x 44 x 34, in a volume padded with zeros to 56 along x
/// (so that the bricks past x = 40 hold one value).
fn padded_field() -> (Vec<u16>, [usize; 3]) {
    let inner = [40, 44, 34];
    let field = u16_field(inner);
    let dims = [56, 44, 34];
    let mut data = vec![0u16; dims.iter().product()];
    for k in 0..inner[2] {
        for j in 0..inner[1] {
            let src = (k * inner[1] + j) * inner[0];
            let dst = (k * dims[1] + j) * dims[0];
            data[dst..dst + inner[0]].copy_from_slice(&field[src..src + inner[0]]);
        }
    }
    (data, dims)
}

fn run(name: &str, cpu_parity: bool, edit: impl FnOnce(&mut VolumeProperty)) {
    let (data, dims) = padded_field();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let mut property = property(1000.0);
    edit(&mut property);
    // 56 x 44 x 34 in bricks of 16: 4 x 3 x 3, the last column (x 48..56) all zeros.
    same_bits(name, &volume, &property, &settings(&volume, SIZE), forced(32, Some(16)), ([4, 3, 3], 16, 9), cpu_parity);
}

#[test]
fn bricked_composite_shaded() {
    run("bricked composite shaded", true, |p| p.shading.enabled = true);
}

#[test]
fn bricked_composite_nearest_shaded_classify_first() {
    run("bricked nearest shaded", false, |p| {
        p.interpolation = Interpolation::Nearest;
        p.classify_order = ClassifyOrder::ClassifyFirst;
        p.shading.enabled = true;
    });
}

#[test]
fn bricked_maximum_intensity() {
    run("bricked MIP", false, |p| p.blend = BlendMode::MaximumIntensity);
}

#[test]
fn bricked_label_field_shaded() {
    let dims = [36, 34, 30];
    let data: Vec<u8> = (0..dims.iter().product::<usize>())
        .map(|n| {
            let p = [n % 36, n / 36 % 34, n / (36 * 34)].map(|i| i as f64);
            let r = ((p[0] - 17.5).powi(2) + (p[1] - 16.5).powi(2) + (p[2] - 14.5).powi(2)).sqrt();
            match r {
                r if r < 5.0 => 3,
                r if r < 9.0 && p[2] > 12.0 => 2,
                r if r < 12.0 => 1,
                _ => 0,
            }
        })
        .collect();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    let table = voxray_core::LabelTable::new(
        vec![(0, [0.0; 4]), (1, [0.9, 0.8, 0.7, 0.08]), (2, [0.8, 0.2, 0.2, 0.35]), (3, [0.2, 0.9, 0.3, 1.0])],
        voxray_core::MissingLabel::Hidden,
    )
    .expect("table");
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.shading.enabled = true;
    // Bricks of 8: 5 x 5 x 4, the corners outside the radius-12 ball all background.
    same_bits("bricked labels", &volume, &property, &settings(&volume, SIZE), forced(16, Some(8)), ([5, 5, 4], 8, 8), true);
}

#[test]
fn a_volume_past_the_limit_along_one_axis_takes_the_largest_brick_that_fits() {
    // 72 voxels along x past a limit of 64, in the default edges' largest brick (64): 2 x 1 x 1
    // bricks. (uint16, as the other cases: each texel kind is a pipeline to compile.)
    let dims = [72, 30, 26];
    let data = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let property = property(1000.0);
    same_bits("bricked along x", &volume, &property, &settings(&volume, SIZE), forced(64, None), ([2, 1, 1], 64, 0), false);
}

#[test]
fn a_pool_past_the_device_limit_is_refused_with_the_limit_named() {
    let Some(shared) = context() else { return };
    let dims = [12, 12, 12];
    let data = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&data)).expect("volume");
    let mut r = GpuRenderer::new(shared);
    r.set_bricking(forced(8, Some(6)));
    let e = r.preload(&volume).expect_err("a brick edge of 6").to_string();
    assert!(e.contains("brick_voxels") && e.contains("power of two"), "{e}");
    // On a device whose 3D textures stop at 8 texels, 12^3 voxels cannot fit any pool (at most
    // 512 texels); a 12 x 4 x 4 volume fits in bricks of 4 (3 x 1 x 1, in a pool of 2 x 2 x 1
    // slots: one slot of 8 texels would not hold two).
    let small = GpuContext::with_limits(AdapterChoice::Software, |l| l.max_texture_dimension_3d = 8).expect("device");
    let mut r = GpuRenderer::new(std::sync::Arc::new(small));
    let e = r.preload(&volume).expect_err("12^3 past a limit of 8").to_string();
    assert!(e.contains("max_texture_dimension_3d = 8") && e.contains("axis 0 has 12 voxels") && e.contains("brick pool"), "{e}");
    let long = [12, 4, 4];
    let data = u16_field(long);
    let volume = Volume::new(Grid::new(long), VoxelSlice::U16(&data)).expect("volume");
    r.preload(&volume).expect("12 x 4 x 4 bricked");
    let info = r.bricked_volumes();
    assert_eq!((info[0].bricks, info[0].brick_voxels, info[0].pool_texels), ([3, 1, 1], 4, [8, 8, 4]), "{info:?}");
}

#[test]
fn a_scene_with_a_bricked_volume_is_refused() {
    // Scenes bind their layers' textures without page tables: refused (`auto` draws it on the CPU).
    let mut r = gpu_or_skip!();
    r.set_bricking(forced(32, Some(16)));
    let d = crate::scenes::data();
    let layers = crate::scenes::layers(&d, |_| {}, |_| {});
    let settings = crate::scenes::scene_settings(&layers, 30.0);
    let e = r.render_scene(&layers, &settings, &Default::default()).expect_err("a bricked layer").to_string();
    assert!(e.contains("bricked") && e.contains("scenes of several volumes") && e.contains("[36, 34, 30]"), "{e}");
}
