// Wind animation (paper §5.2, §5.3), exactly as docs/wind.md: the contract held to the numpy
// oracle vegbake/wind/animate.py by tests/test_shaders.py.
//
// Bindings (group {{ WIND_GROUP }}):
//   0  uniform WindParams               artist parameters + time
//   1  storage array<vec4f> branches     the branch table, 4 texels (64 bytes) per row;
//                                        texel 0 = packed quaternion q' = q (1 + phase)
//   2  texture_2d<f32> noise_tex         S x S tiling 1/f^2 noise, rgba32float, values in [-1, 1]
// Branch fetches per vertex: ONE per level (texel 0 of the row), so at most {{ MAX_LEVELS }}.

struct WindParams {
    dir_strength: vec4<f32>,   // xyz = wind direction W (unit, horizontal), w = strength s
    amplitude: vec4<f32>,      // A_k, metres
    speed: vec4<f32>,          // f_k, noise tiles per second
    bend: vec4<f32>,           // b_k, exponent on the weight
    leaf: vec4<f32>,           // push P, leaf_turn, gust G, flutter F
    rates: vec4<f32>,          // flutter_speed f_l, gust_speed v_g, gust_scale L_g, time t
    counts: vec4<u32>,         // levels, noise size S, unused, unused
};

@group({{ WIND_GROUP }}) @binding(0) var<uniform> wind: WindParams;
@group({{ WIND_GROUP }}) @binding(1) var<storage, read> branches: array<vec4<f32>>;
@group({{ WIND_GROUP }}) @binding(2) var noise_tex: texture_2d<f32>;

const WIND_Y = vec3<f32>(0.0, 1.0, 0.0);

fn wind_wrap(i: vec2<i32>, s: i32) -> vec2<i32> {
    return ((i % vec2<i32>(s)) + vec2<i32>(s)) % vec2<i32>(s);
}

// Manual bilinear filtering with wrap: four textureLoad, never hardware filtering.
fn wind_noise(uv: vec2<f32>) -> vec3<f32> {
    let s = i32(wind.counts.y);
    let x = uv * f32(s) - vec2<f32>(0.5);
    let i0f = floor(x);
    let f = x - i0f;
    let i0 = wind_wrap(vec2<i32>(i0f), s);
    let i1 = wind_wrap(vec2<i32>(i0f) + vec2<i32>(1), s);
    // textureLoad(x = column from u, y = row from v): T[row, column]
    let t00 = textureLoad(noise_tex, vec2<i32>(i0.x, i0.y), 0).rgb;
    let t01 = textureLoad(noise_tex, vec2<i32>(i1.x, i0.y), 0).rgb;
    let t10 = textureLoad(noise_tex, vec2<i32>(i0.x, i1.y), 0).rgb;
    let t11 = textureLoad(noise_tex, vec2<i32>(i1.x, i1.y), 0).rgb;
    return mix(mix(t00, t01, f.x), mix(t10, t11, f.x), f.y);
}

fn quat_rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

fn rodrigues(v: vec3<f32>, a: vec3<f32>, theta: f32) -> vec3<f32> {
    let c = cos(theta);
    let s = sin(theta);
    return v * c + cross(a, v) * s + a * (dot(a, v) * (1.0 - c));
}

// Branch sway D (§5.2): one branch-table fetch per level.
fn wind_branch_offset(weights: vec4<f32>, rows: vec4<f32>) -> vec3<f32> {
    let w_dir = wind.dir_strength.xyz;
    let strength = wind.dir_strength.w;
    let push = wind.leaf.x;
    let t = wind.rates.w;
    let levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    var d = vec3<f32>(0.0);
    for (var k = 0u; k < levels; k = k + 1u) {
        let r = rows[k];
        if (r < 0.0) {
            continue;
        }
        let packed = branches[u32(r + 0.5) * 4u];      // the one fetch for this level
        let m = length(packed);
        let phase = m - 1.0;
        let q = packed / m;
        let right = quat_rotate(q, vec3<f32>(1.0, 0.0, 0.0));
        let up = quat_rotate(q, vec3<f32>(0.0, 1.0, 0.0));
        let n = wind_noise(vec2<f32>(t * wind.speed[k] + phase, phase + 0.25 * f32(k))).rg;
        let w = weights[k];
        let wb = select(0.0, pow(max(w, 1e-30), wind.bend[k]), w > 0.0);
        d = d + wind.amplitude[k] * strength * wb
            * ((n.x + push * dot(w_dir, right)) * right + (n.y + push * dot(w_dir, up)) * up);
    }
    return d;
}

struct WindLeaf {
    position: vec3<f32>,
    normal: vec3<f32>,
    tangent: vec3<f32>,
};

// Leaves (§5.3): turn into the wind, rolling gusts and own flutter about the petiole, plus D.
fn wind_leaf(p: vec3<f32>, n: vec3<f32>, tangent: vec3<f32>, pivot: vec4<f32>,
             d: vec3<f32>) -> WindLeaf {
    let w_dir = wind.dir_strength.xyz;
    let strength = wind.dir_strength.w;
    let t = wind.rates.w;
    let axis = normalize(cross(WIND_Y, w_dir));
    let theta = wind.leaf.y * strength;
    let p0 = pivot.xyz;
    let phi = pivot.w;
    let rel = p - p0;
    let rel_turned = rodrigues(rel, axis, theta);
    let vg = wind.rates.y;
    let lg = wind.rates.z;
    let g = wind_noise(vec2<f32>((p0.x - w_dir.x * vg * t) / lg, (p0.z - w_dir.z * vg * t) / lg));
    let h = wind_noise(vec2<f32>(t * wind.rates.x + phi, phi + 0.5));
    let e = wind.leaf.z * g + wind.leaf.w * h;
    let side = cross(w_dir, WIND_Y);
    var out: WindLeaf;
    out.position = p0 + rel_turned + strength * length(rel) * (e.x * w_dir + e.y * WIND_Y + e.z * side) + d;
    out.normal = rodrigues(n, axis, theta);
    out.tangent = rodrigues(tangent, axis, theta);
    return out;
}
