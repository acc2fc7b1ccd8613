//! The WGSL sources, embedded at build time, and how they are put together.
//!
//! `raycast.wgsl` holds the ray caster; it reads voxels through `fetch(ijk) -> f32` (and mask
//! bits through `mask_bit`), which a voxel prelude defines. A single volume's module is its
//! texel kind's prelude followed by the ray caster ([`compose`]); a scene's is the scene prelude,
//! the ray caster and the scene integrator ([`compose_scene`]).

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
        match self {
            TexelKind::Float => ("voxels_float.wgsl", VOXELS_FLOAT),
            TexelKind::Uint => ("voxels_uint.wgsl", VOXELS_UINT),
            TexelKind::Sint => ("voxels_sint.wgsl", VOXELS_SINT),
        }
    }

    /// Index of the kind in a scene's texture slots (`4 * index + n`, see voxels_scene.wgsl).
    pub fn slot_base(self) -> usize {
        match self {
            TexelKind::Float => 0,
            TexelKind::Uint => 1,
            TexelKind::Sint => 2,
        }
    }
}

pub const RAYCAST: &str = include_str!("raycast.wgsl");
pub const SCENE: &str = include_str!("scene.wgsl");
pub const VOXELS_FLOAT: &str = include_str!("voxels_float.wgsl");
pub const VOXELS_UINT: &str = include_str!("voxels_uint.wgsl");
pub const VOXELS_SINT: &str = include_str!("voxels_sint.wgsl");
pub const VOXELS_SCENE: &str = include_str!("voxels_scene.wgsl");

/// Every `.wgsl` file of the crate, by file name (the shader test checks that this list matches
/// the files in `src/`).
pub const WGSL_FILES: [(&str, &str); 6] = [
    ("raycast.wgsl", RAYCAST),
    ("scene.wgsl", SCENE),
    ("voxels_float.wgsl", VOXELS_FLOAT),
    ("voxels_uint.wgsl", VOXELS_UINT),
    ("voxels_sint.wgsl", VOXELS_SINT),
    ("voxels_scene.wgsl", VOXELS_SCENE),
];

/// The entry point of the single-volume ray caster.
pub const ENTRY_POINT: &str = "main";
/// The entry point of the scene ray caster.
pub const SCENE_ENTRY_POINT: &str = "main_scene";

fn join(files: &[&str]) -> String {
    let mut source = String::with_capacity(files.iter().map(|f| f.len() + 1).sum());
    for f in files {
        source.push_str(f);
        source.push('\n');
    }
    source
}

/// The module for single volumes of sample type `kind`: its prelude, then the ray caster.
pub fn compose(kind: TexelKind) -> String {
    join(&[kind.prelude().1, RAYCAST])
}

/// The module for scenes: the scene prelude, the ray caster and the scene integrator.
pub fn compose_scene() -> String {
    join(&[VOXELS_SCENE, RAYCAST, SCENE])
}

/// Every module the crate compiles: (name, the files it is made of, source, entry point).
pub fn modules() -> Vec<(String, Vec<&'static str>, String, &'static str)> {
    let mut out: Vec<_> = TexelKind::ALL
        .iter()
        .map(|&k| (format!("{k:?} volume"), vec![k.prelude().0, "raycast.wgsl"], compose(k), ENTRY_POINT))
        .collect();
    out.push(("scene".into(), vec!["voxels_scene.wgsl", "raycast.wgsl", "scene.wgsl"], compose_scene(), SCENE_ENTRY_POINT));
    out
}
