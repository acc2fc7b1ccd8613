// Bricked volumes: the page table between a voxel index and its texel in the brick pool, the
// port of nothing in the core (the CPU reads every volume as one array). Joined after
// frame.wgsl and before the voxel prelude, whose `fetch` asks `brick_texel` where voxel `ijk`
// of the current layer lies (see bricks.rs for the host side).
//
// A volume longer than the adapter's 3D texture limit along some axis is cut into bricks of
// `brick`³ voxels; each brick whose voxels are not all one value gets a slot of the pool (one 3D
// texture in the volume's format, within the limit), and the page table (`brick_pages`, x-fastest
// over the bricks) gives per brick its slot, or NO_SLOT and the value of its voxels. Every voxel
// fetch is translated on its own, so a trilinear cell or gradient stencil that straddles a brick
// face reads each voxel from the brick that holds it: the values are those of the un-bricked
// texture, hence the same bits, with no apron (a copy of the neighbours' voxels around each
// brick) and nothing left to a sample's "home" brick.

// Keep in sync with `gpu_data::BrickTable`.
struct BrickTable {
    bricks: vec3<u32>,
    brick: u32,
    slots: vec3<u32>,
    page_offset: u32,
}

// Bindings 9 and 29 (keep in sync with `context.rs` and `renderer.rs`): one table per layer, and
// every bricked layer's page entries (slot, value bits).
@group(0) @binding(9) var<storage, read> brick_tables: array<BrickTable, MAX_LAYERS>;
@group(0) @binding(29) var<storage, read> brick_pages: array<vec2<u32>>;

// Whether the pipeline reads a bricked volume: a pipeline constant, so the pipelines of volumes
// in one texture compile without the page table (`PipelineKind::BrickedVolume` sets it).
override BRICKED: bool = false;

// `gpu_data::NO_SLOT`: a brick of one value, which has no pool slot.
const NO_SLOT: u32 = 0xffffffffu;
// `gpu_data::SLOT_BITS`: a page entry packs its slot's coordinates, x | y << 10 | z << 20.
const SLOT_BITS: u32 = 10u;

// Where a voxel lies: its texel in the pool, unless `constant`: then its brick holds one value,
// `value` (and `texel` is no texel of the pool).
struct BrickTexel {
    texel: vec3<i32>,
    constant: bool,
    value: f32,
}

// The texel of voxel `ijk` (inside the grid) of the current layer `layers[li]`. Straight-line
// code (brick edges are powers of two, slots are packed coordinates): it is inlined at every
// voxel fetch, and branches there multiply the shader's compile time on lavapipe.
fn brick_texel(ijk: vec3<i32>) -> BrickTexel {
    let edge = brick_tables[li].brick;
    let shift = vec3<u32>(countTrailingZeros(edge));
    let v = vec3<u32>(ijk);
    let k = v >> shift;
    let nb = brick_tables[li].bricks;
    let page = brick_pages[brick_tables[li].page_offset + (k.z * nb.y + k.y) * nb.x + k.x];
    let mask = (1u << SLOT_BITS) - 1u;
    let slot = (vec3<u32>(page.x) >> vec3<u32>(0u, SLOT_BITS, 2u * SLOT_BITS)) & vec3<u32>(mask);
    let texel = vec3<i32>((slot << shift) | (v & vec3<u32>(edge - 1u)));
    return BrickTexel(texel, page.x == NO_SLOT, bitcast<f32>(page.y));
}
