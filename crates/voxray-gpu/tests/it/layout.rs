//! The records and constants the host shares with the shader: each WGSL struct bound as a
//! uniform or storage buffer has the size and field offsets of its `#[repr(C)]` twin in
//! `gpu_data.rs` (naga's layouter on the WGSL side, `offset_of!` on the Rust side), and each
//! WGSL constant equals the Rust constant it stands for. No GPU needed.

use naga::proc::Layouter;
use naga::{AddressSpace, Literal, Module, TypeInner};
use std::mem::{offset_of, size_of};
use voxray_gpu::gpu_data::{self, BrickTable, Frame, Layer};
use voxray_gpu::lightrays::{self as lit, LitFrame, LitLayer, LitLight};
use voxray_gpu::path::{self as gpu_path, PathFrame, PathLayer, PathLight};
use voxray_gpu::shaders::modules;

/// A Rust record's fields: (name, offset, size). The struct pattern (no `..`) makes the list
/// complete: a field added to the record and not here does not compile.
macro_rules! rust_fields {
    ($t:ident { $($f:ident),* $(,)? }) => {{
        let value = $t::default();
        let $t { $($f: _),* } = value;
        vec![$((stringify!($f), offset_of!($t, $f), std::mem::size_of_val(&value.$f))),*]
    }};
}

struct RustRecord {
    name: &'static str,
    size: usize,
    fields: Vec<(&'static str, usize, usize)>,
}

fn rust_records() -> Vec<RustRecord> {
    vec![
        RustRecord {
            name: "Frame",
            size: size_of::<Frame>(),
            fields: rust_fields!(Frame {
                right,
                half_w,
                up,
                half_h,
                forward,
                parallel,
                width,
                height,
                layer_count,
                early_termination_alpha,
                scene_mode,
                overlap,
                visible_count,
                scene_step,
                visible,
                row0,
                _pad,
            }),
        },
        RustRecord {
            name: "Layer",
            size: size_of::<Layer>(),
            fields: rust_fields!(Layer {
                index_from_world,
                world_grad,
                origin_index,
                step,
                right_index,
                inv_unit,
                up_index,
                data_lo,
                max_index,
                inv_data_span,
                crop_lo,
                has_crop,
                crop_hi,
                gradient_magnitude_scale,
                dims,
                blend,
                texel_origin,
                interpolation,
                lut_lo,
                lut_scale,
                lut_last,
                lut_labels,
                lut_offset,
                classify_first,
                shade,
                specular_power_int,
                ambient,
                diffuse,
                specular,
                specular_power,
                saturation_lo,
                saturation_hi,
                go_offset,
                go_count,
                iso_offset,
                iso_count,
                clip_offset,
                clip_count,
                texture_slot,
                mask_layer,
                mask_slot,
                mask_show_inside,
                blocks,
                blocks_offset,
                label_go_offset,
                mean_spacing,
                skip_mode,
                skip_offset,
                skip_blocks,
                skip_block,
            }),
        },
        RustRecord {
            name: "LitFrame",
            size: size_of::<LitFrame>(),
            fields: rust_fields!(LitFrame {
                mode,
                light_count,
                field_count,
                ambient,
                shadow_step,
                reach,
                min_tau,
                ao_step,
                ao_count,
                ao_steps,
                ao_strength,
                reach_samples,
                eye_world,
                _pad_0,
                fields,
                lights,
                layers,
                pass_first,
                pass_samples,
                _pad_1,
            }),
        },
        RustRecord {
            name: "LitLight",
            size: size_of::<LitLight>(),
            fields: rust_fields!(LitLight { vector_world, kind, color, intensity }),
        },
        RustRecord {
            name: "LitLayer",
            size: size_of::<LitLayer>(),
            fields: rust_fields!(LitLayer { world_from_index, index_from_world }),
        },
        RustRecord {
            name: "PathFrame",
            size: size_of::<PathFrame>(),
            fields: rust_fields!(PathFrame {
                position,
                aperture,
                right,
                half_w,
                up,
                half_h,
                forward,
                focus,
                environment_scale,
                anisotropy,
                width,
                height,
                seed,
                first_sample,
                spp,
                max_bounces,
                layer_count,
                light_count,
                parallel,
                show_environment,
                has_environment,
                row0,
                environment_width,
                environment_height,
                gradient_factor,
                specular,
                shininess,
                _pad,
            }),
        },
        RustRecord {
            name: "BrickTable",
            size: size_of::<BrickTable>(),
            fields: rust_fields!(BrickTable { bricks, brick, slots, page_offset }),
        },
        RustRecord {
            name: "PathLayer",
            size: size_of::<PathLayer>(),
            fields: rust_fields!(PathLayer { blocks, block, majorant_offset, voxel_offset, nearest, labels }),
        },
        RustRecord {
            name: "PathLight",
            size: size_of::<PathLight>(),
            fields: rust_fields!(PathLight { point, kind, edge_u, _pad_0, edge_v, _pad_1, radiance, _pad_2 }),
        },
    ]
}

/// Which modules must hold a shared constant.
#[derive(Clone, Copy, PartialEq)]
enum In {
    /// Every ray-caster module (the path module holds those of the files it shares, checked
    /// where present).
    All,
    /// The scene ray caster's.
    Scene,
    /// The path tracer's.
    Path,
    /// The modules that join the page table (`voxel_bricks.wgsl`): the exact single-volume ones
    /// (the fast mode samples one texture only).
    Bricks,
    /// The lit ray casters' (`shaders::LIT_FILES`).
    Lit,
}

/// The WGSL constants with the Rust constant each must equal, and the modules they must be in.
fn shared_constants() -> Vec<(&'static str, Literal, In)> {
    let u = |v: u32| Literal::U32(v);
    let (t, f) = (In::All, In::Scene);
    let mut out = vec![
        ("MAX_LAYERS", u(u32::try_from(gpu_data::MAX_LAYERS).expect("MAX_LAYERS")), t),
        ("BLEND_COMPOSITE", u(gpu_data::BLEND_COMPOSITE), t),
        ("BLEND_MAXIMUM", u(gpu_data::BLEND_MAXIMUM), t),
        ("BLEND_MINIMUM", u(gpu_data::BLEND_MINIMUM), t),
        ("BLEND_AVERAGE", u(gpu_data::BLEND_AVERAGE), t),
        ("BLEND_ADDITIVE", u(gpu_data::BLEND_ADDITIVE), t),
        ("BLEND_ISOSURFACE", u(gpu_data::BLEND_ISOSURFACE), t),
        ("INTERPOLATION_NEAREST", u(gpu_data::INTERPOLATION_NEAREST), t),
        ("INTERPOLATION_LINEAR", u(gpu_data::INTERPOLATION_LINEAR), t),
        ("INTERPOLATION_SMOOTH_LABELS", u(gpu_data::INTERPOLATION_SMOOTH_LABELS), t),
        ("NO_LABEL_GO", u(gpu_data::NO_LABEL_GO), t),
        ("SKIP_NONE", u(gpu_data::SKIP_NONE), t),
        ("SKIP_TRANSPARENT", u(gpu_data::SKIP_TRANSPARENT), t),
        ("SKIP_MAXIMUM", u(gpu_data::SKIP_MAXIMUM), t),
        ("SKIP_MINIMUM", u(gpu_data::SKIP_MINIMUM), t),
        // The smooth label mode reads the volume's min/max grid, built with the core's block size.
        ("BLOCK", u(u32::try_from(voxray_core::skip::BLOCK).expect("BLOCK")), t),
        ("SCENE_DEPTH", u(gpu_data::SCENE_DEPTH), f),
        ("SCENE_MAXIMUM", u(gpu_data::SCENE_MAXIMUM), f),
        ("SCENE_MINIMUM", u(gpu_data::SCENE_MINIMUM), f),
        ("SCENE_AVERAGE", u(gpu_data::SCENE_AVERAGE), f),
        ("SCENE_ADDITIVE", u(gpu_data::SCENE_ADDITIVE), f),
        ("OVERLAP_MIX", u(gpu_data::OVERLAP_MIX), f),
        ("NO_MASK", u(gpu_data::NO_MASK), f),
        ("MAX_LIGHTS", u(u32::try_from(lit::MAX_LIGHTS).expect("MAX_LIGHTS")), In::Lit),
        ("LIT_NONE", u(lit::LIT_NONE), In::Lit),
        ("LIT_SHADOWS", u(lit::LIT_SHADOWS), In::Lit),
        ("LIT_AO", u(lit::LIT_AO), In::Lit),
        ("LIT_LIGHT_DIRECTIONAL", u(lit::LIT_LIGHT_DIRECTIONAL), In::Lit),
        ("LIT_LIGHT_POINT", u(lit::LIT_LIGHT_POINT), In::Lit),
    ];
    // The page table of bricked volumes, in the single-volume modules only.
    out.push(("NO_SLOT", u(gpu_data::NO_SLOT), In::Bricks));
    out.push(("SLOT_BITS", u(gpu_data::SLOT_BITS), In::Bricks));
    out.extend([
        ("LIGHT_DIRECTIONAL", u(gpu_path::LIGHT_DIRECTIONAL), In::Path),
        ("LIGHT_POINT", u(gpu_path::LIGHT_POINT), In::Path),
        ("LIGHT_AREA", u(gpu_path::LIGHT_AREA), In::Path),
        ("MAX_PATH_LAYERS", u(u32::try_from(gpu_path::MAX_PATH_LAYERS).expect("MAX_PATH_LAYERS")), In::Path),
        // The core's clamp of a sample's opacity before its extinction, in f32.
        ("MAX_OPACITY", Literal::F32(voxray_core::path::medium::MAX_OPACITY as f32), In::Path),
    ]);
    out
}

/// WGSL constants with no host twin, and why.
const SHADER_ONLY: [&str; 4] = [
    // Stands in for f32::INFINITY inside the shader; the host never writes it.
    "BIG", // π for the phase function and the lights' solid angles (the host uses std::f64::consts::PI).
    "PI",
    // Which sampling mode a module was joined for (sampling_exact.wgsl or voxel_filtered.wgsl): the
    // host picks the module and writes no value.
    "FAST_SAMPLING",
    // The default of the pipeline constants of specialize.wgsl (the host sets them to a mode).
    "ANY_MODE",
];

fn parse(name: &str, source: &str) -> Module {
    naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name} does not parse:\n{}", e.emit_to_string_with_path(source, name)))
}

/// The structs bound as uniform or storage buffers (directly or as array elements), and the
/// structs inside them (members, or array members, of struct type).
fn bound_structs(module: &Module) -> Vec<naga::Handle<naga::Type>> {
    let mut out = Vec::new();
    let mut pending: Vec<naga::Handle<naga::Type>> = module
        .global_variables
        .iter()
        .filter(|(_, var)| matches!(var.space, AddressSpace::Uniform | AddressSpace::Storage { .. }))
        .map(|(_, var)| var.ty)
        .collect();
    while let Some(mut ty) = pending.pop() {
        if let TypeInner::Array { base, .. } = module.types[ty].inner {
            ty = base;
        }
        if let TypeInner::Struct { members, .. } = &module.types[ty].inner {
            if !out.contains(&ty) {
                out.push(ty);
                pending.extend(members.iter().map(|m| m.ty));
            }
        }
    }
    out
}

/// The Rust field (and the byte offset inside it) that WGSL member `name` stands for: the field
/// of that name, or element `k` of array field `base` for a member `base_k` (WGSL has no arrays
/// of vec4 rows inside a uniform struct that keep the record's layout, so matrices are rows).
fn rust_field_for<'r>(record: &'r RustRecord, name: &str, wgsl_size: usize) -> Option<(&'r str, usize, usize)> {
    if let Some(&(f, offset, size)) = record.fields.iter().find(|(f, _, _)| *f == name) {
        return Some((f, offset, size));
    }
    let (base, k) = name.rsplit_once('_')?;
    let k: usize = k.parse().ok()?;
    let &(f, offset, size) = record.fields.iter().find(|(f, _, _)| *f == base)?;
    (size % wgsl_size == 0 && (k + 1) * wgsl_size <= size).then_some((f, offset + k * wgsl_size, wgsl_size))
}

/// Every difference between WGSL struct `ty` of `module` and its Rust twin, as messages.
fn layout_differences(module: &Module, layouter: &Layouter, ty: naga::Handle<naga::Type>) -> Vec<String> {
    let t = &module.types[ty];
    let name = t.name.clone().unwrap_or_default();
    let records = rust_records();
    let Some(record) = records.iter().find(|r| r.name == name) else {
        return vec![format!("WGSL struct {name} is bound as a buffer but has no Rust twin in this test")];
    };
    let TypeInner::Struct { members, .. } = &t.inner else { unreachable!("bound_structs returns structs") };
    let mut errors = Vec::new();
    let wgsl_size = layouter[ty].size as usize;
    if wgsl_size != record.size {
        errors.push(format!("{name}: WGSL size {wgsl_size}, Rust size {}", record.size));
    }
    // The bytes of each Rust field that some WGSL member covers.
    let mut covered: Vec<usize> = vec![0; record.fields.len()];
    for m in members {
        let member = m.name.clone().unwrap_or_default();
        let size = layouter[m.ty].size as usize;
        match rust_field_for(record, &member, size) {
            None => errors.push(format!("{name}.{member} (WGSL offset {}) has no Rust field of that name", m.offset)),
            Some((field, offset, rust_size)) => {
                if offset != m.offset as usize {
                    errors.push(format!("{name}.{member}: WGSL offset {}, Rust offset {offset} (field {field})", m.offset));
                }
                if rust_size != size {
                    errors.push(format!("{name}.{member}: WGSL size {size}, Rust size {rust_size} (field {field})"));
                }
                let i = record.fields.iter().position(|(f, _, _)| *f == field).expect("field");
                covered[i] += size;
            }
        }
    }
    for (i, &(field, _, size)) in record.fields.iter().enumerate() {
        if covered[i] != size {
            errors.push(format!("{name}: Rust field {field} ({size} bytes) has {} bytes of WGSL members", covered[i]));
        }
    }
    errors
}

#[test]
fn every_shared_struct_has_the_layout_of_its_rust_twin() {
    for (name, _, source, _) in modules() {
        let module = parse(&name, &source);
        let mut layouter = Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let structs = bound_structs(&module);
        let names: Vec<_> = structs.iter().map(|&t| module.types[t].name.clone().unwrap_or_default()).collect();
        assert!(names.contains(&"Frame".into()) && names.contains(&"Layer".into()), "{name}: bound structs {names:?}");
        let errors: Vec<String> = structs.iter().flat_map(|&t| layout_differences(&module, &layouter, t)).collect();
        assert!(errors.is_empty(), "{name}: the WGSL records differ from gpu_data.rs:\n  {}", errors.join("\n  "));
        // The layer array's stride is the Rust record's size, and its length `MAX_LAYERS`.
        let layers = module.global_variables.iter().find(|(_, v)| v.name.as_deref() == Some("layers")).expect("layers").1;
        let TypeInner::Array { stride, size, .. } = module.types[layers.ty].inner else { panic!("{name}: layers is no array") };
        assert_eq!(stride as usize, size_of::<Layer>(), "{name}: stride of layers");
        let naga::ArraySize::Constant(n) = size else { panic!("{name}: layers has no constant length") };
        assert_eq!(n.get() as usize, gpu_data::MAX_LAYERS, "{name}: length of layers");
    }
}

#[test]
fn every_shared_constant_equals_the_hosts() {
    let shared = shared_constants();
    for (name, files, source, entry) in modules() {
        let module = parse(&name, &source);
        let bricks = files.contains(&voxray_gpu::shaders::BRICKS_FILE);
        let lit = files.contains(&voxray_gpu::shaders::LIT_FILES[0]);
        let scene = entry == voxray_gpu::shaders::SCENE_ENTRY_POINT;
        let path = entry == voxray_gpu::shaders::PATH_ENTRY_POINT;
        let mut seen = Vec::new();
        for (_, c) in module.constants.iter() {
            let constant = c.name.clone().unwrap_or_default();
            if SHADER_ONLY.contains(&constant.as_str()) {
                continue;
            }
            let Some((_, rust, _)) = shared.iter().find(|(n, _, _)| *n == constant) else {
                panic!(
                    "{name}: WGSL constant {constant} has no Rust twin (add it to this test, or to SHADER_ONLY with a reason)"
                );
            };
            let naga::Expression::Literal(wgsl) = module.global_expressions[c.init] else {
                panic!("{name}: WGSL constant {constant} is not a literal");
            };
            assert_eq!(wgsl, *rust, "{name}: WGSL constant {constant} differs from the Rust one");
            seen.push(constant);
        }
        for (constant, _, wanted) in &shared {
            let here = match wanted {
                In::All => !path,
                In::Scene => scene,
                In::Path => path,
                In::Bricks => bricks,
                In::Lit => lit,
            };
            if here {
                assert!(seen.iter().any(|s| s == constant), "{name}: no WGSL constant {constant}");
            }
        }
    }
}
