//! CPU-vs-GPU parity: every blend mode, both classify orders, nearest, shading, gradient
//! opacity, clipping, cropping, label fields and oriented grids. Each test prints its numbers
//! (`-- --nocapture`) and asserts mean ≤ 1/255 and p99 ≤ 4/255 over RGBA.

use crate::common::*;
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{
    BlendMode, Classifier, ClassifyOrder, ClipPlane, Grid, Interpolation, LabelTable, MissingLabel, Volume, VolumeProperty,
    VoxelSlice,
};

const N: usize = 40;
const SIZE: usize = 72;

fn scene() -> (Vec<u16>, Grid) {
    let dims = [N, N + 4, N - 6];
    (u16_field(dims), Grid::new(dims))
}

fn run(name: &str, edit: impl FnOnce(&mut VolumeProperty, &mut voxray_core::RenderSettings)) {
    let mut r = gpu_or_skip!();
    let (data, grid) = scene();
    let volume = Volume::new(grid, VoxelSlice::U16(&data)).expect("volume");
    let mut property = property(1000.0);
    let mut settings = settings(&volume, SIZE);
    edit(&mut property, &mut settings);
    check_parity(name, &mut r, &volume, &property, &settings);
}

#[test]
fn composite_interpolate_first() {
    run("composite interpolate-first", |_, _| {});
}

#[test]
fn composite_classify_first() {
    run("composite classify-first", |p, _| p.classify_order = ClassifyOrder::ClassifyFirst);
}

#[test]
fn composite_classify_first_shaded() {
    run("classify-first shaded", |p, _| {
        p.classify_order = ClassifyOrder::ClassifyFirst;
        p.shading.enabled = true;
    });
}

#[test]
fn composite_nearest() {
    run("composite nearest", |p, _| p.interpolation = Interpolation::Nearest);
}

#[test]
fn composite_nearest_shaded() {
    run("nearest shaded", |p, _| {
        p.interpolation = Interpolation::Nearest;
        p.shading.enabled = true;
    });
}

#[test]
fn composite_shaded() {
    run("composite shaded", |p, _| p.shading.enabled = true);
}

#[test]
fn composite_shaded_non_integer_specular_power() {
    run("shaded, specular power 7.5", |p, _| {
        p.shading.enabled = true;
        p.shading.specular_power = 7.5;
        p.shading.specular = 0.5;
    });
}

#[test]
fn composite_gradient_opacity() {
    run("gradient opacity", |p, _| {
        p.shading.enabled = true;
        p.gradient_opacity = Some(
            Piecewise::new(
                "gradient_opacity",
                vec![
                    Node::linear(0.0, [0.0]),
                    Node { x: 40.0, y: [0.6], midpoint: 0.3, sharpness: 0.4 },
                    Node::linear(150.0, [1.0]),
                ],
                (0.0, 1.0),
            )
            .expect("valid"),
        );
    });
}

#[test]
fn composite_step_half_voxel_and_unit_distance() {
    run("step 0.37, unit distance 2.5", |p, s| {
        p.opacity_unit_distance = 2.5;
        s.sample_distance = Some(0.37);
    });
}

#[test]
fn maximum_intensity() {
    run("MIP", |p, _| p.blend = BlendMode::MaximumIntensity);
}

#[test]
fn maximum_intensity_nearest_parallel() {
    run("MIP nearest parallel", |p, s| {
        p.blend = BlendMode::MaximumIntensity;
        p.interpolation = Interpolation::Nearest;
        s.camera.parallel_projection = true;
        s.camera.parallel_scale = 0.45 * N as f64;
    });
}

#[test]
fn minimum_intensity() {
    run("MinIP, cropped", |p, s| {
        p.blend = BlendMode::MinimumIntensity;
        // The field is 0 outside its shell: crop to the inside, where the minimum varies.
        s.crop = Some([13.0, 26.0, 14.0, 29.0, 11.0, 22.0]);
        s.camera.zoom(1.6).expect("zoom");
        p.classifier = Classifier::Continuous {
            color: Piecewise::new(
                "color",
                vec![Node::linear(0.0, [1.0, 1.0, 1.0]), Node::linear(300.0, [0.2, 0.4, 1.0])],
                (0.0, 1.0),
            )
            .expect("valid"),
            opacity: Piecewise::new("opacity", vec![Node::linear(0.0, [1.0]), Node::linear(300.0, [0.2])], (0.0, 1.0))
                .expect("valid"),
        };
    });
}

#[test]
fn average_intensity() {
    run("average", |p, _| p.blend = BlendMode::AverageIntensity);
}

#[test]
fn additive() {
    run("additive", |p, _| {
        p.blend = BlendMode::Additive;
        p.opacity_unit_distance = 6.0;
    });
}

#[test]
fn isosurface_shaded() {
    run("isosurface shaded", |p, _| {
        p.blend = BlendMode::Isosurface;
        p.iso_values = vec![700.0, 300.0];
        p.shading.enabled = true;
        p.classifier = crate::common::classifier(1000.0, 1.6);
    });
}

#[test]
fn isosurface_nearest_unshaded() {
    run("isosurface nearest", |p, _| {
        p.blend = BlendMode::Isosurface;
        p.iso_values = vec![450.0];
        p.interpolation = Interpolation::Nearest;
        p.classifier = crate::common::classifier(1000.0, 1.6);
    });
}

#[test]
fn clipping_planes() {
    run("clip planes, shaded", |p, s| {
        p.shading.enabled = true;
        let c = (N - 1) as f64 / 2.0;
        s.clip_planes = vec![
            ClipPlane { origin: [c + 3.0, c, c], normal: [-1.0, 0.2, 0.1] },
            ClipPlane { origin: [c, c - 10.0, c], normal: [0.0, 1.0, 0.0] },
        ];
    });
}

#[test]
fn clipping_plane_parallel() {
    run("clip plane, parallel", |_, s| {
        let c = (N - 1) as f64 / 2.0;
        s.camera.parallel_projection = true;
        s.camera.parallel_scale = 0.45 * N as f64;
        s.clip_planes = vec![ClipPlane { origin: [c, c, c], normal: [0.3, -0.5, 1.0] }];
    });
}

#[test]
fn crop_box() {
    run("crop, shaded", |p, s| {
        p.shading.enabled = true;
        s.crop = Some([5.3, 31.0, 2.0, 36.5, 4.0, 22.2]);
    });
}

/// A label field: nested regions, a stray id missing from the table (hashed fallback colour),
/// shaded on the classified opacity (classify-first, the label default).
fn labels() -> (Vec<u8>, [usize; 3]) {
    let dims = [36, 34, 30];
    let mut data = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [i as f64 - 17.5, j as f64 - 16.5, k as f64 - 14.5];
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let id = if r < 5.0 {
                    3
                } else if (p[0] - 6.0).abs() < 3.0 && p[1].abs() < 9.0 && p[2].abs() < 7.0 {
                    7 // not in the table: fallback colour
                } else if r < 11.0 && p[2] > -4.0 {
                    2
                } else if r < 13.5 {
                    1
                } else {
                    0
                };
                data.push(id);
            }
        }
    }
    (data, dims)
}

fn label_table() -> LabelTable {
    LabelTable::new(
        vec![(0, [0.0; 4]), (1, [0.9, 0.8, 0.7, 0.08]), (2, [0.8, 0.2, 0.2, 0.35]), (3, [0.2, 0.9, 0.3, 1.0])],
        MissingLabel::HashedColor { opacity: 0.6 },
    )
    .expect("valid")
}

#[test]
fn label_field_classify_first_shaded() {
    let mut r = gpu_or_skip!();
    let (data, dims) = labels();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    let mut property = VolumeProperty::new(Classifier::Labels(label_table()));
    property.classify_order = ClassifyOrder::ClassifyFirst;
    property.shading.enabled = true;
    let settings = settings(&volume, SIZE);
    check_parity("label field shaded", &mut r, &volume, &property, &settings);
}

#[test]
fn label_field_nearest_hidden_fallback() {
    let mut r = gpu_or_skip!();
    let (data, dims) = labels();
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    let mut table = label_table();
    table.missing = MissingLabel::Hidden;
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.interpolation = Interpolation::Nearest;
    let settings = settings(&volume, SIZE);
    check_parity("label field nearest", &mut r, &volume, &property, &settings);
}

#[test]
fn oriented_grid_with_direction_and_world_from_volume() {
    let mut r = gpu_or_skip!();
    let dims = [34, 40, 26];
    let data = u16_field(dims);
    let mut grid = Grid::new(dims);
    grid.spacing = [0.8, 0.6, 1.3];
    grid.origin = [-12.0, 5.0, 30.0];
    // A rotation about z by 30 degrees with a flipped y axis (a left-handed image direction).
    let (s, c) = 30f64.to_radians().sin_cos();
    grid.direction = [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, 1.0]];
    // The user matrix: a shear, a non-uniform scale and a translation.
    grid.world_from_volume = [[1.1, 0.2, 0.0, 4.0], [0.0, 0.9, 0.1, -3.0], [0.05, 0.0, 1.2, 10.0], [0.0, 0.0, 0.0, 1.0]];
    let volume = Volume::new(grid, VoxelSlice::U16(&data)).expect("volume");
    let mut property = property(1000.0);
    property.shading.enabled = true;
    let mut settings = settings(&volume, SIZE);
    settings.camera.zoom(1.4).expect("zoom");
    let b = volume.grid.world_bounds();
    let centre = [(b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0, (b[4] + b[5]) / 2.0];
    settings.clip_planes = vec![ClipPlane { origin: centre, normal: [0.2, 0.3, -1.0] }];
    check_parity("oriented grid, clipped", &mut r, &volume, &property, &settings);
}

/// Every voxel type through its texture format (native integers; R32Float for the rest).
#[test]
fn every_voxel_type() {
    let mut r = gpu_or_skip!();
    let dims = [30, 28, 26];
    let base = field(dims, 1.0);
    let mut property = property(100.0);
    property.shading.enabled = true;
    let u8s: Vec<u8> = base.iter().map(|v| (v * 100.0).round() as u8).collect();
    let i8s: Vec<i8> = base.iter().map(|v| (v * 100.0).round() as i8 - 20).collect();
    let u16s: Vec<u16> = base.iter().map(|v| (v * 100.0).round() as u16).collect();
    let i16s: Vec<i16> = base.iter().map(|v| (v * 100.0).round() as i16 - 40).collect();
    let u32s: Vec<u32> = base.iter().map(|v| (v * 100.0).round() as u32).collect();
    let i32s: Vec<i32> = base.iter().map(|v| (v * 100.0).round() as i32).collect();
    let f32s: Vec<f32> = base.iter().map(|v| (v * 100.0) as f32).collect();
    let f64s: Vec<f64> = base.iter().map(|v| v * 100.0).collect();
    let slices = [
        ("uint8", VoxelSlice::U8(&u8s)),
        ("int8", VoxelSlice::I8(&i8s)),
        ("uint16", VoxelSlice::U16(&u16s)),
        ("int16", VoxelSlice::I16(&i16s)),
        ("uint32", VoxelSlice::U32(&u32s)),
        ("int32", VoxelSlice::I32(&i32s)),
        ("float32", VoxelSlice::F32(&f32s)),
        ("float64", VoxelSlice::F64(&f64s)),
    ];
    for (name, slice) in slices {
        let volume = Volume::new(Grid::new(dims), slice).expect("volume");
        let settings = settings(&volume, 48);
        check_parity(&format!("voxel type {name}"), &mut r, &volume, &property, &settings);
    }
    let mut formats: Vec<String> = r.cached_volumes().iter().map(|(_, f, _)| format!("{f:?}")).collect();
    formats.sort();
    eprintln!("texture formats: {formats:?}");
}

#[test]
fn isosurface_cropped_coarse_step() {
    // A coarse step and a crop through the surfaces: hits between the cut and the first grid
    // sample come from the interval's ends (`RayCaster::iso_hits`).
    run("isosurface cropped, step 1.7", |p, s| {
        p.blend = BlendMode::Isosurface;
        p.iso_values = vec![200.0, 600.0];
        p.shading.enabled = true;
        p.classifier = crate::common::classifier(1000.0, 1.6);
        s.sample_distance = Some(1.7);
        s.crop = Some([4.0, 30.5, 3.3, 40.0, 6.6, 25.0]);
    });
}

/// The p99 bound for shaded smooth labels: the 4/255. (It was 8/255 while a sample whose
/// 4x4x4 B-spline support holds one label got its normal from the rounding noise of a zero
/// gradient; the core and the shader now both take that gradient as exactly zero.)
const SMOOTH_SHADED_P99: f64 = 4.0 / 255.0;

fn smooth_labels(edit: impl FnOnce(&mut VolumeProperty)) -> (Vec<u8>, [usize; 3], VolumeProperty) {
    let (data, dims) = labels();
    let mut property = VolumeProperty::new(Classifier::Labels(label_table()));
    property.interpolation = Interpolation::SmoothLabels;
    edit(&mut property);
    (data, dims, property)
}

#[test]
fn smooth_labels_shaded() {
    let mut r = gpu_or_skip!();
    let (data, dims, property) = smooth_labels(|p| p.shading.enabled = true);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    check_parity_within("smooth labels shaded", &mut r, &volume, &property, &settings(&volume, SIZE), SMOOTH_SHADED_P99);
}

/// Label 1 (the outer shell) shows its boundary only, label 3 its inside more than its edge; the
/// others take the property's function (an id beyond the table is ignored).
fn per_label_gradient_opacity(shade: bool) -> (Vec<u8>, [usize; 3], VolumeProperty) {
    let go =
        |y0: f64, y1: f64| Piecewise::new("go", vec![Node::linear(0.0, [y0]), Node::linear(1.0, [y1])], (0.0, 1.0)).expect("go");
    smooth_labels(|p| {
        p.shading.enabled = shade;
        if let Classifier::Labels(t) = &mut p.classifier {
            t.gradient_opacity = vec![(1, go(0.0, 1.0)), (3, go(1.0, 0.3)), (99, go(0.5, 0.5))];
        }
        p.gradient_opacity = Some(go(0.8, 1.0));
    })
}

#[test]
fn smooth_labels_with_per_label_gradient_opacity() {
    let mut r = gpu_or_skip!();
    let (data, dims, property) = per_label_gradient_opacity(false);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    check_parity("smooth labels, label GO", &mut r, &volume, &property, &settings(&volume, SIZE));
}

#[test]
fn smooth_labels_shaded_with_per_label_gradient_opacity() {
    let mut r = gpu_or_skip!();
    let (data, dims, property) = per_label_gradient_opacity(true);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    check_parity_within(
        "smooth labels, label GO, shaded",
        &mut r,
        &volume,
        &property,
        &settings(&volume, SIZE),
        SMOOTH_SHADED_P99,
    );
}

#[test]
fn smooth_labels_maximum_intensity_and_isosurface() {
    let mut r = gpu_or_skip!();
    let (data, dims, mut property) = smooth_labels(|p| p.blend = BlendMode::MaximumIntensity);
    let volume = Volume::new(Grid::new(dims), VoxelSlice::U8(&data)).expect("volume");
    check_parity("smooth labels MIP", &mut r, &volume, &property, &settings(&volume, SIZE));
    property.blend = BlendMode::Isosurface;
    property.iso_values = vec![1.5];
    property.shading.enabled = true;
    check_parity("smooth labels iso", &mut r, &volume, &property, &settings(&volume, SIZE));
}
