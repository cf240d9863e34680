#version 450
// Animation pass (compute): the wind once per frame into a storage buffer that every later
// pass binds as its vertex buffer.  Same bindings and records as wgsl/animate.comp.wgsl (the
// records and the per-vertex work are animate.vsl's).
// Define LEAVES (the loader's {{ LEAVES }} variable: 0 or 1) to animate a leaf primitive.
#define LEAVES {{ LEAVES }}
// 1: evaluate the wind at the previous frame's clock too (motion vectors); 0: previous = now.
#define MOTION_VECTORS {{ MOTION_VECTORS }}

#include "wind.glsl"
#include "animate.glsl"

layout(local_size_x = {{ WORKGROUP_SIZE }}) in;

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
#if LEAVES
    animated[i] = animate_leaf(rest[i], MOTION_VECTORS == 1);
#else
    animated[i] = animate_bark(rest[i], MOTION_VECTORS == 1);
#endif
}
