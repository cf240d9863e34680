#version 450
// Vertex stage of bark and leaves for every pass (shadow, early-Z, main); the GLSL twin of
// wgsl/tree.vert.wgsl.  Template variables:
//   WIND_IN_VERTEX  0: read the animation pass's output (position, normal, tangent as vec4,
//                      48-byte interleaved stride); 1: evaluate the wind here, per pass.
//   LEAVES          0 bark, 1 leaves (with WIND_IN_VERTEX, adds the pivot attribute).
#define WIND_IN_VERTEX {{ WIND_IN_VERTEX }}
#define LEAVES {{ LEAVES }}

#include "frame.glsl"

#if WIND_IN_VERTEX
#include "wind.glsl"
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
#else
layout(location = 0) in vec4 in_position;
layout(location = 1) in vec4 in_normal;
#endif
layout(location = 2) in vec4 in_tangent;
layout(location = 3) in vec2 in_uv;
layout(location = 4) in vec4 in_color;      // COLOR_0 (AO), front side
layout(location = 5) in vec4 in_color_back; // _VEGBAKE_AO_BACK (leaves; bark: = COLOR_0)
#if WIND_IN_VERTEX
layout(location = 6) in vec4 in_weights;   // _VEGBAKE_WIND_WEIGHTS
layout(location = 7) in vec4 in_rows;      // _VEGBAKE_WIND_ROWS
#if LEAVES
layout(location = 8) in vec4 in_pivot;     // _VEGBAKE_LEAF_PIVOT
#endif
layout(location = 9) in vec4 in_curve_x;   // _VEGBAKE_WIND_CURVE_X (0 where absent)
layout(location = 10) in vec4 in_curve_y;  // _VEGBAKE_WIND_CURVE_Y
layout(location = 11) in vec4 in_curve_z;  // _VEGBAKE_WIND_CURVE_Z
#endif

layout(location = 0) out vec3 v_world;
layout(location = 1) out vec3 v_normal;
layout(location = 2) out vec4 v_tangent;
layout(location = 3) out vec2 v_uv;
layout(location = 4) out vec4 v_color;       // rgb AO, w the side's inter-leaf bounce
layout(location = 5) out vec4 v_color_back;

void main() {
    vec3 p = in_position.xyz;
    vec3 n = in_normal.xyz;
    vec4 t = in_tangent;
#if WIND_IN_VERTEX
#if LEAVES
    WindLeaf l = vegbake_wind_leaf(in_position, in_normal, in_tangent.xyz, in_weights, in_rows,
                                   in_pivot, in_curve_x, in_curve_y, in_curve_z);
    p = l.position;
    n = l.normal;
    t = vec4(l.tangent, in_tangent.w);
#else
    p = vegbake_wind_bark(in_position, in_weights, in_rows, in_curve_x, in_curve_y, in_curve_z);
#endif
#endif
    gl_Position = frame.view_proj * vec4(p, 1.0);
    v_world = p;
    v_normal = n;
    v_tangent = t;
    v_uv = in_uv;
    v_color = in_color;
    v_color_back = in_color_back;
}
