//! Multi-volume scenes: CPU (`voxray_cpu::render_scene`) vs GPU, with the same bounds as the
//! single-volume parity tests.

use crate::common::*;
use voxray_core::scene::{scene_bounds, Layer, Mask, Overlap, SceneOptions};
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{
    BlendMode, Camera, Classifier, ClipPlane, Grid, Interpolation, LabelTable, MissingLabel, RenderSettings, Volume,
    VolumeProperty, VoxelSlice,
};

const SIZE: usize = 64;

/// Two overlapping volumes of different types and grids, and a label field aligned with the first.
pub(crate) struct Data {
    a: Vec<u16>,
    b: Vec<f32>,
    labels: Vec<u8>,
}

const DIMS_A: [usize; 3] = [36, 34, 30];
const DIMS_B: [usize; 3] = [26, 30, 24];

pub(crate) fn data() -> Data {
    let b = field(DIMS_B, 1.0).iter().map(|v| (v * 80.0) as f32).collect();
    let mut labels = Vec::with_capacity(DIMS_A.iter().product());
    for k in 0..DIMS_A[2] {
        for j in 0..DIMS_A[1] {
            for i in 0..DIMS_A[0] {
                // A slab and a ball: the mask's labels 1 and 2.
                let ball = (i as f64 - 12.0).powi(2) + (j as f64 - 20.0).powi(2) + (k as f64 - 15.0).powi(2) < 64.0;
                labels.push(if ball {
                    2
                } else if i > 22 {
                    1
                } else {
                    0
                });
            }
        }
    }
    Data { a: u16_field(DIMS_A), b, labels }
}

fn grid_b() -> Grid {
    let mut g = Grid::new(DIMS_B);
    g.spacing = [1.2, 0.9, 1.1];
    g.origin = [14.0, 6.0, 5.0];
    let (s, c) = 25f64.to_radians().sin_cos();
    g.direction = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    g
}

fn property_b() -> VolumeProperty {
    VolumeProperty::new(Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(0.0, [0.1, 0.9, 0.4]), Node::linear(80.0, [0.9, 1.0, 0.2])], (0.0, 1.0))
            .expect("valid"),
        opacity: Piecewise::new(
            "opacity",
            vec![Node::linear(10.0, [0.0]), Node::linear(40.0, [0.2]), Node::linear(80.0, [0.5])],
            (0.0, 1.0),
        )
        .expect("valid"),
    })
}

pub(crate) fn layers<'a>(
    d: &'a Data,
    edit_a: impl FnOnce(&mut VolumeProperty),
    edit_b: impl FnOnce(&mut VolumeProperty),
) -> Vec<Layer<'a>> {
    let a = Volume::new(Grid::new(DIMS_A), VoxelSlice::U16(&d.a)).expect("a");
    let b = Volume::new(grid_b(), VoxelSlice::F32(&d.b)).expect("b");
    let mut pa = property(1000.0);
    edit_a(&mut pa);
    let mut pb = property_b();
    edit_b(&mut pb);
    vec![Layer::new(a, pa), Layer::new(b, pb)]
}

pub(crate) fn scene_settings(layers: &[Layer<'_>], azimuth: f64) -> RenderSettings {
    let mut camera = Camera::default();
    camera.reset(scene_bounds(layers).expect("bounds"), 1.0).expect("reset");
    camera.azimuth(azimuth).expect("azimuth");
    camera.elevation_orthogonal(25.0).expect("elevation");
    camera.zoom(1.2).expect("zoom");
    RenderSettings::new(SIZE, SIZE, camera)
}

fn check(name: &str, layers: &[Layer<'_>], settings: &RenderSettings, options: &SceneOptions) {
    let mut r = gpu_or_skip!();
    let cpu = voxray_cpu::render_scene(layers, settings, options, None).expect("CPU scene");
    let gpu = r.render_scene(layers, settings, options).expect("GPU scene");
    let d = diff(&cpu.rgba, &gpu.rgba);
    dump(name, cpu.width, cpu.height, &cpu.rgba, &gpu.rgba);
    eprintln!(
        "parity {name:<28} mean {:.1e} ({:.4}/255)  p99 {:.1e} ({:.4}/255)  max {:.1e}  drawn {}/{}",
        d.mean,
        d.mean * 255.0,
        d.p99,
        d.p99 * 255.0,
        d.max,
        d.drawn,
        cpu.rgba.len()
    );
    assert!(d.drawn > cpu.rgba.len() / 10, "{name}: the scene is nearly empty");
    assert!(d.mean <= MEAN_BOUND, "{name}: mean abs diff {} > 1/255 ({d:?})", d.mean);
    assert!(d.p99 <= P99_BOUND, "{name}: p99 abs diff {} > 4/255 ({d:?})", d.p99);
    assert!(d.max <= MAX_BOUND, "{name}: max abs diff {} > 32/255 ({d:?})", d.max);
}

#[test]
fn two_volumes_mixed() {
    let d = data();
    let l = layers(&d, |p| p.shading.enabled = true, |_| {});
    check("scene: 2 volumes, mix", &l, &scene_settings(&l, 30.0), &SceneOptions::default());
}

#[test]
fn two_volumes_over_classify_first_and_nearest() {
    let d = data();
    let l = layers(
        &d,
        |p| p.classify_order = voxray_core::ClassifyOrder::ClassifyFirst,
        |p| {
            p.interpolation = Interpolation::Nearest;
            p.shading.enabled = true;
        },
    );
    let options = SceneOptions { overlap: Overlap::Over, ..SceneOptions::default() };
    check("scene: 2 volumes, over", &l, &scene_settings(&l, -40.0), &options);
}

#[test]
fn composite_and_isosurface_layers() {
    let d = data();
    let l = layers(
        &d,
        |p| p.shading.enabled = true,
        |p| {
            p.blend = BlendMode::Isosurface;
            p.iso_values = vec![30.0, 60.0];
            p.shading.enabled = true;
        },
    );
    check("scene: composite + iso", &l, &scene_settings(&l, 60.0), &SceneOptions::default());
}

#[test]
fn isosurface_layers_only() {
    let d = data();
    let iso = |p: &mut VolumeProperty, v: f64| {
        p.blend = BlendMode::Isosurface;
        p.iso_values = vec![v];
        p.shading.enabled = true;
    };
    let l = layers(&d, |p| iso(p, 400.0), |p| iso(p, 45.0));
    check("scene: iso + iso", &l, &scene_settings(&l, 10.0), &SceneOptions::default());
}

#[test]
fn masks_crops_and_planes() {
    let d = data();
    let mut l = layers(&d, |p| p.shading.enabled = true, |_| {});
    let labels = Volume::new(Grid::new(DIMS_A), VoxelSlice::U8(&d.labels)).expect("labels");
    let table = LabelTable::new(vec![(1, [1.0, 0.2, 0.2, 0.3]), (2, [0.2, 0.3, 1.0, 0.6])], MissingLabel::Hidden).expect("table");
    let mut hidden = Layer::new(labels, VolumeProperty::new(Classifier::Labels(table)));
    hidden.visible = false;
    l.push(hidden);
    // Layer 0 is hidden inside the ball (label 2); layer 1 shows only where the slab is (label 1).
    l[0].mask = Some(Mask { layer: 2, labels: vec![2], show_inside: false });
    l[1].mask = Some(Mask { layer: 2, labels: vec![1], show_inside: true });
    l[0].crop = Some([2.0, 33.0, 1.5, 32.0, 3.0, 28.0]);
    l[1].clip_planes = vec![ClipPlane { origin: [20.0, 15.0, 15.0], normal: [0.2, 1.0, 0.1] }];
    let options = SceneOptions { overlap: Overlap::Mix, world_crop: Some([-50.0, 50.0, -50.0, 50.0, 2.0, 27.0]) };
    check("scene: masks, crops, planes", &l, &scene_settings(&l, 35.0), &options);
}

#[test]
fn a_visible_label_layer_masked_by_itself_is_refused_but_by_another_works() {
    let d = data();
    let mut l = layers(&d, |_| {}, |_| {});
    let labels = Volume::new(Grid::new(DIMS_A), VoxelSlice::U8(&d.labels)).expect("labels");
    let table = LabelTable::new(vec![(1, [1.0, 0.5, 0.2, 0.4]), (2, [0.2, 0.5, 1.0, 0.9])], MissingLabel::Hidden).expect("table");
    let mut label_property = VolumeProperty::new(Classifier::Labels(table));
    label_property.classify_order = voxray_core::ClassifyOrder::ClassifyFirst;
    label_property.shading.enabled = true;
    l.push(Layer::new(labels, label_property));
    l[1].mask = Some(Mask { layer: 2, labels: vec![2], show_inside: false });
    let settings = scene_settings(&l, 20.0);
    check("scene: 3 layers, labels visible", &l, &settings, &SceneOptions::default());
    l[2].property.interpolation = Interpolation::SmoothLabels;
    check("scene: smooth label layer", &l, &settings, &SceneOptions::default());
    l[2].mask = Some(Mask { layer: 2, labels: vec![1], show_inside: true });
    if let Some(mut r) = renderer() {
        let err = r.render_scene(&l, &settings, &SceneOptions::default()).expect_err("self mask").to_string();
        let cpu = voxray_cpu::render_scene(&l, &settings, &SceneOptions::default(), None).expect_err("self mask").to_string();
        assert_eq!(err, cpu);
    }
}

#[test]
fn maximum_intensity_scene() {
    let d = data();
    let blend = BlendMode::MaximumIntensity;
    let l = layers(&d, |p| p.blend = blend, |p| p.blend = blend);
    check("scene: MIP", &l, &scene_settings(&l, 50.0), &SceneOptions::default());
}

#[test]
fn minimum_intensity_scene() {
    let d = data();
    // The fields are 0 outside their shells: low values opaque, and each layer cropped to its
    // inside, where the minimum varies.
    let low = |hi: f64, c: [f64; 3]| Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(0.0, [1.0, 1.0, 1.0]), Node::linear(hi, c)], (0.0, 1.0)).expect("valid"),
        opacity: Piecewise::new("opacity", vec![Node::linear(0.0, [1.0]), Node::linear(hi, [0.3])], (0.0, 1.0)).expect("valid"),
    };
    let blend = BlendMode::MinimumIntensity;
    let mut l = layers(
        &d,
        |p| {
            p.blend = blend;
            p.classifier = low(300.0, [0.2, 0.4, 1.0]);
        },
        |p| {
            p.blend = blend;
            p.classifier = low(25.0, [1.0, 0.3, 0.2]);
        },
    );
    l[0].crop = Some([11.0, 25.0, 10.0, 24.0, 9.0, 21.0]);
    l[1].crop = Some([8.0, 18.0, 9.0, 21.0, 7.0, 17.0]);
    check("scene: MinIP, cropped", &l, &scene_settings(&l, 50.0), &SceneOptions::default());
}

#[test]
fn average_and_additive_scenes() {
    let d = data();
    for (name, blend) in [("scene: average", BlendMode::AverageIntensity), ("scene: additive", BlendMode::Additive)] {
        let l = layers(
            &d,
            |p| {
                p.blend = blend;
                p.opacity_unit_distance = 8.0;
            },
            |p| {
                p.blend = blend;
                p.opacity_unit_distance = 8.0;
            },
        );
        check(name, &l, &scene_settings(&l, -20.0), &SceneOptions::default());
    }
}

#[test]
fn one_visible_layer_is_the_single_volume_renderer() {
    let mut r = gpu_or_skip!();
    let d = data();
    let mut l = layers(&d, |p| p.shading.enabled = true, |_| {});
    l[1].visible = false;
    l[0].crop = Some([3.0, 30.0, 2.0, 31.0, 1.0, 25.0]);
    let settings = scene_settings(&l, 15.0);
    let scene = r.render_scene(&l, &settings, &SceneOptions::default()).expect("scene");
    let mut single = settings.clone();
    single.crop = l[0].crop;
    let alone = r.render(&l[0].volume, &l[0].property, &single).expect("single");
    assert_eq!(scene, alone);
    check("scene: one visible layer", &l, &settings, &SceneOptions::default());
}

#[test]
fn scene_limits_and_errors_name_the_layer() {
    let mut r = gpu_or_skip!();
    let d = data();
    // Five float volumes do not fit the four float texture slots.
    let fields: Vec<Vec<f32>> = (0..5).map(|n| d.b.iter().map(|v| v + n as f32).collect()).collect();
    let l: Vec<Layer<'_>> =
        fields.iter().map(|f| Layer::new(Volume::new(grid_b(), VoxelSlice::F32(f)).expect("b"), property_b())).collect();
    let err = r.render_scene(&l, &scene_settings(&l, 0.0), &SceneOptions::default()).expect_err("too many").to_string();
    assert!(err.contains("at most 4") && err.contains("layer 4"), "{err}");
    // A bad property is reported with its layer, as on the CPU.
    let mut l = layers(&d, |_| {}, |p| p.opacity_unit_distance = -1.0);
    l[0].visible = true;
    let settings = scene_settings(&l, 0.0);
    let gpu = r.render_scene(&l, &settings, &SceneOptions::default()).expect_err("bad").to_string();
    let cpu = voxray_cpu::render_scene(&l, &settings, &SceneOptions::default(), None).expect_err("bad").to_string();
    assert_eq!(gpu, cpu);
    // Mixing a projection with a composite layer is the core's error.
    let l = layers(&d, |_| {}, |p| p.blend = BlendMode::MaximumIntensity);
    let gpu = r.render_scene(&l, &settings, &SceneOptions::default()).expect_err("families").to_string();
    let cpu = voxray_cpu::render_scene(&l, &settings, &SceneOptions::default(), None).expect_err("families").to_string();
    assert_eq!(gpu, cpu);
}

#[test]
fn a_scene_re_uploads_nothing_when_only_the_camera_moves() {
    let mut r = gpu_or_skip!();
    let d = data();
    let mut l = layers(&d, |_| {}, |_| {});
    let labels = Volume::new(Grid::new(DIMS_A), VoxelSlice::U8(&d.labels)).expect("labels");
    let mut hidden =
        Layer::new(labels, VolumeProperty::new(Classifier::Labels(LabelTable::new(vec![], MissingLabel::Hidden).expect("t"))));
    hidden.visible = false;
    l.push(hidden);
    l[0].mask = Some(Mask { layer: 2, labels: vec![2], show_inside: false });
    r.render_scene(&l, &scene_settings(&l, 0.0), &SceneOptions::default()).expect("first");
    let s = r.stats();
    // Three volumes and one mask; three tables.
    assert_eq!((s.volume_uploads, s.table_uploads), (4, 3), "{s:?}");
    r.render_scene(&l, &scene_settings(&l, 30.0), &SceneOptions::default()).expect("second");
    assert_eq!((r.stats().volume_uploads, r.stats().table_uploads), (4, 3));
}
