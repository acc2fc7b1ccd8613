//! Empty-space skipping on the GPU gives the same bits as marching every sample: composite
//! (interpolate- and classify-first, nearest, shaded, cropped and clipped), additive, MIP, MinIP,
//! a label field, and scenes of several layers. Each case also checks that skipping had
//! something to skip (blocks marked transparent, or bounds uploaded for MIP/MinIP), so the
//! equality is not that of two identical paths.

use crate::common::*;
use crate::scenes::{data, layers, scene_settings};
use voxray_core::scene::{Layer, SceneOptions};
use voxray_core::{
    BlendMode, ClassifyOrder, ClipPlane, Grid, Interpolation, LabelTable, MissingLabel, RenderSettings, Volume, VolumeProperty,
    VoxelSlice,
};
use voxray_gpu::GpuRenderer;

fn bits(rgba: &[[f32; 4]]) -> Vec<[u32; 4]> {
    rgba.iter().map(|p| p.map(f32::to_bits)).collect()
}

/// Renders with and without skipping; the same bits, something drawn, and something skipped.
fn same_bits(name: &str, r: &mut GpuRenderer, render: impl Fn(&mut GpuRenderer, bool) -> voxray_gpu::Image, transparent: bool) {
    let before = r.stats();
    let skipped = render(r, true);
    let after = r.stats();
    let marched = render(r, false);
    let drawn = marched.rgba.iter().filter(|p| p[3] > 0.0).count();
    eprintln!(
        "skipping {name:<34} drawn {drawn}/{}  hidden blocks {}  skip bytes {}",
        marched.rgba.len(),
        after.skip_hidden_blocks,
        after.skip_bytes - before.skip_bytes
    );
    assert!(drawn > marched.rgba.len() / 20, "{name}: nearly nothing drawn");
    assert!(after.skip_uploads > before.skip_uploads || after.skip_bytes > 0, "{name}: no skip data");
    if transparent {
        assert!(after.skip_hidden_blocks > 0, "{name}: no block to skip");
    }
    let (a, b) = (bits(&skipped.rgba), bits(&marched.rgba));
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert_eq!(differ, 0, "{name}: {differ} pixels differ with and without skipping");
}

fn single(name: &str, r: &mut GpuRenderer, volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings) {
    let transparent = matches!(property.blend, BlendMode::Composite | BlendMode::Additive);
    same_bits(
        name,
        r,
        |r, skip| {
            let mut s = settings.clone();
            s.empty_space_skipping = skip;
            r.render(volume, property, &s).expect("render")
        },
        transparent,
    );
}

#[test]
fn one_volume_in_every_skipping_mode() {
    let mut r = gpu_or_skip!();
    let dims = [48, 44, 40];
    let voxels = u16_field(dims);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U16(&voxels)).expect("volume");
    let settings = settings(&volume, 64);
    let mut p = property(1000.0);
    p.shading.enabled = true;
    single("composite, shaded", &mut r, &volume, &p, &settings);
    p.classify_order = ClassifyOrder::ClassifyFirst;
    single("composite, classify-first", &mut r, &volume, &p, &settings);
    p.classify_order = ClassifyOrder::InterpolateFirst;
    p.interpolation = Interpolation::Nearest;
    single("composite, nearest", &mut r, &volume, &p, &settings);
    p.interpolation = Interpolation::Linear;
    let mut clipped = settings.clone();
    clipped.crop = Some([3.0, 40.0, 2.0, 41.0, 5.0, 36.0]);
    clipped.clip_planes = vec![ClipPlane { origin: [20.0, 18.0, 16.0], normal: [1.0, 0.4, -0.2] }];
    single("composite, cropped and clipped", &mut r, &volume, &p, &clipped);
    // MinIP of the field itself would find the empty corners everywhere: it gets the field
    // upside down (high outside, low in the shell and the blob).
    let inverted: Vec<u16> = voxels.iter().map(|&v| 1000 - v.min(1000)).collect();
    let upside_down = Volume::new(Grid::new(dims), VoxelSlice::U16(&inverted)).expect("volume");
    for (blend, volume) in
        [(BlendMode::Additive, &volume), (BlendMode::MaximumIntensity, &volume), (BlendMode::MinimumIntensity, &upside_down)]
    {
        let mut q = property(1000.0);
        q.blend = blend;
        single(&format!("{blend:?}"), &mut r, volume, &q, &settings);
        q.interpolation = Interpolation::Nearest;
        single(&format!("{blend:?}, nearest"), &mut r, volume, &q, &settings);
    }
}

#[test]
fn a_label_field() {
    let mut r = gpu_or_skip!();
    let dims = [40, 36, 32];
    let mut labels = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let d = |c: [f64; 3]| (i as f64 - c[0]).powi(2) + (j as f64 - c[1]).powi(2) + (k as f64 - c[2]).powi(2);
                labels.push(if d([14.0, 15.0, 12.0]) < 49.0 {
                    3
                } else if d([26.0, 20.0, 18.0]) < 36.0 {
                    5
                } else if i > 33 {
                    7
                } else {
                    0
                });
            }
        }
    }
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&labels)).expect("labels");
    // Label 7 is hidden, so its slab is skipped as well as the background.
    let table = LabelTable::new(
        vec![(3, [0.9, 0.3, 0.2, 0.5]), (5, [0.2, 0.8, 0.3, 0.3]), (7, [0.2, 0.2, 0.9, 0.0])],
        MissingLabel::Hidden,
    )
    .expect("table");
    let mut p = VolumeProperty::new(voxray_core::Classifier::Labels(table));
    p.classify_order = ClassifyOrder::ClassifyFirst;
    p.shading.enabled = true;
    let settings = settings(&volume, 64);
    single("labels, classify-first, shaded", &mut r, &volume, &p, &settings);
    p.interpolation = Interpolation::Nearest;
    single("labels, nearest", &mut r, &volume, &p, &settings);
}

#[test]
fn scenes_of_several_layers() {
    let mut r = gpu_or_skip!();
    let d = data();
    let scene = |r: &mut GpuRenderer, l: &[Layer<'_>], settings: &RenderSettings, skip: bool| {
        let mut s = settings.clone();
        s.empty_space_skipping = skip;
        r.render_scene(l, &s, &SceneOptions::default()).expect("scene")
    };
    let l = layers(&d, |p| p.shading.enabled = true, |_| {});
    let s = scene_settings(&l, 30.0);
    same_bits("scene: 2 volumes, mix", &mut r, |r, skip| scene(r, &l, &s, skip), true);
    let l = layers(&d, |p| p.blend = BlendMode::MaximumIntensity, |p| p.blend = BlendMode::MaximumIntensity);
    let s = scene_settings(&l, -50.0);
    same_bits("scene: 2 volumes, MIP", &mut r, |r, skip| scene(r, &l, &s, skip), false);
}
