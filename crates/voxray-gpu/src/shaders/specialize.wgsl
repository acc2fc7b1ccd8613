// Pipeline specialisation: the blend mode and the interpolation a single volume's pipeline is
// built for (`context.rs`, `Specialization`), as pipeline constants, so that the shader compiler
// drops every other mode's code: lavapipe pays on every sample for code the sample never runs
// (docs/gpu.md "Speed"). ANY_MODE, the default and the scene module's, reads them from the layer
// record instead.

override PIPELINE_BLEND: u32 = 0xffffffffu;
override PIPELINE_INTERPOLATION: u32 = 0xffffffffu;

// The value of a pipeline constant that leaves the choice to the layer record.
const ANY_MODE: u32 = 0xffffffffu;

// The current layer's blend mode (`Layer::blend`).
fn layer_blend() -> u32 {
    if (PIPELINE_BLEND != ANY_MODE) {
        return PIPELINE_BLEND;
    }
    return layers[li].blend;
}

// The current layer's interpolation (`Layer::interpolation`).
fn layer_interpolation() -> u32 {
    if (PIPELINE_INTERPOLATION != ANY_MODE) {
        return PIPELINE_INTERPOLATION;
    }
    return layers[li].interpolation;
}
