//! Scene partials against the single-process scene: a data layer masked by a label layer that is
//! drawn too, cut into 2, 3 and 8 boxes, composited in visibility order, equals the scene within
//! the documented 1/255; a MIP layer masked by a hidden label field gives the same bits; the
//! refusals name why.

use super::*;
use crate::camera::Camera;
use crate::property::{Interpolation, Mask, VolumeProperty};
use crate::render::partial::APRON_SMOOTH_LABELS;
use crate::render::serial_pixels;
use crate::scene::render_scene_serial;
use crate::transfer::{Classifier, LabelTable, MissingLabel, Node, Piecewise};
use crate::voxel::VoxelSlice;

const DIMS: [usize; 3] = [21, 18, 23];

/// A smooth blob with ripples (values 0-255) and its labels: 1 in the shell, 2 in the core.
fn blob_and_labels() -> (Vec<f32>, Vec<u8>) {
    let (mut v, mut l) = (Vec::new(), Vec::new());
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                let (x, y, z) = (i as f64 - 10.3, j as f64 - 8.7, k as f64 - 11.1);
                let r = (x * x + y * y + 1.3 * z * z).sqrt();
                let ripple = 18.0 * (0.9 * x).sin() * (0.7 * y + 0.4 * z).cos();
                let value = (255.0 - 22.0 * r + ripple).clamp(0.0, 255.0) as f32;
                v.push(value);
                // The labels cut across the box borders and do not follow the value exactly.
                l.push(if r < 4.5 + 0.8 * (0.5 * z).sin() {
                    2
                } else if value > 60.0 {
                    1
                } else {
                    0
                });
            }
        }
    }
    (v, l)
}

fn grid() -> Grid {
    Grid { spacing: [1.0, 0.9, 1.2], origin: [3.0, -2.0, 1.5], ..Grid::new(DIMS) }
}

fn data_property(blend: BlendMode) -> VolumeProperty {
    let opacity = Piecewise::new("opacity", vec![Node::linear(20.0, [0.05]), Node::linear(255.0, [0.5])], (0.0, 1.0));
    let color =
        Piecewise::new("color", vec![Node::linear(0.0, [0.1, 0.2, 0.9]), Node::linear(255.0, [1.0, 0.9, 0.3])], (0.0, 1.0));
    let mut p = VolumeProperty::new(Classifier::Continuous { color: color.expect("colour"), opacity: opacity.expect("opacity") });
    p.blend = blend;
    p.shading.enabled = matches!(blend, BlendMode::Composite | BlendMode::Isosurface);
    if blend == BlendMode::Isosurface {
        p.iso_values = vec![110.0, 190.0];
    }
    p
}

fn label_property(interpolation: Interpolation) -> VolumeProperty {
    let table = LabelTable::new(vec![(1, [0.2, 0.9, 0.3, 0.02]), (2, [1.0, 0.1, 0.1, 0.6])], MissingLabel::Hidden);
    let mut p = VolumeProperty::new(Classifier::Labels(table.expect("table")));
    p.interpolation = interpolation;
    p
}

fn settings(low: bool) -> RenderSettings {
    let b = grid().world_bounds();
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

fn boxes(cuts: [&[usize]; 3], apron: usize) -> Vec<VolumeBox> {
    let edges = |a: usize| [&[0][..], cuts[a], &[DIMS[a]][..]].concat();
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

fn cut<T: Copy>(data: &[T], b: &VolumeBox, apron: usize) -> (Vec<T>, [usize; 3]) {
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

/// The scene's layers over `data` and `labels` (whole arrays or a box's, with `dims`): the data
/// layer masked by the label layer (`show`: the ids it keeps), then the label layer.
fn scene<'a>(
    data: &'a [f32],
    labels: &'a [u8],
    dims: [usize; 3],
    ranges: [(f64, f64); 2],
    blend: BlendMode,
    labels_visible: bool,
    interpolation: Interpolation,
) -> Vec<Layer<'a>> {
    let g = Grid { dims, ..grid() };
    let values = Volume::with_range(g.clone(), VoxelSlice::F32(data), ranges[0]).expect("data");
    let ids = Volume::with_range(g, VoxelSlice::U8(labels), ranges[1]).expect("labels");
    let mut masked = Layer::new(values, data_property(blend));
    masked.mask = Some(Mask { layer: 1, labels: vec![2], show_inside: false });
    let mut label_layer = Layer::new(ids, label_property(interpolation));
    label_layer.visible = labels_visible;
    vec![masked, label_layer]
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

/// Front to back for a camera at the low (high) corner.
fn visibility_order(boxes: &[VolumeBox], low: bool) -> Vec<usize> {
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by_key(|&n| {
        let rank = (0..3).map(|a| boxes[n].owned_lo[a]).sum::<usize>() as i64;
        if low {
            rank
        } else {
            -rank
        }
    });
    order
}

const SPLITS: [[&[usize]; 3]; 3] = [[&[10], &[], &[]], [&[], &[], &[7, 15]], [&[11], &[8], &[12]]];

struct Case {
    blend: BlendMode,
    labels_visible: bool,
    interpolation: Interpolation,
    low: bool,
}

/// The whole scene and the partials of every split.
/// The boxes of one split and their partial images.
type Split = (Vec<VolumeBox>, Vec<PartialImage>);

fn render_case(c: &Case) -> (Vec<[f32; 4]>, Vec<Split>) {
    let (data, labels) = blob_and_labels();
    let whole = scene(&data, &labels, DIMS, [(0.0, 255.0), (0.0, 2.0)], c.blend, c.labels_visible, c.interpolation);
    let ranges = [whole[0].volume.range, whole[1].volume.range];
    let s = settings(c.low);
    let image = render_scene_serial(&whole, &s, &SceneOptions::default()).expect("whole scene");
    // An isosurface reads one step further (render::partial::apron_for): 3 at this grid's step.
    let apron = match (c.blend, c.interpolation) {
        (BlendMode::Isosurface, _) => APRON + 1,
        (_, Interpolation::SmoothLabels) => APRON_SMOOTH_LABELS,
        _ => APRON,
    };
    let splits = SPLITS
        .iter()
        .map(|&cuts| {
            let bs = boxes(cuts, apron);
            let parts = bs
                .iter()
                .map(|b| {
                    let ((d, dims), (l, _)) = (cut(&data, b, apron), cut(&labels, b, apron));
                    let layers = scene(&d, &l, dims, ranges, c.blend, c.labels_visible, c.interpolation);
                    with_partial_scene_renderer(&layers, &s, &SceneOptions::default(), b, |r| Ok(serial_pixels(r)))
                        .expect("partial scene")
                })
                .collect();
            (bs, parts)
        })
        .collect();
    (image, splits)
}

fn worst(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    a.iter().zip(b).flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs())).fold(0f32, f32::max)
}

#[test]
fn a_masked_layer_and_its_label_layer_composite_to_the_scene() {
    let cases = [
        Case { blend: BlendMode::Composite, labels_visible: true, interpolation: Interpolation::Nearest, low: true },
        Case { blend: BlendMode::Composite, labels_visible: true, interpolation: Interpolation::SmoothLabels, low: false },
    ];
    for c in cases {
        let (whole, splits) = render_case(&c);
        // The mask and the label layer both show in the image.
        let (data, labels) = blob_and_labels();
        let ranges = [(0.0, 255.0), (0.0, 2.0)];
        let mut plain = scene(&data, &labels, DIMS, ranges, c.blend, true, c.interpolation);
        plain[0].mask = None;
        let unmasked = render_scene_serial(&plain, &settings(c.low), &SceneOptions::default()).expect("unmasked");
        plain[1].visible = false;
        let data_only = render_scene_serial(&plain, &settings(c.low), &SceneOptions::default()).expect("data only");
        let (mask_shows, labels_show) = (worst(&unmasked, &whole), worst(&unmasked, &data_only));
        assert!(mask_shows > 0.02 && labels_show > 0.05, "{:?}: {mask_shows} {labels_show}", c.interpolation);
        for (bs, parts) in splits {
            let image = over_all(&parts, &visibility_order(&bs, c.low));
            let w = worst(&image, &whole);
            // The regrouped `over` and the early-termination fill (render::partial): within 1/255.
            assert!(w <= 1.0 / 255.0, "{:?}, {} boxes: worst difference {w}", c.interpolation, bs.len());
        }
    }
}

/// Isosurfaces on the box path: each box owns the crossings from its samples to the next, so
/// every hit is found once; alone and masked, under a composite label layer.
#[test]
fn isosurfaces_partials_composite_to_the_scene() {
    for low in [true, false] {
        let c = Case { blend: BlendMode::Isosurface, labels_visible: true, interpolation: Interpolation::Nearest, low };
        let (whole, splits) = render_case(&c);
        assert!(whole.iter().filter(|p| p[3] > 0.5).count() > whole.len() / 5, "the surfaces show");
        for (bs, parts) in splits {
            let image = over_all(&parts, &visibility_order(&bs, low));
            let w = worst(&image, &whole);
            // Hits' depths and shading in the box's index space (float rounding) and the
            // early-termination fill: within 1/255.
            assert!(w <= 1.0 / 255.0, "masked iso, low={low}, {} boxes: worst difference {w}", bs.len());
        }
    }
    // One iso layer alone: the single-volume partial (render::partial), the same rule.
    let (data, _) = blob_and_labels();
    let p = data_property(BlendMode::Isosurface);
    let s = settings(true);
    let volume = Volume::new(grid(), VoxelSlice::F32(&data)).expect("volume");
    let whole = crate::render::render_serial(&volume, &p, &s).expect("whole");
    for cuts in SPLITS {
        let bs = boxes(cuts, APRON + 1);
        let parts: Vec<PartialImage> = bs
            .iter()
            .map(|b| {
                let (d, dims) = cut(&data, b, APRON + 1);
                let v = Volume::with_range(Grid { dims, ..grid() }, VoxelSlice::F32(&d), volume.range).expect("box");
                let layers = [Layer::new(v, p.clone())];
                with_partial_scene_renderer(&layers, &s, &SceneOptions::default(), b, |r| Ok(serial_pixels(r))).expect("iso")
            })
            .collect();
        let w = worst(&over_all(&parts, &visibility_order(&bs, true)), &whole);
        assert!(w <= 1.0 / 255.0, "iso alone, {} boxes: worst difference {w}", bs.len());
    }
    // A box without the step's extra voxel is named.
    let short = boxes(SPLITS[0], APRON);
    let (d, dims) = cut(&data, &short[1], APRON);
    let v = Volume::with_range(Grid { dims, ..grid() }, VoxelSlice::F32(&d), volume.range).expect("box");
    let err = with_partial_scene_renderer(&[Layer::new(v, p)], &s, &SceneOptions::default(), &short[1], |r| Ok(serial_pixels(r)))
        .map(|_| ())
        .expect_err("short apron");
    assert!(err.to_string().contains("needs an apron of 3"), "{err}");
}

#[test]
fn a_mip_layer_masked_by_a_hidden_label_field_gives_the_same_bits() {
    for low in [true, false] {
        let c = Case { blend: BlendMode::MaximumIntensity, labels_visible: false, interpolation: Interpolation::Nearest, low };
        let (whole, splits) = render_case(&c);
        assert!(whole.iter().filter(|p| p[3] > 0.0).count() > whole.len() / 4);
        for (bs, parts) in splits {
            let image: Vec<[f32; 4]> = (0..whole.len())
                .map(|i| {
                    let mut best: Option<(f32, [f32; 4])> = None;
                    for p in &parts {
                        let v = p.extreme.as_ref().expect("extreme values")[i];
                        if v.is_finite() && best.is_none_or(|(b, _)| v > b) {
                            best = Some((v, p.rgba[i]));
                        }
                    }
                    best.map_or([0.0; 4], |(_, rgba)| rgba)
                })
                .collect();
            let same = image.iter().zip(&whole).all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(same, "low={low}, {} boxes: not the same bits (worst {})", bs.len(), worst(&image, &whole));
        }
    }
    // The mask matters: the unmasked MIP is brighter where the core was hidden.
    let (data, _) = blob_and_labels();
    let volume = Volume::new(grid(), VoxelSlice::F32(&data)).expect("volume");
    let plain = crate::render::render_serial(&volume, &data_property(BlendMode::MaximumIntensity), &settings(true));
    let (masked, _) = render_case(&Case {
        blend: BlendMode::MaximumIntensity,
        labels_visible: false,
        interpolation: Interpolation::Nearest,
        low: true,
    });
    assert!(worst(&plain.expect("plain"), &masked) > 0.1);
}

#[test]
fn an_additive_masked_layer_sums_to_the_scene() {
    let c = Case { blend: BlendMode::Additive, labels_visible: false, interpolation: Interpolation::Nearest, low: true };
    let (whole, splits) = render_case(&c);
    for (bs, parts) in splits {
        let image: Vec<[f32; 4]> = (0..whole.len())
            .map(|i| {
                let sum: f32 = parts.iter().map(|p| p.rgba[i][0]).sum();
                let alpha = parts.iter().map(|p| p.rgba[i][3]).fold(0f32, f32::max);
                let v = sum.min(1.0);
                [v, v, v, alpha]
            })
            .collect();
        // Float rounding of the regrouped sum.
        let w = worst(&image, &whole);
        assert!(w < 1e-5, "{} boxes: worst difference {w}", bs.len());
    }
}

#[test]
fn refused_scenes_say_why() {
    let (data, labels) = blob_and_labels();
    let fine = VolumeBox { full_dims: DIMS, offset: [0; 3], owned_lo: [0; 3], owned_hi: DIMS };
    let ranges = [(0.0, 255.0), (0.0, 2.0)];
    let render = |layers: &[Layer<'_>]| {
        with_partial_scene_renderer(layers, &settings(true), &SceneOptions::default(), &fine, |r| Ok(serial_pixels(r)))
            .map(|_| ())
            .expect_err("refused")
            .to_string()
    };
    let mut average = scene(&data, &labels, DIMS, ranges, BlendMode::AverageIntensity, false, Interpolation::Nearest);
    average[0].mask = None;
    average[1].visible = true;
    assert!(render(&average).contains("a ray's mean needs its sample count over every box"));
    let mut two_mips = scene(&data, &labels, DIMS, ranges, BlendMode::MaximumIntensity, true, Interpolation::Nearest);
    two_mips[1].property.blend = BlendMode::MaximumIntensity;
    assert!(render(&two_mips).contains("MIP and MinIP scenes of several visible layers have no partial render"));
    let mut moved = scene(&data, &labels, DIMS, ranges, BlendMode::Composite, true, Interpolation::Nearest);
    moved[1].volume.grid.origin[0] += 0.5;
    let msg = render(&moved);
    assert!(msg.starts_with("layers[1]: is not on layer 0's grid"), "{msg}");
}
