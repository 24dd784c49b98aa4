// test/compute_probe.glsl -- a compute shader through ShaderLibrary.compute().
//
// Writes v[i] = i * SCALE (SCALE: float define) into the std430 buffer at binding 0.
#if defined COMPUTE_SHADER
layout(local_size_x = 4) in;

layout(std430, binding = 0) buffer Values {
    float v[];
};

void main() {
    uint i = gl_GlobalInvocationID.x;
    v[i] = float(i) * SCALE;
}
#endif
