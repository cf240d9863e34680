#version 450
// Animation pass (compute): the wind once per frame into a storage buffer that every later
// pass binds as its vertex buffer.  Same bindings and records as wgsl/animate.comp.wgsl.
// Define LEAVES (the loader's {{ LEAVES }} variable: 0 or 1) to animate a leaf primitive.
#define LEAVES {{ LEAVES }}
// 1: evaluate the wind at the previous frame's clock too (motion vectors); 0: previous = now.
#define MOTION_VECTORS {{ MOTION_VECTORS }}

#include "wind.glsl"

layout(local_size_x = {{ WORKGROUP_SIZE }}) in;

struct RestVertex {
    vec4 position;
    vec4 normal;
    vec4 tangent;
    vec4 weights;
    vec4 rows;
    vec4 pivot;
    vec4 curve_x;    // _VEGBAKE_WIND_CURVE_X, _Y, _Z: the curve offsets (columns of a mat3x4)
    vec4 curve_y;
    vec4 curve_z;
};

struct AnimatedVertex {
    vec4 position;
    vec4 normal;
    vec4 tangent;
    vec4 previous;   // xyz = position at the previous frame's time (motion vectors)
};

layout(std430, set = {{ WIND_GROUP }}, binding = 3) readonly buffer Rest {
    RestVertex rest[];
};

layout(std430, set = {{ WIND_GROUP }}, binding = 4) buffer Animated {
    AnimatedVertex animated[];
};

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(rest.length())) {
        return;
    }
    RestVertex v = rest[i];
    // the bend now and (with motion vectors) at the previous frame's clock: one fetch per level
#if MOTION_VECTORS
    WindBendPair pair = wind_bend_pair(v.weights, v.rows, mat3x4(v.curve_x, v.curve_y, v.curve_z));
    vec3 d = pair.now;
    vec3 before = pair.before;
#else
    vec3 d = wind_bend(v.weights, v.rows, mat3x4(v.curve_x, v.curve_y, v.curve_z),
                       wind_clock_now());
    vec3 before = d;
#endif
#if LEAVES
    WindLeaf l = wind_leaf(v.position.xyz, v.normal.xyz, v.tangent.xyz, v.pivot, d);
    vec3 p = l.position;
    animated[i].position = vec4(p, 1.0);
    animated[i].normal = vec4(l.normal, 0.0);
    animated[i].tangent = vec4(l.tangent, v.tangent.w);
#if MOTION_VECTORS
    animated[i].previous = vec4(wind_leaf_at(v.position.xyz, v.normal.xyz, v.tangent.xyz, v.pivot,
                                             before, wind_clock_previous()).position, 1.0);
#else
    animated[i].previous = vec4(p, 1.0);
#endif
#else
    animated[i].position = vec4(v.position.xyz + d, 1.0);
    animated[i].normal = vec4(v.normal.xyz, 0.0);   // bark normals are left unchanged
    animated[i].tangent = v.tangent;
    animated[i].previous = vec4(v.position.xyz + before, 1.0);
#endif
}
