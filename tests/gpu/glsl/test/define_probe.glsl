// test/define_probe.glsl -- writes defines injected from Python, to check their formatting.
//
// Needs defines F_VALUE (float), I_VALUE (int), B_VALUE (bool) and an override of
// PARALLEL_EPS. out_value = (F_VALUE, I_VALUE, B_VALUE, PARALLEL_EPS) on the pixel at x = 0,
// and on x = 1 the GLSL type each define was parsed as (1 = float, 2 = int) for F_VALUE,
// I_VALUE, PARALLEL_EPS, plus RADIUS_MIN (left at its default).
#if defined VERTEX_SHADER
#include "test/fullscreen.glsl"
#endif

#if defined FRAGMENT_SHADER
#include "common/constants.glsl"

out vec4 out_value;

// Overloads tell the literal's type: GLSL would convert an int to float silently.
float kind(float x) { return 1.0; }
float kind(int x) { return 2.0; }

void main() {
    if (int(gl_FragCoord.x) == 0) {
        out_value = vec4(F_VALUE, float(I_VALUE), float(B_VALUE), PARALLEL_EPS);
    } else {
        out_value = vec4(kind(F_VALUE), kind(I_VALUE), kind(PARALLEL_EPS), RADIUS_MIN);
    }
}
#endif
