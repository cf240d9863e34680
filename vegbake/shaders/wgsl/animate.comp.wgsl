// Animation pass: the wind once per frame (the paper's "render to vertex buffer" future work).
// Writes animated positions, normals, tangents and the previous frame's positions (motion
// vectors) into a storage buffer that every later pass
// (shadow, early-Z, main) binds as its vertex buffer.

#include "wind.wgsl"

// 1: evaluate the wind at the previous frame's clock too (motion vectors); 0: previous = now.
const WIND_MOTION_VECTORS = {{ MOTION_VECTORS }}u;

// One record per vertex, interleaved (144 bytes).
struct RestVertex {
    position: vec4<f32>,   // xyz, w unused
    normal: vec4<f32>,     // xyz, w unused
    tangent: vec4<f32>,    // xyz, w = handedness
    weights: vec4<f32>,    // _VEGBAKE_WIND_WEIGHTS
    rows: vec4<f32>,       // _VEGBAKE_WIND_ROWS
    pivot: vec4<f32>,      // _VEGBAKE_LEAF_PIVOT (leaves only)
    curve_x: vec4<f32>,    // _VEGBAKE_WIND_CURVE_X, _Y, _Z: the curve offsets (mat3x4 columns)
    curve_y: vec4<f32>,
    curve_z: vec4<f32>,
};

// Output record (64 bytes): also the vertex-buffer layout of the animated path.
struct AnimatedVertex {
    position: vec4<f32>,
    normal: vec4<f32>,
    tangent: vec4<f32>,
    previous: vec4<f32>,   // xyz = position at the previous frame's time (motion vectors)
};

@group({{ WIND_GROUP }}) @binding(3) var<storage, read> rest: array<RestVertex>;
@group({{ WIND_GROUP }}) @binding(4) var<storage, read_write> animated: array<AnimatedVertex>;

// The bend now and (with motion vectors) at the previous frame's clock: one fetch per level.
fn animate_bend(v: RestVertex) -> WindBendPair {
    let curve = mat3x4<f32>(v.curve_x, v.curve_y, v.curve_z);
    if (WIND_MOTION_VECTORS == 1u) {
        return wind_bend_pair(v.weights, v.rows, curve);
    }
    let d = wind_bend(v.weights, v.rows, curve, wind_clock_now());
    return WindBendPair(d, d);
}

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_bark(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&rest)) {
        return;
    }
    let v = rest[i];
    let d = animate_bend(v);
    var o: AnimatedVertex;
    o.position = vec4<f32>(v.position.xyz + d.now, 1.0);
    o.normal = vec4<f32>(v.normal.xyz, 0.0);           // bark normals are left unchanged
    o.tangent = v.tangent;
    o.previous = vec4<f32>(v.position.xyz + d.before, 1.0);
    animated[i] = o;
}

@compute @workgroup_size({{ WORKGROUP_SIZE }})
fn cs_leaves(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&rest)) {
        return;
    }
    let v = rest[i];
    let d = animate_bend(v);
    let l = wind_leaf(v.position.xyz, v.normal.xyz, v.tangent.xyz, v.pivot, d.now);
    var o: AnimatedVertex;
    o.position = vec4<f32>(l.position, 1.0);
    o.normal = vec4<f32>(l.normal, 0.0);
    o.tangent = vec4<f32>(l.tangent, v.tangent.w);
    o.previous = o.position;
    if (WIND_MOTION_VECTORS == 1u) {
        o.previous = vec4<f32>(wind_leaf_at(v.position.xyz, v.normal.xyz, v.tangent.xyz, v.pivot,
                                            d.before, wind_clock_previous()).position, 1.0);
    }
    animated[i] = o;
}
