// The AO bake's rays on the GPU (vegbake/bake/ao/gpu.py; docs/ao.md, "On a GPU").
// One invocation per ray: the cosine-weighted direction of the point's shifted base set,
// the roulette through leaf layers (the estimator of cast.py / _embree3.c) in one stack-based
// traversal of the BVH built in numpy (bvh.py), and one atomic increment of the point's
// histogram of "layers passed" (row 0: blocked, row k + 1: escaped after k leaves).
// Integer atomics commute, so the counts do not depend on the order the rays finish in.

struct Params {
    n_points: u32, rays: u32, n_bark: u32, mode: u32,
    max_layers: u32, rows: u32, seed_lo: u32, seed_hi: u32,
    tau: f32, maxd: f32, bias: f32, rstep: f32,
    has_rshift: u32, row_width: u32, pad1: u32, pad2: u32,
};

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> nodes: array<vec4f>;   // 2 per node: lo + first, hi + count
@group(0) @binding(2) var<storage, read> tris: array<vec4f>;    // 3 per triangle: v0 + prim id, e1, e2
@group(0) @binding(3) var<storage, read> pts: array<vec4f>;     // 4 per point: origin + vshift, t + rshift, bt, n
@group(0) @binding(4) var<storage, read> base: array<vec4f>;    // 1 per ray of a point: u0, cos, sin
@group(0) @binding(5) var<storage, read_write> counts: array<atomic<u32>>;

const STACK: u32 = 64u;


fn pcg(v: u32) -> u32 {
    let s = v * 747796405u + 2891336453u;
    let w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return (w >> 22u) ^ w;
}

fn uniform01(ray: u32, draw: u32) -> f32 {
    let h = pcg(pcg(pcg(P.seed_lo ^ ray) + P.seed_hi) ^ (draw * 0x9E3779B9u + 0x7F4A7C15u));
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

// Moller-Trumbore, two-sided; t in (0, tmax) or -1
fn tri_t(o: vec3f, d: vec3f, k: u32, tmax: f32) -> f32 {
    let v0 = tris[3u * k].xyz;
    let e1 = tris[3u * k + 1u].xyz;
    let e2 = tris[3u * k + 2u].xyz;
    let p = cross(d, e2);
    let det = dot(e1, p);
    if (abs(det) < 1e-30) { return -1.0; }
    let inv = 1.0 / det;
    let s = o - v0;
    let u = dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) { return -1.0; }
    let q = cross(s, e1);
    let v = dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) { return -1.0; }
    let t = dot(e2, q) * inv;
    if (t > 0.0 && t < tmax) { return t; }
    return -1.0;
}

fn box_hit(n: u32, o: vec3f, inv: vec3f, tmax: f32) -> bool {
    let a = (nodes[2u * n].xyz - o) * inv;
    let b = (nodes[2u * n + 1u].xyz - o) * inv;
    let lo = min(a, b);
    let hi = max(a, b);
    let t0 = max(max(lo.x, lo.y), max(lo.z, 0.0));
    let t1 = min(min(hi.x, hi.y), min(hi.z, tmax));
    return t0 <= t1;
}

// One traversal per ray, every triangle within (0, maxd) met once (each sits in one BVH leaf):
// a bark hit blocks; at a leaf the roulette is drawn (the ray's stratified first draw, then
// hashed ones) and the ray stops there or passes it, counted ("product": every leaf passes).
// The compiled CPU path does the same inside Embree's occlusion query (_embree3.c).
// Returns the leaves passed, or -1 when blocked.
fn walk(o: vec3f, d: vec3f, id: u32, first: f32) -> i32 {
    var stack: array<u32, STACK>;
    var sp = 0u;
    var node = 0u;
    var k = 0u;
    var pending = P.mode == 0u;
    var draws = 0u;
    let tiny = vec3f(1e-30);
    let dd = select(d, select(-tiny, tiny, d >= vec3f(0.0)), abs(d) < tiny);
    let inv = 1.0 / dd;
    loop {
        if (box_hit(node, o, inv, P.maxd)) {
            let first_child = bitcast<u32>(nodes[2u * node].w);
            let cnt = bitcast<u32>(nodes[2u * node + 1u].w);
            if (cnt == 0u) {
                if (sp < STACK) { stack[sp] = first_child + 1u; sp = sp + 1u; }
                node = first_child;
                continue;
            }
            for (var i = 0u; i < cnt; i = i + 1u) {
                if (tri_t(o, d, first_child + i, P.maxd) < 0.0) { continue; }
                let prim = bitcast<u32>(tris[3u * (first_child + i)].w);
                if (prim < P.n_bark || P.mode == 2u) { return -1; }
                if (P.mode == 0u) {
                    var u = first;
                    if (!pending) {
                        u = uniform01(id, draws);
                        draws = draws + 1u;
                    }
                    pending = false;
                    if (u >= P.tau) { return -1; }
                }
                k = k + 1u;
                if (k > P.max_layers) { return -1; }
            }
        }
        if (sp == 0u) { break; }
        sp = sp - 1u;
        node = stack[sp];
    }
    return i32(k);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let id = gid.x + gid.y * nwg.x * 64u;
    if (id >= P.n_points * P.rays) { return; }
    let i = id / P.rays;
    let j = id % P.rays;
    let O = pts[4u * i];
    let T = pts[4u * i + 1u];
    let B = pts[4u * i + 2u];
    let N = pts[4u * i + 3u];
    let b = base[j];
    var v = b.x + O.w;
    v = v - floor(v);
    v = min(v, 1.0 - 5.9604645e-08);
    let ct = sqrt(1.0 - v);
    let st = sqrt(v);
    let d = (st * b.y) * T.xyz + (st * b.z) * B.xyz + ct * N.xyz;
    var first = 0.0;
    if (P.mode == 0u) {
        if (P.has_rshift == 1u) {
            first = fract(f32(j) * P.rstep + T.w);
        } else {
            first = uniform01(id, 0xFFFFu);
        }
    }
    let layer = walk(O.xyz, d, id, first);
    atomicAdd(&counts[i * P.row_width + u32(layer + 1)], 1u);
}
