//! A composite ray of the block loop takes the batch after a dense one (every sample visible)
//! without testing it against the drawn cell groups. Rays that cross drawn slabs and the hidden
//! gaps between them go in and out of that state many times: the image is still the same bits
//! every way (`render_every_way`), and along an index axis the opacity is the closed form.

use voxray_core::{ClassifyOrder, Grid, Interpolation, Volume, VoxelSlice};

use crate::simd::{down_camera, oblique_camera, ramp_property, render_every_way, settings, Diffs};

/// The value of layer `k`: 0 (hidden) outside the slabs, around 200 inside, varying from layer
/// to layer (so the cells blend, and shading has gradients).
fn layer_value(k: usize) -> u8 {
    if SLABS.iter().any(|s| s.contains(&k)) {
        190 + (k * 7 % 21) as u8
    } else {
        0
    }
}

/// `n`³ voxels, layer `k` all [`layer_value`]`(k)`.
fn slabs(n: usize) -> Vec<u8> {
    (0..n).flat_map(|k| std::iter::repeat_n(layer_value(k), n * n)).collect()
}

/// `FAINT`'s opacity of value `v` (its nodes stretched over 0..255).
fn faint_opacity(v: f64) -> f64 {
    let u = v / 255.0;
    let w = FAINT.windows(2).find(|w| u <= w[1].0).expect("u <= 1");
    w[0].1 + (w[1].1 - w[0].1) * (u - w[0].0) / (w[1].0 - w[0].0)
}

/// Two drawn slabs 10 voxels thick, a hidden gap of 12 between them.
const SLABS: [std::ops::Range<usize>; 2] = [6..16, 28..38];

/// Opacity: hidden below 0.3 of the u8 range, faint above, so rays cross both slabs.
const FAINT: [(f64, f64); 4] = [(0.0, 0.0), (0.3, 0.0), (0.6, 0.02), (1.0, 0.05)];

#[test]
fn dense_batches_skip_the_group_test_without_changing_a_bit() {
    let n = 44;
    let data = slabs(n);
    let grid = Grid::new([n, n, n]);
    let volume = Volume::new(grid.clone(), VoxelSlice::U8(&data)).expect("volume");
    let size = (33, 29);
    let bounds = grid.world_bounds();
    let cameras =
        [("oblique", oblique_camera(bounds, size.0 as f64 / size.1 as f64), Some(0.8)), ("down -z", down_camera(bounds), None)];
    let mut diffs = Diffs::default();
    for (camera_name, camera, step) in &cameras {
        for interpolation in [Interpolation::Linear, Interpolation::Nearest] {
            for order in [ClassifyOrder::InterpolateFirst, ClassifyOrder::ClassifyFirst] {
                for shading in [false, true] {
                    let mut property = ramp_property((0.0, 255.0), &FAINT);
                    property.interpolation = interpolation;
                    property.classify_order = order;
                    property.shading.enabled = shading;
                    let case = format!("{camera_name} {interpolation:?} {order:?} shading={shading}");
                    let reference = render_every_way(&mut diffs, &case, &volume, &property, &settings(camera, size, *step));
                    diffs.expect_drawn(&case, &reference);
                    if camera_name.starts_with("down") && interpolation == Interpolation::Nearest && !shading {
                        // Along -z from the top face at whole k, unit steps: each slab layer is
                        // one sample of a unit segment (unit opacity distance: no correction),
                        // and every ray crosses both slabs.
                        let expected = 1.0
                            - SLABS
                                .iter()
                                .flat_map(|s| s.clone())
                                .map(|k| 1.0 - faint_opacity(f64::from(layer_value(k))))
                                .product::<f64>();
                        let centre = reference[(size.1 / 2) * size.0 + size.0 / 2];
                        assert!((f64::from(centre[3]) - expected).abs() < 1e-4, "{case}: alpha {} against {expected}", centre[3]);
                        assert!(expected > 0.3, "{case}: the slabs are too faint to test: {expected}");
                    }
                }
            }
        }
    }
    diffs.finish();
}
