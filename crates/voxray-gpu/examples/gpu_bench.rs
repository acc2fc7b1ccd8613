//! GPU ray caster benchmark: synthetic uint16 volumes (256³ and 512³ by default) at 1024², for a
//! real GPU. Prints the upload time, the first frame (pipeline compile and tables), ms/frame with
//! synchronous readback and ms/frame pipelined (frame N-1 read while frame N renders), and the
//! last synchronous frame's stages, with its GPU time by timestamp queries where the device has them.
//!
//! ```text
//! cargo run -p voxray-gpu --release --example gpu_bench                    # hardware GPU (Auto)
//! cargo run -p voxray-gpu --release --example gpu_bench -- --adapter software --sizes 64 --image 256
//! cargo run -p voxray-gpu --release --example gpu_bench -- --cpu           # also time voxray-cpu
//! cargo run -p voxray-gpu --release --example gpu_bench -- --skip-both     # with and without skipping
//! ```

use std::time::Instant;
use voxray_core::transfer::{Node, Piecewise};
use voxray_core::{BlendMode, Camera, Classifier, Grid, RenderSettings, Volume, VolumeProperty, VoxelSlice};
use voxray_gpu::{AdapterChoice, GpuContext, GpuRenderer};

struct Args {
    adapter: AdapterChoice,
    sizes: Vec<usize>,
    image: usize,
    frames: usize,
    cpu: bool,
    /// Also time each mode without empty-space skipping.
    skip_both: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args =
        Args { adapter: AdapterChoice::Auto, sizes: vec![256, 512], image: 1024, frames: 10, cpu: false, skip_both: false };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--adapter" => {
                args.adapter = match value()?.as_str() {
                    "auto" => AdapterChoice::Auto,
                    "hardware" => AdapterChoice::Hardware,
                    "software" => AdapterChoice::Software,
                    "any" => AdapterChoice::Any,
                    other => return Err(format!("--adapter {other}: use auto, hardware, software or any")),
                }
            }
            "--sizes" => {
                args.sizes =
                    value()?.split(',').map(|s| s.parse().map_err(|e| format!("--sizes: {e}"))).collect::<Result<_, _>>()?
            }
            "--image" => args.image = value()?.parse().map_err(|e| format!("--image: {e}"))?,
            "--frames" => args.frames = value()?.parse().map_err(|e| format!("--frames: {e}"))?,
            "--cpu" => args.cpu = true,
            "--skip-both" => args.skip_both = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

/// A smooth synthetic CT-like field: a shell, a dense core and ripples, 0..4000.
fn field(n: usize) -> Vec<u16> {
    let c = (n - 1) as f32 / 2.0;
    let mut out = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [(i as f32 - c) / c, (j as f32 - c) / c, (k as f32 - c) / c];
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let shell = if (r - 0.7).abs() < 0.08 { 1.0 - (r - 0.7).abs() / 0.08 } else { 0.0 };
                let core = (0.35 - r).max(0.0) / 0.35;
                let ripple = if r < 0.9 { 0.1 * (1.0 + (12.0 * p[0]).sin() * (9.0 * p[1]).cos()) } else { 0.0 };
                out.push(((0.7 * shell + core + ripple).min(1.0) * 4000.0) as u16);
            }
        }
    }
    out
}

fn property(blend: BlendMode) -> VolumeProperty {
    let color = Piecewise::new(
        "color",
        vec![Node::linear(0.0, [0.2, 0.2, 0.8]), Node::linear(1500.0, [0.9, 0.4, 0.2]), Node::linear(4000.0, [1.0, 1.0, 0.9])],
        (0.0, 1.0),
    );
    let opacity = Piecewise::new(
        "opacity",
        vec![Node::linear(300.0, [0.0]), Node::linear(1200.0, [0.05]), Node::linear(4000.0, [0.5])],
        (0.0, 1.0),
    );
    let mut p = VolumeProperty::new(Classifier::Continuous {
        color: color.expect("valid colour function"),
        opacity: opacity.expect("valid opacity function"),
    });
    p.blend = blend;
    p.shading.enabled = blend == BlendMode::Composite;
    p
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("gpu_bench: {e}");
            std::process::exit(2);
        }
    };
    let ctx = match GpuContext::shared(args.adapter) {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("gpu_bench: {e}\n(no hardware GPU? `--adapter software` runs on Mesa's lavapipe, slowly)");
            std::process::exit(1);
        }
    };
    let a = ctx.adapter();
    println!("adapter: {} ({}, {}, {})", a.name, a.backend, a.device_type, a.driver);
    let mut renderer = GpuRenderer::new(ctx.clone());
    let timed = renderer.set_gpu_timing(true);
    println!("GPU time: {}", if timed { "timestamp queries" } else { "none (the device has no timestamp queries)" });
    for &n in &args.sizes {
        let t = Instant::now();
        let data = field(n);
        let volume = Volume::new(Grid::new([n, n, n]), VoxelSlice::U16(&data)).expect("volume");
        let (mib, image, ms) = ((data.len() * 2) >> 20, args.image, t.elapsed().as_secs_f64() * 1e3);
        println!("\n{n}^3 uint16 ({mib} MiB), image {image}x{image}; field made in {ms:.0} ms");
        let t = Instant::now();
        if let Err(e) = renderer.preload(&volume) {
            println!("  upload failed: {e}");
            continue;
        }
        println!("  upload: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        let skipping: &[bool] = if args.skip_both { &[true, false] } else { &[true] };
        for (blend, skip) in
            [BlendMode::Composite, BlendMode::MaximumIntensity].into_iter().flat_map(|b| skipping.iter().map(move |&s| (b, s)))
        {
            let property = property(blend);
            let mut camera = Camera::default();
            camera.reset(volume.grid.world_bounds(), 1.0).expect("reset");
            let view = |frame: usize| {
                let mut c = camera.clone();
                c.azimuth(30.0 + 7.0 * frame as f64).expect("azimuth");
                c.elevation_orthogonal(20.0).expect("elevation");
                let mut s = RenderSettings::new(args.image, args.image, c);
                s.empty_space_skipping = skip;
                s
            };
            let t = Instant::now();
            if let Err(e) = renderer.render(&volume, &property, &view(0)) {
                println!("  {blend:?}: {e}");
                continue;
            }
            let first = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            for f in 1..=args.frames {
                renderer.render(&volume, &property, &view(f)).expect("render");
            }
            let sync = t.elapsed().as_secs_f64() * 1e3 / args.frames as f64;
            let st = renderer.frame_times();
            let t = Instant::now();
            let mut received = 0;
            for f in 1..=args.frames {
                received += usize::from(renderer.render_pipelined(&volume, &property, &view(f)).expect("render").is_some());
            }
            received += usize::from(renderer.finish().expect("finish").is_some());
            let pipelined = t.elapsed().as_secs_f64() * 1e3 / received as f64;
            let label = match (blend == BlendMode::Composite, skip) {
                (true, true) => "composite+shading",
                (true, false) => "  without skipping",
                (false, true) => "MIP",
                (false, false) => "  without skipping",
            };
            print!("  {label:<18} first frame {first:7.1} ms   {sync:7.2} ms/frame (sync readback)   {pipelined:7.2} ms/frame (pipelined)");
            if args.cpu {
                let t = Instant::now();
                voxray_cpu::render(&volume, &property, &view(1), None).expect("cpu render");
                print!("   cpu {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
            }
            println!();
            let gpu = st.gpu_ms.map_or(String::new(), |ms| format!(", GPU (timestamps) {ms:.2} ms"));
            println!(
                "  {:<18} last sync frame: prepare {:.2} ms, submit {:.2} ms, wait {:.2} ms, readback {:.2} ms{gpu}",
                "", st.prepare_ms, st.submit_ms, st.wait_ms, st.readback_ms
            );
        }
        renderer.forget_volumes();
    }
    let s = renderer.stats();
    println!(
        "\nuploads: {} volumes ({} MiB), {} tables, {} frames",
        s.volume_uploads,
        s.volume_bytes >> 20,
        s.table_uploads,
        s.frames
    );
}
