// Counter-based random numbers: the port of voxray-core's `path::rng`, bit for bit in u32
// arithmetic (WGSL's u32 multiplication and addition wrap, as `wrapping_mul`/`wrapping_add`), so
// the GPU draws the same numbers as the CPU for the same (seed, pixel, sample, bounce, draw).

// Mirrors `rng::pcg`.
fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// `Rng`'s state, one stream per invocation.
var<private> rng_path: u32;
var<private> rng_key: u32;
var<private> rng_counter: u32;

// Mirrors `Rng::bounce`.
fn rng_bounce(bounce: u32) {
    rng_key = pcg(rng_path ^ pcg(bounce + 0x9e3779b9u));
    rng_counter = 0u;
}

// Mirrors `Rng::new`.
fn rng_new(seed: u32, pixel: u32, sample: u32) {
    rng_path = pcg(seed ^ pcg(pixel ^ pcg(sample)));
    rng_bounce(0u);
}

// Mirrors `Rng::next_u32`.
fn rng_next_u32() -> u32 {
    let h = pcg(rng_key + pcg(rng_counter));
    rng_counter = rng_counter + 1u;
    return h;
}

// Mirrors `Rng::uniform`: 24 random bits, exact in f32.
fn rng_uniform() -> f32 {
    return f32(rng_next_u32() >> 8u) * (1.0 / 16777216.0);
}
