//! Multi-volume scenes against analytic truth and against the single-volume renderer.

use voxray_core::render::serial_pixels;
use voxray_core::scene::{mix, with_general_scene_renderer, Mask, Overlap, SceneOptions};
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{
    BlendMode, Camera, Classifier, ClassifyOrder, Grid, Interpolation, Layer, RenderSettings, Volume, VolumeProperty, VoxelSlice,
};

/// A smooth field on an n³ grid: a Gaussian blob off-centre plus a gentle gradient.
fn blob(n: usize) -> Vec<f32> {
    let c = (n as f32 - 1.0) * 0.45;
    let mut out = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (x, y, z) = (i as f32 - c, j as f32 - c * 1.1, k as f32 - c * 0.9);
                let r2 = (x * x + y * y + z * z) / (n as f32 * n as f32 * 0.06);
                out.push(1000.0 * (-r2).exp() + 2.0 * i as f32);
            }
        }
    }
    out
}

fn ramp_property(lo: f64, hi: f64, max_opacity: f64) -> VolumeProperty {
    VolumeProperty::new(Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(lo, [0.1, 0.2, 0.9]), Node::linear(hi, [1.0, 0.8, 0.1])], (0.0, 1.0))
            .expect("valid"),
        opacity: Piecewise::new("opacity", vec![Node::linear(lo, [0.0]), Node::linear(hi, [max_opacity])], (0.0, 1.0))
            .expect("valid"),
    })
}

fn flat_property(rgb: [f64; 3], opacity: f64) -> VolumeProperty {
    VolumeProperty::new(Classifier::Continuous {
        color: Piecewise::new("color", vec![Node::linear(0.0, rgb)], (0.0, 1.0)).expect("valid"),
        opacity: Piecewise::new("opacity", vec![Node::linear(0.0, [opacity])], (0.0, 1.0)).expect("valid"),
    })
}

fn orbit_camera(bounds: [f64; 6]) -> Camera {
    let mut camera = Camera::default();
    camera.reset(bounds, 1.0).expect("reset");
    camera.azimuth(30.0).expect("azimuth");
    camera.elevation_orthogonal(20.0).expect("elevation");
    camera
}

/// Parallel camera looking down -z at the box `[0, w]² x [z0, z1]`, one pixel per world unit.
fn down_camera(w: f64, z_top: f64, pixels: usize) -> Camera {
    let c = w / 2.0;
    Camera {
        position: [c, c, z_top + 100.0],
        focal_point: [c, c, 0.0],
        view_up: [0.0, 1.0, 0.0],
        view_angle_deg: 30.0,
        parallel_projection: true,
        parallel_scale: pixels as f64 / 2.0,
    }
}

fn render(layers: &[Layer<'_>], settings: &RenderSettings, options: &SceneOptions) -> Vec<[f32; 4]> {
    voxray_cpu::render_scene(layers, settings, options, Some(2)).expect("render").rgba
}

fn mean_abs_diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(p, q)| (0..4).map(|c| (p[c] - q[c]).abs()).sum::<f32>()).sum::<f32>() / (4 * a.len()) as f32
}

fn max_abs_diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    a.iter().zip(b).flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs())).fold(0.0, f32::max)
}

fn all_properties() -> Vec<(String, VolumeProperty)> {
    let mut out = Vec::new();
    for blend in BlendMode::ALL {
        for (order, interp, shade) in [
            (ClassifyOrder::InterpolateFirst, Interpolation::Linear, false),
            (ClassifyOrder::ClassifyFirst, Interpolation::Linear, true),
            (ClassifyOrder::InterpolateFirst, Interpolation::Nearest, true),
        ] {
            let mut p = ramp_property(100.0, 900.0, 0.3);
            if let Classifier::Continuous { opacity, .. } = &mut p.classifier {
                // Some opacity at the lowest values too, so MinIP has something to show.
                *opacity = Piecewise::new("opacity", vec![Node::linear(0.0, [0.2]), Node::linear(900.0, [0.3])], (0.0, 1.0))
                    .expect("valid");
            }
            p.blend = blend;
            p.classify_order = order;
            p.interpolation = interp;
            p.shading.enabled = shade;
            p.iso_values = vec![300.0, 600.0];
            out.push((format!("{blend:?} {order:?} {interp:?} shade={shade}"), p));
        }
    }
    out
}

#[test]
fn one_layer_through_the_scene_integrator_is_the_single_volume_renderer() {
    let n = 24;
    let data = blob(n);
    let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::F32(&data)).expect("volume");
    let settings = RenderSettings::new(40, 36, orbit_camera(volume.grid.world_bounds()));
    for (name, property) in all_properties() {
        let single = voxray_core::render::render_serial(&volume, &property, &settings).expect("render");
        assert!(single.iter().any(|p| p[3] > 0.0), "{name}: empty test image");
        let layers = [Layer::new(volume.clone(), property.clone())];
        let general = with_general_scene_renderer(&layers, &settings, &SceneOptions::default(), serial_pixels).expect("render");
        assert_eq!(general, single, "{name}");
    }
}

/// Splits an n³ volume along x at slice `m` into two grids that share slice `m`.
fn halves(data: &[f32], n: usize, m: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let v = data[(k * n + j) * n + i];
                if i <= m {
                    a.push(v);
                }
                if i >= m {
                    b.push(v);
                }
            }
        }
    }
    (a, b)
}

#[test]
fn a_volume_cut_in_two_renders_like_the_whole() {
    let (n, m) = (28, 13);
    let data = blob(n);
    let spacing = [0.8, 1.0, 1.2];
    let mut grid = Grid::new([n, n, n]);
    grid.spacing = spacing;
    grid.origin = [-3.0, 2.0, 1.0];
    let whole = Volume::new(grid.clone(), VoxelSlice::F32(&data)).expect("volume");
    let (a, b) = halves(&data, n, m);
    let mut grid_a = grid.clone();
    grid_a.dims = [m + 1, n, n];
    let mut grid_b = grid.clone();
    grid_b.dims = [n - m, n, n];
    grid_b.origin[0] += m as f64 * spacing[0];
    let va = Volume::new(grid_a, VoxelSlice::F32(&a)).expect("a");
    let vb = Volume::new(grid_b, VoxelSlice::F32(&b)).expect("b");
    let settings = RenderSettings::new(48, 48, orbit_camera(whole.grid.world_bounds()));
    for blend in [BlendMode::Composite, BlendMode::MaximumIntensity, BlendMode::Isosurface] {
        for overlap in [Overlap::Mix, Overlap::Over] {
            let mut property = ramp_property(100.0, 900.0, 0.2);
            property.blend = blend;
            property.iso_values = vec![500.0];
            let options = SceneOptions { overlap, ..Default::default() };
            let reference = render(&[Layer::new(whole.clone(), property.clone())], &settings, &options);
            let cut = render(
                &[Layer::new(va.clone(), property.clone()), Layer::new(vb.clone(), property.clone())],
                &settings,
                &options,
            );
            let mad = mean_abs_diff(&reference, &cut);
            let max = max_abs_diff(&reference, &cut);
            // Every sample of the whole is a sample of one half at the same position. Only the two
            // samples either side of the cut differ: their segments end at the cut instead of
            // half-way between them (same total length, split differently).
            assert!(mad < 1e-4 && max < 1.0 / 255.0, "{blend:?} {overlap:?}: mean {mad}, max {max}");
        }
    }
}

#[test]
fn cut_with_a_margin_and_cropped_renders_like_the_whole_with_shading() {
    // Shading reads one voxel either side; halves that carry one voxel of margin and crop it
    // away get the same gradients as the whole.
    let (n, m) = (26, 12);
    let data = blob(n);
    let whole = Volume::new(Grid::new([n, n, n]), VoxelSlice::F32(&data)).expect("volume");
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let v = data[(k * n + j) * n + i];
                if i <= m + 1 {
                    a.push(v);
                }
                if i + 1 >= m {
                    b.push(v);
                }
            }
        }
    }
    let mut grid_a = Grid::new([m + 2, n, n]);
    grid_a.origin = [0.0; 3];
    let mut grid_b = Grid::new([n - m + 1, n, n]);
    grid_b.origin = [(m - 1) as f64, 0.0, 0.0];
    let far = 1e9;
    let mut la = Layer::new(Volume::new(grid_a, VoxelSlice::F32(&a)).expect("a"), ramp_property(100.0, 900.0, 0.3));
    la.crop = Some([0.0, m as f64, -far, far, -far, far]);
    let mut lb = Layer::new(Volume::new(grid_b, VoxelSlice::F32(&b)).expect("b"), ramp_property(100.0, 900.0, 0.3));
    lb.crop = Some([1.0, far, -far, far, -far, far]);
    let mut property = ramp_property(100.0, 900.0, 0.3);
    property.shading.enabled = true;
    la.property = property.clone();
    lb.property = property.clone();
    let settings = RenderSettings::new(48, 48, orbit_camera(whole.grid.world_bounds()));
    let options = SceneOptions::default();
    let reference = render(&[Layer::new(whole, property)], &settings, &options);
    let cut = render(&[la, lb], &settings, &options);
    let (mad, max) = (mean_abs_diff(&reference, &cut), max_abs_diff(&reference, &cut));
    assert!(mad < 1e-4 && max < 2.0 / 255.0, "mean {mad}, max {max}");
}

/// A homogeneous n³ slab of value 1 at `origin` (unit spacing).
fn slab_volume(data: &[f32], n: usize, origin: [f64; 3]) -> Volume<'_> {
    let mut grid = Grid::new([n, n, n]);
    grid.origin = origin;
    Volume::new(grid, VoxelSlice::F32(data)).expect("volume")
}

#[test]
fn identical_overlapping_layers_mix_as_doubled_extinction() {
    let n = 12;
    let data = vec![1.0f32; n * n * n];
    let volume = slab_volume(&data, n, [0.0; 3]);
    let a = 0.07;
    let settings = RenderSettings::new(8, 8, down_camera((n - 1) as f64, (n - 1) as f64, 8));
    let two = render(
        &[
            Layer::new(volume.clone(), flat_property([0.9, 0.3, 0.1], a)),
            Layer::new(volume.clone(), flat_property([0.9, 0.3, 0.1], a)),
        ],
        &settings,
        &SceneOptions::default(),
    );
    let depth = (n - 1) as f64;
    let expected = 1.0 - (1.0 - a).powf(2.0 * depth);
    let centre = two[4 * 8 + 4];
    assert!((centre[3] as f64 - expected).abs() < 1e-4, "alpha {} expected {expected}", centre[3]);
    assert!((centre[0] / centre[3] - 0.9).abs() < 1e-4 && (centre[2] / centre[3] - 0.1).abs() < 1e-4, "{centre:?}");
    // The same as one layer whose opacity is the combined 1 - (1 - a)².
    let one = render(
        &[Layer::new(volume, flat_property([0.9, 0.3, 0.1], 1.0 - (1.0 - a) * (1.0 - a)))],
        &settings,
        &SceneOptions::default(),
    );
    assert!(max_abs_diff(&one, &two) < 1e-4);
}

#[test]
fn mixed_colours_are_weighted_by_extinction_and_do_not_depend_on_order() {
    let n = 10;
    let data = vec![1.0f32; n * n * n];
    let volume = slab_volume(&data, n, [0.0; 3]);
    let (a_red, a_blue) = (0.05, 0.2);
    let red = Layer::new(volume.clone(), flat_property([1.0, 0.0, 0.0], a_red));
    let blue = Layer::new(volume.clone(), flat_property([0.0, 0.0, 1.0], a_blue));
    let settings = RenderSettings::new(8, 8, down_camera((n - 1) as f64, (n - 1) as f64, 8));
    let mixed = render(&[red.clone(), blue.clone()], &settings, &SceneOptions::default());
    let swapped = render(&[blue.clone(), red.clone()], &settings, &SceneOptions::default());
    assert!(max_abs_diff(&mixed, &swapped) < 1e-6, "mix depends on order");
    let p = mixed[4 * 8 + 4];
    let tau_ratio = ((1.0f64 - a_red).ln() / (1.0f64 - a_blue).ln()) as f32;
    assert!((p[0] / p[2] - tau_ratio).abs() < 1e-4, "red/blue {} expected {tau_ratio}", p[0] / p[2]);
    let depth = (n - 1) as f64;
    let expected = 1.0 - ((1.0 - a_red) * (1.0 - a_blue)).powf(depth);
    assert!((p[3] as f64 - expected).abs() < 1e-4);
    // "over" puts the first layer in front at every depth: order matters, and red leads.
    let over = SceneOptions { overlap: Overlap::Over, ..Default::default() };
    let red_first = render(&[red.clone(), blue.clone()], &settings, &over)[4 * 8 + 4];
    let blue_first = render(&[blue, red], &settings, &over)[4 * 8 + 4];
    assert!(red_first[0] > blue_first[0] && red_first[2] < blue_first[2], "{red_first:?} {blue_first:?}");
    assert!((red_first[3] - blue_first[3]).abs() < 1e-5, "the total opacity is the same either way");
}

#[test]
fn mix_of_one_sample_is_that_sample_and_opaque_samples_stay_finite() {
    assert_eq!(mix(&[([0.2, 0.4, 0.6], 0.3)]), ([0.2, 0.4, 0.6], 0.3));
    let (c, a) = mix(&[([1.0, 0.0, 0.0], 1.0), ([0.0, 0.0, 1.0], 0.5)]);
    assert_eq!(a, 1.0);
    assert!(c.iter().all(|v| v.is_finite()) && c[0] > 0.9, "{c:?}");
}

#[test]
fn disjoint_layers_equal_the_depth_ordered_composite_of_each_alone() {
    let n = 10;
    let data = blob(n);
    // Two blobs one above the other along the view axis, 4 units apart; the parallel camera's rays
    // enter both on the same sample grid.
    let top = slab_volume(&data, n, [0.0, 0.0, 13.0]);
    let bottom = slab_volume(&data, n, [0.0, 0.0, 0.0]);
    let settings = RenderSettings::new(12, 12, down_camera((n - 1) as f64, 22.0, 12));
    let options = SceneOptions::default();
    let mut property = ramp_property(0.0, 600.0, 0.4);
    property.shading.enabled = true;
    let both =
        render(&[Layer::new(bottom.clone(), property.clone()), Layer::new(top.clone(), property.clone())], &settings, &options);
    let front = render(&[Layer::new(top, property.clone())], &settings, &options);
    let back = render(&[Layer::new(bottom, property)], &settings, &options);
    let composite: Vec<[f32; 4]> =
        front.iter().zip(&back).map(|(f, b)| std::array::from_fn(|c| f[c] + (1.0 - f[3]) * b[c])).collect();
    assert!(both.iter().any(|p| p[3] > 0.1));
    assert!(max_abs_diff(&both, &composite) < 1e-5, "max {}", max_abs_diff(&both, &composite));
}

#[test]
fn mip_across_layers_is_the_max_of_each_layers_mip() {
    let n = 12;
    let d1 = blob(n);
    let d2: Vec<f32> = blob(n).iter().rev().copied().collect();
    let v1 = slab_volume(&d1, n, [0.0; 3]);
    let v2 = slab_volume(&d2, n, [3.0, 0.0, 0.0]);
    let settings = RenderSettings::new(16, 16, down_camera(14.0, 11.0, 16));
    let options = SceneOptions::default();
    for blend in [BlendMode::MaximumIntensity, BlendMode::MinimumIntensity] {
        let mut p1 = ramp_property(0.0, 1000.0, 1.0);
        p1.blend = blend;
        let mut p2 = flat_property([0.2, 0.9, 0.4], 1.0);
        p2.classifier = ramp_property(0.0, 800.0, 0.8).classifier;
        p2.blend = blend;
        let both = render(&[Layer::new(v1.clone(), p1.clone()), Layer::new(v2.clone(), p2.clone())], &settings, &options);
        let r1 = render(&[Layer::new(v1.clone(), p1)], &settings, &options);
        let r2 = render(&[Layer::new(v2.clone(), p2)], &settings, &options);
        let max = blend == BlendMode::MaximumIntensity;
        for (i, p) in both.iter().enumerate() {
            let (a, b) = (r1[i], r2[i]);
            let luminance = |p: [f32; 4]| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
            // Pixel centres: x from 0.5 to 15.5 world units; layer 1 covers [0, 11], layer 2 [3, 14].
            let x = (i % 16) as f32 + 0.5 - 1.0;
            let (in_1, in_2) = ((0.0..=11.0).contains(&x), (3.0..=14.0).contains(&x));
            let expected = match (in_1, in_2) {
                (true, true) => {
                    let second = if max { luminance(b) > luminance(a) } else { luminance(b) < luminance(a) };
                    if second {
                        b
                    } else {
                        a
                    }
                }
                (true, false) => a,
                (false, true) => b,
                (false, false) => [0.0; 4],
            };
            for c in 0..4 {
                assert!((p[c] - expected[c]).abs() < 1e-6, "{blend:?} pixel {i}: {p:?} expected {expected:?}");
            }
        }
    }
}

#[test]
fn moving_a_volume_equals_moving_the_camera_by_the_inverse() {
    let n = 20;
    let data = blob(n);
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let world_from_volume = [[c, -s, 0.0, 5.0], [s, c, 0.0, -2.0], [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]];
    let mut grid = Grid::new([n, n, n]);
    grid.world_from_volume = world_from_volume;
    let moved = Volume::new(grid, VoxelSlice::F32(&data)).expect("moved");
    let still = Volume::new(Grid::new([n, n, n]), VoxelSlice::F32(&data)).expect("still");
    let camera = orbit_camera(still.grid.world_bounds());
    let inverse = voxray_core::math::inverse_affine(&world_from_volume).expect("invertible");
    let map = |p| voxray_core::math::transform_point(&inverse, p);
    let moved_camera = Camera {
        position: voxray_core::math::transform_point(&world_from_volume, camera.position),
        focal_point: voxray_core::math::transform_point(&world_from_volume, camera.focal_point),
        view_up: voxray_core::math::transform_vector(&world_from_volume, camera.view_up),
        ..camera.clone()
    };
    let _ = map;
    let mut property = ramp_property(100.0, 900.0, 0.3);
    property.shading.enabled = true;
    let options = SceneOptions::default();
    let a = render(&[Layer::new(moved, property.clone())], &RenderSettings::new(40, 40, moved_camera), &options);
    let b = render(&[Layer::new(still, property)], &RenderSettings::new(40, 40, camera), &options);
    assert!(b.iter().any(|p| p[3] > 0.1));
    assert!(max_abs_diff(&a, &b) < 1e-3, "max {}", max_abs_diff(&a, &b));
}

#[test]
fn a_label_mask_hides_exactly_its_region() {
    let n = 16;
    let data = vec![500.0f32; n * n * n];
    let volume = slab_volume(&data, n, [0.0; 3]);
    // Label 2 on the half x < 7.5 (voxels 0..=7), label 1 elsewhere.
    let labels: Vec<u8> = (0..n * n * n).map(|v| if v % n < 8 { 2 } else { 1 }).collect();
    let mask_volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::U8(&labels)).expect("mask");
    let settings = RenderSettings::new(15, 15, down_camera(15.0, 15.0, 15));
    let property = flat_property([1.0, 1.0, 1.0], 0.2);
    let mut mask_layer = Layer::new(mask_volume, flat_property([1.0, 0.0, 0.0], 1.0));
    mask_layer.visible = false;
    for show_inside in [false, true] {
        let mut shown = Layer::new(volume.clone(), property.clone());
        shown.mask = Some(Mask { layer: 1, labels: vec![2], show_inside });
        let image = render(&[shown, mask_layer.clone()], &settings, &SceneOptions::default());
        for (i, p) in image.iter().enumerate() {
            let x = (i % 15) as f64 + 0.5;
            let in_label_2 = x < 7.5;
            let hidden = in_label_2 != show_inside;
            assert_eq!(p[3] == 0.0, hidden, "show_inside={show_inside} pixel x={x}: {p:?}");
        }
    }
}

#[test]
fn scenes_are_the_same_bytes_for_any_thread_count_and_with_or_without_skipping() {
    let n = 30;
    let data = blob(n);
    let mut sparse = blob(n);
    for v in sparse.iter_mut() {
        if *v < 400.0 {
            *v = 0.0;
        }
    }
    let a = slab_volume(&data, n, [0.0; 3]);
    let b = slab_volume(&sparse, n, [6.0, 4.0, -3.0]);
    let mut iso = ramp_property(100.0, 900.0, 0.8);
    iso.blend = BlendMode::Isosurface;
    iso.iso_values = vec![700.0];
    iso.shading.enabled = true;
    let mut classify_first = ramp_property(450.0, 900.0, 0.5);
    classify_first.classify_order = ClassifyOrder::ClassifyFirst;
    let layers = [
        Layer::new(a.clone(), ramp_property(300.0, 900.0, 0.2)),
        Layer::new(b.clone(), classify_first),
        Layer::new(b.clone(), iso),
    ];
    let bounds = voxray_core::scene::scene_bounds(&layers).expect("bounds");
    let settings = RenderSettings::new(40, 40, orbit_camera(bounds));
    for overlap in [Overlap::Mix, Overlap::Over] {
        let options = SceneOptions { overlap, ..Default::default() };
        let reference = voxray_cpu::render_scene(&layers, &settings, &options, Some(1)).expect("render");
        assert!(reference.rgba.iter().filter(|p| p[3] > 0.2).count() > 100);
        assert_eq!(voxray_core::scene::render_scene_serial(&layers, &settings, &options).expect("serial"), reference.rgba);
        assert_eq!(voxray_cpu::render_scene(&layers, &settings, &options, Some(3)).expect("render"), reference);
        let mut no_skip = settings.clone();
        no_skip.empty_space_skipping = false;
        assert_eq!(voxray_cpu::render_scene(&layers, &no_skip, &options, Some(2)).expect("render"), reference, "{overlap:?}");
    }
}

#[test]
fn bad_scenes_name_the_layer() {
    let data = vec![0.0f32; 27];
    let v = slab_volume(&data, 3, [0.0; 3]);
    let settings = RenderSettings::new(4, 4, down_camera(2.0, 2.0, 4));
    let options = SceneOptions::default();
    let err = |layers: &[Layer<'_>]| voxray_cpu::render_scene(layers, &settings, &options, Some(1)).unwrap_err().to_string();
    assert!(err(&[]).contains("at least one volume"));
    let mut mip = flat_property([1.0; 3], 1.0);
    mip.blend = BlendMode::MaximumIntensity;
    let e = err(&[Layer::new(v.clone(), flat_property([1.0; 3], 1.0)), Layer::new(v.clone(), mip)]);
    assert!(e.contains("layers[1].blend") && e.contains("mip"), "{e}");
    let mut masked = Layer::new(v.clone(), flat_property([1.0; 3], 1.0));
    masked.mask = Some(Mask { layer: 5, labels: vec![1], show_inside: true });
    assert!(err(&[masked.clone()]).contains("layers[0].mask"));
    masked.mask = Some(Mask { layer: 0, labels: vec![1], show_inside: true });
    assert!(err(&[masked]).contains("cannot mask itself"));
    let mut hidden = Layer::new(v.clone(), flat_property([1.0; 3], 1.0));
    hidden.visible = false;
    assert!(err(&[hidden]).contains("hidden"));
    let mut bad = flat_property([1.0; 3], 1.0);
    bad.opacity_unit_distance = -1.0;
    let e = err(&[Layer::new(v.clone(), flat_property([1.0; 3], 1.0)), Layer::new(v, bad)]);
    assert!(e.contains("layers[1].opacity_unit_distance"), "{e}");
}
