// Animation pass: the wind once per frame (the paper's "render to vertex buffer" future work).
// Writes animated positions, normals, tangents and the previous frame's positions (motion
// vectors) into a storage buffer that every later pass
// (shadow, early-Z, main) binds as its vertex buffer.  The records and the per-vertex work are
// animate.vsl's (animate_bark, animate_leaf).

#include "wind.wgsl"
#include "animate.wgsl"

// 1: evaluate the wind at the previous frame's clock too (motion vectors); 0: previous = now.
const WIND_MOTION_VECTORS = {{ MOTION_VECTORS }}u;

@group({{ WIND_GROUP }}) @binding(3) var<storage, read> rest: array<RestVertex>;
@group({{ WIND_GROUP }}) @binding(4) var<storage, read_write> animated: array<AnimatedVertex>;

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_bark(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < arrayLength(&rest)) {
        animated[i] = animate_bark(rest[i], WIND_MOTION_VECTORS == 1u);
    }
}

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_leaves(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < arrayLength(&rest)) {
        animated[i] = animate_leaf(rest[i], WIND_MOTION_VECTORS == 1u);
    }
}
