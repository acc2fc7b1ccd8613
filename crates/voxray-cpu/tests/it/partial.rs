//! A box's partial on tiles (the block loops: interleaved composite rays, MIP rays guessed from
//! their neighbours) is the serial partial bit for bit, for any thread count, with skipping on
//! or off; two boxes' MIP partials combine to the tiled whole render's bits.

use voxray_core::render::partial::{with_partial_renderer, PartialImage, VolumeBox, APRON};
use voxray_core::render::{serial_pixels, Cancel};
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{BlendMode, Camera, Classifier, Grid, Layer, RenderSettings, SceneOptions, Volume, VolumeProperty, VoxelSlice};

const N: usize = 24;

fn blob() -> Vec<u8> {
    let mut v = Vec::with_capacity(N * N * N);
    for k in 0..N {
        for j in 0..N {
            for i in 0..N {
                let (x, y, z) = (i as f64 - 11.2, j as f64 - 12.4, k as f64 - 10.9);
                let r = (x * x + 1.2 * y * y + z * z).sqrt();
                v.push((250.0 - 20.0 * r + 15.0 * (0.8 * x + 0.3 * z).sin()).clamp(0.0, 255.0) as u8);
            }
        }
    }
    v
}

fn property(blend: BlendMode) -> VolumeProperty {
    let opacity = Piecewise::new("opacity", vec![Node::linear(30.0, [0.0]), Node::linear(255.0, [0.4])], (0.0, 1.0));
    let color =
        Piecewise::new("color", vec![Node::linear(0.0, [0.0, 0.1, 0.5]), Node::linear(255.0, [1.0, 1.0, 0.6])], (0.0, 1.0));
    let mut p = VolumeProperty::new(Classifier::Continuous { color: color.expect("c"), opacity: opacity.expect("o") });
    p.blend = blend;
    p.shading.enabled = blend == BlendMode::Composite;
    p
}

fn settings(skipping: bool) -> RenderSettings {
    let c = (N - 1) as f64 / 2.0;
    let camera = Camera {
        position: [c - 30.0, c - 22.0, c - 26.0],
        focal_point: [c; 3],
        view_up: [0.0, 0.0, 1.0],
        view_angle_deg: 35.0,
        ..Camera::default()
    };
    RenderSettings { empty_space_skipping: skipping, ..RenderSettings::new(40, 36, camera) }
}

/// The low (`x < 12`) or high box, with its apron.
fn half(data: &[u8], high: bool) -> (Vec<u8>, VolumeBox) {
    let (lo, hi): (usize, usize) = if high { (12, N) } else { (0, 12) };
    let (x0, x1) = (lo.saturating_sub(APRON), (hi + APRON).min(N));
    let voxels = data.chunks(N).flat_map(|row| row[x0..x1].iter().copied()).collect();
    (voxels, VolumeBox { full_dims: [N; 3], offset: [x0, 0, 0], owned_lo: [lo, 0, 0], owned_hi: [hi, N, N] })
}

fn partial(voxels: &[u8], b: &VolumeBox, p: &VolumeProperty, s: &RenderSettings, threads: Option<usize>) -> PartialImage {
    let dims = [voxels.len() / (N * N), N, N];
    let volume = Volume::with_range(Grid::new(dims), VoxelSlice::U8(voxels), (0.0, 255.0)).expect("volume");
    let layer = Layer::new(volume, p.clone());
    let options = SceneOptions::default();
    match threads {
        Some(t) => voxray_cpu::render_partial(&layer, s, &options, b, Some(t), &Cancel::new()).expect("tiled"),
        None => with_partial_renderer(&layer, s, &options, b, |r| Ok(serial_pixels(r))).expect("serial"),
    }
}

#[test]
fn tiled_partials_are_the_serial_ones_and_mip_combines_exactly() {
    let data = blob();
    for blend in [BlendMode::Composite, BlendMode::MaximumIntensity] {
        let p = property(blend);
        for skipping in [true, false] {
            let s = settings(skipping);
            let mut parts = Vec::new();
            for high in [false, true] {
                let (voxels, b) = half(&data, high);
                let serial = partial(&voxels, &b, &p, &s, None);
                assert!(serial.rgba.iter().filter(|px| px[3] > 0.0).count() > 100, "the box draws");
                for threads in [1, 2] {
                    assert_eq!(partial(&voxels, &b, &p, &s, Some(threads)), serial, "{blend:?} high={high} threads={threads}");
                }
                parts.push(serial);
            }
            if blend == BlendMode::MaximumIntensity {
                let volume = Volume::new(Grid::new([N; 3]), VoxelSlice::U8(&data)).expect("whole");
                let whole = voxray_cpu::render(&volume, &p, &s, Some(2)).expect("whole render");
                let [a, b] = [&parts[0], &parts[1]];
                let (ea, eb) = (a.extreme.as_ref().expect("values"), b.extreme.as_ref().expect("values"));
                for i in 0..whole.rgba.len() {
                    let px = if eb[i] > ea[i] { b.rgba[i] } else { a.rgba[i] };
                    assert_eq!(px.map(f32::to_bits), whole.rgba[i].map(f32::to_bits), "pixel {i}");
                }
            }
        }
    }
}
