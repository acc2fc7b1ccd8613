//! Partials against the whole render: a volume cut into 2, 3 and 8 boxes, the partials
//! composited in visibility order, equal the whole volume's image (composite within the
//! documented 1/255, MIP and MinIP bit for bit); a constant slab crossed by box borders, grazed
//! along one, counts every sample once.

use super::*;
use crate::camera::Camera;
use crate::property::{BlendMode, Interpolation, Layer, RenderSettings, SceneOptions, VolumeProperty};
use crate::render::{render_serial, serial_pixels};
use crate::transfer::{Classifier, Node, Piecewise};
use crate::volume::{Grid, Volume};
use crate::voxel::VoxelSlice;

const DIMS: [usize; 3] = [21, 18, 23];

/// A smooth blob with ripples (values 0-255 as f32), so that gradients and MIP maxima fall
/// between voxels and across box borders.
fn blob() -> Vec<f32> {
    let mut v = Vec::new();
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                let (x, y, z) = (i as f64 - 10.3, j as f64 - 8.7, k as f64 - 11.1);
                let r = (x * x + y * y + 1.3 * z * z).sqrt();
                let ripple = 18.0 * (0.9 * x).sin() * (0.7 * y + 0.4 * z).cos();
                v.push((255.0 - 22.0 * r + ripple).clamp(0.0, 255.0) as f32);
            }
        }
    }
    v
}

fn grid() -> Grid {
    Grid { spacing: [1.0, 0.9, 1.2], origin: [3.0, -2.0, 1.5], ..Grid::new(DIMS) }
}

fn property(blend: BlendMode, opacity_at_max: f64, shade: bool) -> VolumeProperty {
    let opacity = Piecewise::new("opacity", vec![Node::linear(40.0, [0.0]), Node::linear(255.0, [opacity_at_max])], (0.0, 1.0));
    let color =
        Piecewise::new("color", vec![Node::linear(0.0, [0.1, 0.2, 0.9]), Node::linear(255.0, [1.0, 0.9, 0.3])], (0.0, 1.0));
    let mut p = VolumeProperty::new(Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") });
    p.blend = blend;
    p.shading.enabled = shade;
    p
}

/// A perspective camera at the grid's low corner (`low = true`, every ray's direction positive
/// in index space) or its high corner (every direction negative).
fn settings(low: bool) -> RenderSettings {
    let g = grid();
    let b = g.world_bounds();
    let centre = [(b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0, (b[4] + b[5]) / 2.0];
    let s = if low { -1.0 } else { 1.0 };
    let camera = Camera {
        position: [centre[0] + s * 17.0, centre[1] + s * 14.0, centre[2] + s * 19.0],
        focal_point: centre,
        view_up: [0.0, 0.0, 1.0],
        view_angle_deg: 40.0,
        ..Camera::default()
    };
    RenderSettings::new(28, 26, camera)
}

/// Cuts `DIMS` into `cuts[a] + 1` slabs per axis at the given voxel indices.
fn boxes(cuts: [&[usize]; 3], apron: usize) -> Vec<VolumeBox> {
    let edges = |a: usize| {
        let mut e = vec![0];
        e.extend_from_slice(cuts[a]);
        e.push(DIMS[a]);
        e
    };
    let (ex, ey, ez) = (edges(0), edges(1), edges(2));
    let mut out = Vec::new();
    for z in ez.windows(2) {
        for y in ey.windows(2) {
            for x in ex.windows(2) {
                let (lo, hi) = ([x[0], y[0], z[0]], [x[1], y[1], z[1]]);
                let offset = std::array::from_fn(|a| lo[a].saturating_sub(apron));
                out.push(VolumeBox { full_dims: DIMS, offset, owned_lo: lo, owned_hi: hi });
            }
        }
    }
    out
}

/// The box's array: its owned voxels and apron, cut out of the whole volume.
fn cut(data: &[f32], b: &VolumeBox, apron: usize) -> (Vec<f32>, [usize; 3]) {
    let end: [usize; 3] = std::array::from_fn(|a| (b.owned_hi[a] + apron).min(DIMS[a]));
    let dims: [usize; 3] = std::array::from_fn(|a| end[a] - b.offset[a]);
    let mut out = Vec::with_capacity(dims.iter().product());
    for k in b.offset[2]..end[2] {
        for j in b.offset[1]..end[1] {
            let row = (k * DIMS[1] + j) * DIMS[0];
            out.extend_from_slice(&data[row + b.offset[0]..row + end[0]]);
        }
    }
    (out, dims)
}

fn whole_render(data: &[f32], property: &VolumeProperty, settings: &RenderSettings) -> Vec<[f32; 4]> {
    // The single-volume renderer: what a scene of this one layer draws.
    let volume = Volume::new(grid(), VoxelSlice::F32(data)).expect("volume");
    render_serial(&volume, property, settings).expect("whole")
}

fn partials(
    data: &[f32],
    property: &VolumeProperty,
    settings: &RenderSettings,
    boxes: &[VolumeBox],
    apron: usize,
) -> Vec<PartialImage> {
    let range = Volume::new(grid(), VoxelSlice::F32(data)).expect("volume").range;
    boxes
        .iter()
        .map(|b| {
            let (voxels, dims) = cut(data, b, apron);
            let volume = Volume::with_range(Grid { dims, ..grid() }, VoxelSlice::F32(&voxels), range).expect("box volume");
            let layer = Layer::new(volume, property.clone());
            with_partial_renderer(&layer, settings, &SceneOptions::default(), b, |r| Ok(serial_pixels(r))).expect("partial")
        })
        .collect()
}

/// Front to back: for a camera at the low corner the boxes of fewer high halves first, for the
/// high corner the others first; every ray crosses the boxes in that order.
fn visibility_order(boxes: &[VolumeBox], low: bool) -> Vec<usize> {
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by_key(|&n| {
        let rank: usize = (0..3).map(|a| boxes[n].owned_lo[a]).sum();
        if low {
            rank as i64
        } else {
            -(rank as i64)
        }
    });
    order
}

fn over_all(parts: &[PartialImage], order: &[usize]) -> Vec<[f32; 4]> {
    let mut acc = vec![[0f32; 4]; parts[0].rgba.len()];
    for &n in order {
        for (a, p) in acc.iter_mut().zip(&parts[n].rgba) {
            let keep = 1.0 - a[3];
            for c in 0..4 {
                a[c] += keep * p[c];
            }
        }
    }
    acc
}

fn extreme_all(parts: &[PartialImage], maximum: bool) -> Vec<[f32; 4]> {
    let n = parts[0].rgba.len();
    (0..n)
        .map(|i| {
            let mut best: Option<(f32, [f32; 4])> = None;
            for p in parts {
                let v = p.extreme.as_ref().expect("extreme values")[i];
                let beats = best.is_none_or(|(b, _)| if maximum { v > b } else { v < b });
                if v.is_finite() && beats {
                    best = Some((v, p.rgba[i]));
                }
            }
            best.map_or([0.0; 4], |(_, rgba)| rgba)
        })
        .collect()
}

const SPLITS: [[&[usize]; 3]; 3] = [[&[10], &[], &[]], [&[], &[], &[7, 15]], [&[11], &[8], &[12]]];

#[test]
fn composited_partials_equal_the_whole_render() {
    let data = blob();
    for (low, shade) in [(true, true), (false, false)] {
        let s = settings(low);
        let p = property(BlendMode::Composite, 0.35, shade);
        let whole = whole_render(&data, &p, &s);
        let drawn = whole.iter().filter(|px| px[3] > 0.05).count();
        assert!(drawn > whole.len() / 4, "the view shows the volume ({drawn} pixels)");
        for cuts in SPLITS {
            let bs = boxes(cuts, APRON);
            let parts = partials(&data, &p, &s, &bs, APRON);
            let image = over_all(&parts, &visibility_order(&bs, low));
            let mut worst = 0f32;
            for (a, b) in image.iter().zip(&whole) {
                for c in 0..4 {
                    worst = worst.max((a[c] - b[c]).abs());
                }
            }
            // The regrouped `over` and the early-termination fill (module docs): within 1/255.
            assert!(worst <= 1.0 / 255.0, "{} boxes, low={low}: worst difference {worst}", bs.len());
        }
    }
}

#[test]
fn mip_and_minip_partials_combine_to_the_same_bits() {
    let data = blob();
    for (blend, maximum) in [(BlendMode::MaximumIntensity, true), (BlendMode::MinimumIntensity, false)] {
        for (low, interpolation) in [(true, Interpolation::Linear), (false, Interpolation::Nearest)] {
            let s = settings(low);
            // Every value visible (MinIP's extremes are the blob's dark outside), luminance rising.
            let opacity = Piecewise::new("opacity", vec![Node::linear(0.0, [0.3]), Node::linear(255.0, [0.9])], (0.0, 1.0));
            let mut p = property(blend, 0.8, false);
            if let Classifier::Continuous { opacity: o, .. } = &mut p.classifier {
                *o = opacity.expect("opacity");
            }
            p.interpolation = interpolation;
            let whole = whole_render(&data, &p, &s);
            assert!(whole.iter().filter(|px| px[3] > 0.0).count() > whole.len() / 4);
            for cuts in SPLITS {
                let bs = boxes(cuts, APRON);
                let image = extreme_all(&partials(&data, &p, &s, &bs, APRON), maximum);
                let same = image.iter().zip(&whole).all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
                assert!(same, "{blend:?} {interpolation:?} {} boxes: not the same bits", bs.len());
            }
        }
    }
}

/// A constant slab seen along z in parallel projection, with pixel centres on the x = 8 border
/// between two boxes (grazing rays) and a z border crossed by every ray: each partial ray's
/// samples and segments add up to the whole thickness once, so alpha is `1 - (1 - a)^(L/u)`.
#[test]
fn a_constant_slab_counts_every_sample_once() {
    let dims = [17, 17, 13];
    let data = vec![100f32; dims.iter().product()];
    let a = 0.05;
    let opacity = Piecewise::new("opacity", vec![Node::linear(0.0, [a]), Node::linear(255.0, [a])], (0.0, 1.0));
    let color = Piecewise::new("color", vec![Node::linear(0.0, [1.0; 3]), Node::linear(255.0, [1.0; 3])], (0.0, 1.0));
    let p = VolumeProperty::new(Classifier::Continuous { color: color.expect("c"), opacity: opacity.expect("o") });
    let camera = Camera {
        position: [8.0, 8.0, -30.0],
        focal_point: [8.0, 8.0, 6.0],
        view_up: [0.0, 1.0, 0.0],
        parallel_projection: true,
        parallel_scale: 8.5,
        ..Camera::default()
    };
    // 0.7-voxel steps: the slab's 12 voxels are not a whole number of steps, so both ends carry
    // short segments.
    let s = RenderSettings { sample_distance: Some(0.7), ..RenderSettings::new(17, 17, camera) };
    let boxes = [
        VolumeBox { full_dims: dims, offset: [0, 0, 0], owned_lo: [0, 0, 0], owned_hi: [8, 17, 5] },
        VolumeBox { full_dims: dims, offset: [6, 0, 0], owned_lo: [8, 0, 0], owned_hi: [17, 17, 5] },
        VolumeBox { full_dims: dims, offset: [0, 0, 3], owned_lo: [0, 0, 5], owned_hi: [8, 17, 13] },
        VolumeBox { full_dims: dims, offset: [6, 0, 3], owned_lo: [8, 0, 5], owned_hi: [17, 17, 13] },
    ];
    let range = (100.0, 100.0);
    let parts: Vec<PartialImage> = boxes
        .iter()
        .map(|b| {
            let sub: [usize; 3] = std::array::from_fn(|x| (b.owned_hi[x] + APRON).min(dims[x]) - b.offset[x]);
            let voxels = vec![100f32; sub.iter().product()];
            let volume = Volume::with_range(Grid::new(sub), VoxelSlice::F32(&voxels), range).expect("box");
            with_partial_renderer(&Layer::new(volume, p.clone()), &s, &SceneOptions::default(), b, |r| Ok(serial_pixels(r)))
                .expect("partial")
        })
        .collect();
    let image = over_all(&parts, &[0, 1, 2, 3]);
    let expected = 1.0 - (1.0 - a).powf(12.0);
    let whole = whole_render_dims(&data, dims, &p, &s);
    let mut met = 0;
    for y in 0..17 {
        for x in 0..17 {
            let i = y * 17 + x;
            // Rays on the volume's faces meet it or not as the whole render's box test says.
            let want = if whole[i][3] > 0.0 { expected } else { 0.0 };
            met += usize::from(whole[i][3] > 0.0);
            assert!((image[i][3] as f64 - want).abs() < 2e-6, "pixel ({x}, {y}): alpha {} (expected {want})", image[i][3]);
            assert!(whole[i][3] == 0.0 || (whole[i][3] as f64 - expected).abs() < 2e-6, "the whole render: {}", whole[i][3]);
        }
    }
    assert!(met >= 15 * 15, "{met} rays meet the slab");
    // The grazing column (x = 8) is drawn by the high boxes alone.
    let column = |n: usize| (0..17).map(|y| parts[n].rgba[y * 17 + 8][3]).fold(0f32, f32::max);
    assert_eq!((column(0), column(2)), (0.0, 0.0));
    assert!(column(1) > 0.0 && column(3) > 0.0);
}

fn whole_render_dims(data: &[f32], dims: [usize; 3], p: &VolumeProperty, s: &RenderSettings) -> Vec<[f32; 4]> {
    let volume = Volume::new(Grid::new(dims), VoxelSlice::F32(data)).expect("volume");
    render_serial(&volume, p, s).expect("whole")
}

#[test]
fn bad_boxes_and_modes_are_named() {
    let voxels = vec![1f32; 8 * 8 * 8];
    let volume = Volume::new(Grid::new([8, 8, 8]), VoxelSlice::F32(&voxels)).expect("volume");
    let s = settings(true);
    let render = |layer: &Layer<'_>, b: &VolumeBox| {
        with_partial_renderer(layer, &s, &SceneOptions::default(), b, |r| Ok(serial_pixels(r))).map(|_| ())
    };
    let layer = Layer::new(volume.clone(), property(BlendMode::Composite, 0.5, false));
    let short_apron = VolumeBox { full_dims: [20, 8, 8], offset: [5, 0, 0], owned_lo: [6, 0, 0], owned_hi: [12, 8, 8] };
    let err = render(&layer, &short_apron).expect_err("apron");
    assert!(err.to_string().contains("needs an apron of 2"), "{err}");
    let outside = VolumeBox { full_dims: [10, 8, 8], offset: [5, 0, 0], owned_lo: [5, 0, 0], owned_hi: [10, 8, 8] };
    assert!(render(&layer, &outside).expect_err("outside").to_string().contains("pass the volume's 10"));
    let fine = VolumeBox { full_dims: [8, 8, 8], offset: [0; 3], owned_lo: [0; 3], owned_hi: [8; 3] };
    let average = Layer::new(volume, property(BlendMode::AverageIntensity, 0.5, false));
    let err = render(&average, &fine).expect_err("average").to_string();
    assert!(err.starts_with("blend: AverageIntensity has no partial render (a ray's mean needs its sample count"), "{err}");
    render(&layer, &fine).expect("one box of the whole volume");
}
