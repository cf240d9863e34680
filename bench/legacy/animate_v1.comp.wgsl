// Animation pass: the wind once per frame (the paper's "render to vertex buffer" future work).
// Writes animated positions, normals and tangents into a storage buffer that every later pass
// (shadow, early-Z, main) binds as its vertex buffer.

#include "wind_v1.wgsl"

// One record per vertex, interleaved (96 bytes).
struct RestVertex {
    position: vec4<f32>,   // xyz, w unused
    normal: vec4<f32>,     // xyz, w unused
    tangent: vec4<f32>,    // xyz, w = handedness
    weights: vec4<f32>,    // _VEGBAKE_WIND_WEIGHTS
    rows: vec4<f32>,       // _VEGBAKE_WIND_ROWS
    pivot: vec4<f32>,      // _VEGBAKE_LEAF_PIVOT (leaves only)
};

// Output record (48 bytes): also the vertex-buffer layout of the animated path.
struct AnimatedVertex {
    position: vec4<f32>,
    normal: vec4<f32>,
    tangent: vec4<f32>,
};

@group({{ WIND_GROUP }}) @binding(3) var<storage, read> rest: array<RestVertex>;
@group({{ WIND_GROUP }}) @binding(4) var<storage, read_write> animated: array<AnimatedVertex>;

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_bark(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&rest)) {
        return;
    }
    let v = rest[i];
    let d = wind_branch_offset(v.weights, v.rows);
    var o: AnimatedVertex;
    o.position = vec4<f32>(v.position.xyz + d, 1.0);
    o.normal = vec4<f32>(v.normal.xyz, 0.0);           // bark normals are left unchanged
    o.tangent = v.tangent;
    animated[i] = o;
}

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_leaves(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&rest)) {
        return;
    }
    let v = rest[i];
    let d = wind_branch_offset(v.weights, v.rows);
    let l = wind_leaf(v.position.xyz, v.normal.xyz, v.tangent.xyz, v.pivot, d);
    var o: AnimatedVertex;
    o.position = vec4<f32>(l.position, 1.0);
    o.normal = vec4<f32>(l.normal, 0.0);
    o.tangent = vec4<f32>(l.tangent, v.tangent.w);
    animated[i] = o;
}
