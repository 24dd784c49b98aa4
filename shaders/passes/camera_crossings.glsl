// passes/camera_crossings.glsl -- the per-pixel crossing lists that passes/camera_media.glsl
// fills (raster) and passes/camera_layers.glsl sorts into layers (compute).
// Defines: MAX_CROSSINGS, COUNT_BINDING, ENTRY_BINDING, SCATTER_BINDING.

layout(std430, binding = COUNT_BINDING) buffer CountBlock {
    uint counts[];  // crossings recorded per pixel (may exceed MAX_CROSSINGS: those are lost)
};
layout(std430, binding = ENTRY_BINDING) buffer EntryBlock {
    vec4 entries[];   // per pixel, MAX_CROSSINGS slots: (t [m], change of sigma_t rgb)
};
layout(std430, binding = SCATTER_BINDING) buffer ScatterBlock {
    float scatter_changes[];  // per pixel and slot: change of the scattering flag
};

