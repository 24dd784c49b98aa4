// passes/overlay.glsl -- text and panels over the window: instanced screen-space quads.
//
// One instance per glyph or panel, four vertices (a triangle strip). A glyph quad covers one
// atlas cell scaled by u_scale; its fragments fetch the cell's coverage texel exactly
// (texelFetch, no filtering), so text stays crisp at integer scales. A panel (in_glyph < 0)
// is a solid rectangle. Colours have straight alpha; the pass blends them with
// SRC_ALPHA, ONE_MINUS_SRC_ALPHA over the displayed image.
//
// Inputs (per instance; see beamviz/viewer/overlay.py OVERLAY_INSTANCE_DTYPE):
//   in_rect   left, top, width, height in window pixels (y down from the top edge)
//   in_glyph  atlas cell index (codes 32..127 -> 0..95), or -1 for a solid panel
//   in_color  RGBA, straight alpha
// Uniforms: u_screen (framebuffer size, px), u_atlas (R8 coverage, row 0 = top of the
// sheet), u_cell (atlas cell size, px), u_columns (cells per atlas row), u_scale (>= 1).

#if defined VERTEX_SHADER

layout(location = 0) in vec4 in_rect;
layout(location = 1) in float in_glyph;
layout(location = 2) in vec4 in_color;

uniform vec2 u_screen;

out vec2 v_local;       // pixels from the quad's top-left corner
flat out float v_glyph;
flat out vec4 v_color;

void main() {
    vec2 corner = vec2(gl_VertexID & 1, gl_VertexID >> 1);  // strip: (0,0) (1,0) (0,1) (1,1)
    vec2 pixel = in_rect.xy + corner * in_rect.zw;
    v_local = corner * in_rect.zw;
    v_glyph = in_glyph;
    v_color = in_color;
    gl_Position = vec4(pixel.x / u_screen.x * 2.0 - 1.0, 1.0 - pixel.y / u_screen.y * 2.0,
                       0.0, 1.0);
}

#endif

#if defined FRAGMENT_SHADER

in vec2 v_local;
flat in float v_glyph;
flat in vec4 v_color;

uniform sampler2D u_atlas;
uniform vec2 u_cell;
uniform int u_columns;
uniform float u_scale;

out vec4 out_color;

void main() {
    float coverage = 1.0;
    if (v_glyph >= 0.0) {
        int glyph = int(v_glyph + 0.5);
        ivec2 cell = ivec2(glyph % u_columns, glyph / u_columns);
        ivec2 inside = clamp(ivec2(floor(v_local / u_scale)), ivec2(0), ivec2(u_cell) - 1);
        coverage = texelFetch(u_atlas, cell * ivec2(u_cell) + inside, 0).r;
    }
    float alpha = v_color.a * coverage;
    if (alpha <= 0.0) {
        discard;
    }
    out_color = vec4(v_color.rgb, alpha);
}

#endif
