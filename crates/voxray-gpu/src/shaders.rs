//! The WGSL sources, embedded at build time, and how they are put together.
//!
//! The shader is split as voxray-core is: one file in `src/shaders/` per core module it ports
//! (`sample.wgsl` ports `sample`, `render_classify.wgsl` ports `render::classify`, ...). A module
//! is those files joined in dependency order (each file uses only what the files before it
//! define): `frame.wgsl` (the records, bindings and shared constants), for a single volume
//! `voxel_bricks.wgsl` (the page table of bricked volumes), a voxel prelude that
//! binds the textures and defines `fetch(ijk) -> f32` and `mask_bit`, then the ray caster
//! ([`caster_files`]). A single volume's module ([`compose`]) takes its texel kind's prelude and
//! ends with `render_layer.wgsl` (the entry point `main`); a scene's ([`compose_scene`]) takes
//! the scene prelude and adds `scene.wgsl` (the entry point `main_scene`).

/// The sample type of a single volume's texture, which picks the prelude (and the pipeline).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TexelKind {
    /// `texture_3d<f32>`: R32Float.
    Float,
    /// `texture_3d<u32>`: R8Uint, R16Uint.
    Uint,
    /// `texture_3d<i32>`: R8Sint, R16Sint.
    Sint,
}

impl TexelKind {
    pub const ALL: [TexelKind; 3] = [TexelKind::Float, TexelKind::Uint, TexelKind::Sint];

    /// The prelude's file name and source.
    pub fn prelude(self) -> (&'static str, &'static str) {
        let name = match self {
            TexelKind::Float => "voxel_float.wgsl",
            TexelKind::Uint => "voxel_uint.wgsl",
            TexelKind::Sint => "voxel_sint.wgsl",
        };
        (name, source(name))
    }

    /// Index of the kind in a scene's texture slots (`4 * index + n`, see voxel_scene.wgsl).
    pub fn slot_base(self) -> usize {
        match self {
            TexelKind::Float => 0,
            TexelKind::Uint => 1,
            TexelKind::Sint => 2,
        }
    }
}

macro_rules! wgsl_files {
    ($($name:literal),* $(,)?) => {
        [$(($name, include_str!(concat!("shaders/", $name)))),*]
    };
}

/// Every `.wgsl` file of the crate, by file name (the shader test checks that this list matches
/// the files in `src/shaders/`), in the order the modules join them: `frame.wgsl`, the preludes
/// (a module takes one; every module but the fast one adds `sampling_exact.wgsl`), the ray caster ([`caster_files`]), `scene.wgsl` (scenes only), and the
/// path tracer's prelude and files ([`path_files`]).
pub const WGSL_FILES: [(&str, &str); 32] = wgsl_files![
    "frame.wgsl",
    "voxel_bricks.wgsl",
    "voxel_float.wgsl",
    "voxel_uint.wgsl",
    "voxel_sint.wgsl",
    "voxel_scene.wgsl",
    "voxel_filtered.wgsl",
    "sampling_exact.wgsl",
    "sample.wgsl",
    "sample_labels.wgsl",
    "transfer.wgsl",
    "skip.wgsl",
    "mask.wgsl",
    "specialize.wgsl",
    "render_ray.wgsl",
    "render_samples.wgsl",
    "render_shade.wgsl",
    "render_headlight.wgsl",
    "lightrays.wgsl",
    "render_lit.wgsl",
    "render_classify.wgsl",
    "render_composite.wgsl",
    "render_extreme.wgsl",
    "render_project.wgsl",
    "render_layer.wgsl",
    "scene.wgsl",
    "path_frame.wgsl",
    "path_rng.wgsl",
    "path_medium.wgsl",
    "path_scatter.wgsl",
    "path_lights.wgsl",
    "path_trace.wgsl",
];

/// The file every module starts with: the records, the bindings and the shared constants.
pub const FRAME_FILE: &str = "frame.wgsl";
/// The page table of bricked volumes, joined before a single volume's prelude (scenes refuse
/// bricked volumes, so their module has none).
pub const BRICKS_FILE: &str = "voxel_bricks.wgsl";
/// The scene prelude: a scene's texture slots and `fetch` by slot.
pub const SCENE_PRELUDE: &str = "voxel_scene.wgsl";
/// The fast sampling mode's prelude: a filterable texture, a linear sampler, `fetch` and
/// `filtered_trilinear` (`Sampling::Fast`, single volumes only).
pub const FILTERED_PRELUDE: &str = "voxel_filtered.wgsl";
/// Joined after every other prelude: trilinear samples blended by hand (`FAST_SAMPLING` false).
pub const EXACT_SAMPLING: &str = "sampling_exact.wgsl";
/// The path tracer's prelude: its records, bindings and `fetch` from a storage buffer.
pub const PATH_PRELUDE: &str = "path_frame.wgsl";
/// The path tracer after its prelude and the sampling and table files it shares with the ray
/// caster, in dependency order (`path_trace.wgsl` holds the entry point).
const PATH_TRACER: [&str; 5] = ["path_rng.wgsl", "path_medium.wgsl", "path_scatter.wgsl", "path_lights.wgsl", "path_trace.wgsl"];
/// The ray caster's files the path tracer reuses: sampling, label weights, the table lookup.
const PATH_SHARED: [&str; 3] = ["sample.wgsl", "sample_labels.wgsl", "transfer.wgsl"];
/// The entry point of the path tracer.
pub const PATH_ENTRY_POINT: &str = "main_path";
/// The scene integrator, after the ray caster.
pub const SCENE_FILE: &str = "scene.wgsl";
/// Where the ray caster's files sit in [`WGSL_FILES`]: after the preludes, before `scene.wgsl`.
const CASTER: std::ops::Range<usize> = 8..25;

/// The files only the lit modules hold (`lighting="shadows"`, `"ao"`: the lighting rays and
/// their shading hook), and the headlight's hook, which they replace. Frames without lighting
/// rays take a module without the rays' code, so that it compiles as fast as before them.
pub const LIT_FILES: [&str; 2] = ["lightrays.wgsl", "render_lit.wgsl"];
pub const HEADLIGHT_FILE: &str = "render_headlight.wgsl";

/// The ray caster after the prelude, in dependency order, up to the single-volume entry point
/// (`render_layer.wgsl`): the headlight's files.
pub fn caster_files() -> impl Iterator<Item = &'static str> {
    WGSL_FILES[CASTER].iter().map(|(name, _)| *name).filter(|n| !LIT_FILES.contains(n))
}

/// [`caster_files`] of the lit modules: the lighting rays' files instead of the headlight's hook.
pub fn lit_caster_files() -> impl Iterator<Item = &'static str> {
    WGSL_FILES[CASTER].iter().map(|(name, _)| *name).filter(|n| *n != HEADLIGHT_FILE)
}

/// The entry point of the single-volume ray caster.
pub const ENTRY_POINT: &str = "main";
/// The entry point of the scene ray caster.
pub const SCENE_ENTRY_POINT: &str = "main_scene";

/// The source of the embedded file `name` (one of [`WGSL_FILES`]).
///
/// # Panics
/// When `name` is not one of them: the lists above name only embedded files.
pub fn source(name: &str) -> &'static str {
    match WGSL_FILES.iter().find(|(n, _)| *n == name) {
        Some((_, source)) => source,
        None => panic!("{name} is not an embedded WGSL file"),
    }
}

/// [`caster_files`] or, with `lit`, [`lit_caster_files`].
fn caster_files_of(lit: bool) -> Vec<&'static str> {
    if lit {
        lit_caster_files().collect()
    } else {
        caster_files().collect()
    }
}

/// The files of the module for single volumes of sample type `kind`, in the order they are joined.
pub fn volume_files(kind: TexelKind) -> Vec<&'static str> {
    volume_files_of(kind, false)
}

/// [`volume_files`], or with `lit` the lit module's (the lighting rays in place of the
/// headlight's hook).
pub fn volume_files_of(kind: TexelKind, lit: bool) -> Vec<&'static str> {
    let mut files = vec![FRAME_FILE, BRICKS_FILE, kind.prelude().0, EXACT_SAMPLING];
    files.extend(caster_files_of(lit));
    files
}

/// The files of the fast sampling mode's module for single volumes (with `lit`, the lit
/// module's), in the order they are joined.
pub fn filtered_files(lit: bool) -> Vec<&'static str> {
    let mut files = vec![FRAME_FILE, FILTERED_PRELUDE];
    files.extend(caster_files_of(lit));
    files
}

/// The fast sampling mode's module ([`filtered_files`] joined).
pub fn compose_filtered(lit: bool) -> String {
    join(&filtered_files(lit))
}

/// The files of the scene module, in the order they are joined.
pub fn scene_files() -> Vec<&'static str> {
    let mut files = vec![FRAME_FILE, SCENE_PRELUDE, EXACT_SAMPLING];
    files.extend(caster_files());
    files.push(SCENE_FILE);
    files
}

/// [`scene_files`] of the lit module.
pub fn lit_scene_files() -> Vec<&'static str> {
    let mut files = vec![FRAME_FILE, SCENE_PRELUDE, EXACT_SAMPLING];
    files.extend(lit_caster_files());
    files.push(SCENE_FILE);
    files
}

/// The module for single volumes of sample type `kind`, lit or not ([`volume_files_of`] joined).
pub fn compose_volume(kind: TexelKind, lit: bool) -> String {
    join(&volume_files_of(kind, lit))
}

/// The lit module for scenes ([`lit_scene_files`] joined).
pub fn compose_lit_scene() -> String {
    join(&lit_scene_files())
}

/// The files of the path tracer's module (`lighting="path"`), in the order they are joined: the
/// records, its prelude, the sampling and table files of the ray caster, then its own.
pub fn path_files() -> Vec<&'static str> {
    let mut files = vec![FRAME_FILE, PATH_PRELUDE, EXACT_SAMPLING];
    files.extend(PATH_SHARED);
    files.extend(PATH_TRACER);
    files
}

/// The path tracer's module ([`path_files`] joined).
pub fn compose_path() -> String {
    join(&path_files())
}

/// Names a folder whose `.wgsl` files replace the embedded ones when a module is joined: for
/// timing an edited shader (a piece cut out, a variant) with the built library, without a
/// rebuild (docs/gpu.md "Speed"). A file missing there is taken from the embedded set.
pub const WGSL_DIR_VAR: &str = "VOXRAY_WGSL_DIR";

fn join(files: &[&str]) -> String {
    let dir = std::env::var_os(WGSL_DIR_VAR).map(std::path::PathBuf::from);
    let mut joined = String::new();
    for f in files {
        match dir.as_ref().and_then(|d| std::fs::read_to_string(d.join(f)).ok()) {
            Some(edited) => joined.push_str(&edited),
            None => joined.push_str(source(f)),
        }
        joined.push('\n');
    }
    joined
}

/// The module for single volumes of sample type `kind` ([`volume_files`] joined).
pub fn compose(kind: TexelKind) -> String {
    join(&volume_files(kind))
}

/// The module for scenes ([`scene_files`] joined).
pub fn compose_scene() -> String {
    join(&scene_files())
}

/// Every module the crate compiles: (name, the files it is made of, source, entry point).
pub fn modules() -> Vec<(String, Vec<&'static str>, String, &'static str)> {
    let mut out: Vec<_> =
        TexelKind::ALL.iter().map(|&k| (format!("{k:?} volume"), volume_files(k), compose(k), ENTRY_POINT)).collect();
    out.push(("filtered volume".into(), filtered_files(false), compose_filtered(false), ENTRY_POINT));
    out.extend(
        TexelKind::ALL
            .iter()
            .map(|&k| (format!("{k:?} volume, lit"), volume_files_of(k, true), compose_volume(k, true), ENTRY_POINT)),
    );
    out.push(("filtered volume, lit".into(), filtered_files(true), compose_filtered(true), ENTRY_POINT));
    out.push(("scene".into(), scene_files(), compose_scene(), SCENE_ENTRY_POINT));
    out.push(("scene, lit".into(), lit_scene_files(), compose_lit_scene(), SCENE_ENTRY_POINT));
    out.push(("path".into(), path_files(), compose_path(), PATH_ENTRY_POINT));
    out
}
