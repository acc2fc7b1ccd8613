// Pipeline specialisation: the blend mode, the interpolation, shading, the classify order and
// gradient opacity a single volume's pipeline is built for (`context.rs`, `Specialization`), as pipeline constants, so that the shader compiler
// drops every other mode's code: lavapipe pays on every sample for code the sample never runs
// (docs/gpu.md "Speed"). ANY_MODE, the default and the scene module's, reads them from the layer
// record instead.

override PIPELINE_BLEND: u32 = 0xffffffffu;
override PIPELINE_INTERPOLATION: u32 = 0xffffffffu;
// 0 or 1, as `Layer::shade` and `Layer::classify_first`.
override PIPELINE_SHADE: u32 = 0xffffffffu;
override PIPELINE_CLASSIFY_FIRST: u32 = 0xffffffffu;
// 0 or 1: whether the layer has a gradient-opacity function (`Layer::go_count` > 0). Without one
// an unshaded pipeline has no gradient code at all (lavapipe runs the code of a branch no lane
// takes: bench/RESULTS.md, Session 19).
override PIPELINE_GRADIENT_OPACITY: u32 = 0xffffffffu;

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

// Whether the current layer is shaded (`Layer::shade`).
fn layer_shade() -> bool {
    if (PIPELINE_SHADE != ANY_MODE) {
        return PIPELINE_SHADE != 0u;
    }
    return layers[li].shade != 0u;
}

// Whether the current layer classifies before interpolating (`Layer::classify_first`).
fn layer_classify_first() -> bool {
    if (PIPELINE_CLASSIFY_FIRST != ANY_MODE) {
        return PIPELINE_CLASSIFY_FIRST != 0u;
    }
    return layers[li].classify_first != 0u;
}

// Whether the current layer has a gradient-opacity function (`Layer::go_count` > 0).
fn layer_has_gradient_opacity() -> bool {
    if (PIPELINE_GRADIENT_OPACITY != ANY_MODE) {
        return PIPELINE_GRADIENT_OPACITY != 0u;
    }
    return layers[li].go_count > 0u;
}
