// The AO bake's rays on the GPU (vegbake/bake/ao/gpu.py; docs/ao.md, "On a GPU").
// One invocation per ray: the cosine-weighted direction of the point's shifted base set,
// the roulette through leaf layers (the estimator of cast.py / _embree3.c), a stack-based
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

const NONE: u32 = 0xFFFFFFFFu;
const STACK: u32 = 64u;

struct Hit { t: f32, prim: u32 };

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

// closest hit below tmax (any = true: the first one found)
fn trace(o: vec3f, d: vec3f, tmax: f32, any: bool) -> Hit {
    var stack: array<u32, STACK>;
    var sp = 0u;
    var node = 0u;
    var best = Hit(tmax, NONE);
    let tiny = vec3f(1e-30);
    let dd = select(d, select(-tiny, tiny, d >= vec3f(0.0)), abs(d) < tiny);
    let inv = 1.0 / dd;
    loop {
        if (box_hit(node, o, inv, best.t)) {
            let first = bitcast<u32>(nodes[2u * node].w);
            let cnt = bitcast<u32>(nodes[2u * node + 1u].w);
            if (cnt == 0u) {
                if (sp < STACK) { stack[sp] = first + 1u; sp = sp + 1u; }
                node = first;
                continue;
            }
            for (var i = 0u; i < cnt; i = i + 1u) {
                let t = tri_t(o, d, first + i, best.t);
                if (t >= 0.0) {
                    best = Hit(t, bitcast<u32>(tris[3u * (first + i)].w));
                    if (any) { return best; }
                }
            }
        }
        if (sp == 0u) { break; }
        sp = sp - 1u;
        node = stack[sp];
    }
    return best;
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
    var o = O.xyz;
    var layer: i32 = 0;
    var trace_layers = P.mode == 1u;
    if (P.mode == 0u) {
        var first: f32;
        if (P.has_rshift == 1u) {
            first = fract(f32(j) * P.rstep + T.w);
        } else {
            first = uniform01(id, 0xFFFFu);
        }
        trace_layers = first < P.tau;
    }
    if (!trace_layers) {
        let h = trace(o, d, P.maxd, true);
        if (h.prim != NONE) { layer = -1; }
    } else {
        var rem = P.maxd;
        var last = NONE;
        var k: u32 = 0u;
        var pending = P.mode == 0u;
        var draws = 0u;
        var done = false;
        for (var it = 0u; it < 2u * P.max_layers + 2u; it = it + 1u) {
            let h = trace(o, d, rem, false);
            if (h.prim == NONE) { layer = i32(k); done = true; break; }
            if (h.prim < P.n_bark) { layer = -1; done = true; break; }
            let isnew = h.prim != last;
            var survive = true;
            if (pending) {
                pending = false;
            } else if (P.mode == 0u && isnew) {
                survive = uniform01(id, draws) < P.tau;
                draws = draws + 1u;
            }
            let kk = k + select(0u, 1u, isnew);
            if (!survive || kk > P.max_layers) { layer = -1; done = true; break; }
            k = kk;
            let step = h.t + P.bias;
            o = o + d * step;
            rem = rem - step;
            last = h.prim;
            if (!(rem > 0.0)) { layer = i32(k); done = true; break; }
        }
        if (!done) { layer = -1; }
    }
    atomicAdd(&counts[i * P.row_width + u32(layer + 1)], 1u);
}
