// Wind animation, exactly as docs/wind.md: the contract held to the numpy oracle
// vegbake/wind/animate.py by tests/test_shaders.py.
//
// Branches bend like inextensible rods (lengths kept), children ride on their parent's bent
// point, leaves turn and flutter as rotations about their petiole.  Time arrives as noise
// phases in [0, 1) that the host computes in double precision (fract(t f) per rate; every rate
// is a whole number of tiles per period), so float32 never loses it; every function takes a
// WindClock, and the previous frame's position (motion vectors) is the same call with
// wind_clock_previous().
//
// Bindings (group {{ WIND_GROUP }}):
//   0  uniform WindParams               artist parameters + clocks (160 bytes)
//   1  storage array<vec4f> branches     the branch table, 4 texels (64 bytes) per row;
//                                        texel 0 = packed quaternion q' = q (1 + phase)
//   2  texture_2d<f32> noise_tex         S x S tiling 1/f^2 noise, rgba32float, values in [-1, 1]
// Branch fetches per vertex: ONE per level (texel 0 of the row), so at most {{ MAX_LEVELS }}.
//
// Per vertex: weights and rows (one per level), and the curve offsets C_k of a curved branch
// as mat3x4 (_VEGBAKE_WIND_CURVE_X, _Y, _Z; column j holds component j of every level's C_k;
// all zero for straight branches or files without them).

struct WindParams {
    dir_strength: vec4<f32>,   // xyz = wind direction W (unit, horizontal), w = strength s
    amplitude: vec4<f32>,      // A_k, metres
    clock: vec4<f32>,          // fract(t_w f_k): each level's noise phase now
    bend: vec4<f32>,           // b_k, exponent on the weight, in [1, 4]
    leaf: vec4<f32>,           // push P, leaf_turn, gust G, flutter F
    rates: vec4<f32>,          // fract(t_w f_l), fract(t_w v_g / L_g), gust_scale L_g, t_w
    counts: vec4<u32>,         // levels, noise size S, unused, unused
    level_length: vec4<f32>,   // L_k, the weight normaliser of each level (metres)
    clock_prev: vec4<f32>,     // clock at the previous frame's time
    rates_prev: vec4<f32>,     // rates at the previous frame's time
};

// The noise phases of one instant: per level, then (flutter, gust).
struct WindClock {
    level: vec4<f32>,
    leaf: vec2<f32>,
};

@group({{ WIND_GROUP }}) @binding(0) var<uniform> wind: WindParams;
@group({{ WIND_GROUP }}) @binding(1) var<storage, read> branches: array<vec4<f32>>;
@group({{ WIND_GROUP }}) @binding(2) var noise_tex: texture_2d<f32>;

const WIND_Y = vec3<f32>(0.0, 1.0, 0.0);
const WIND_BEND_LIMIT = 1.5707963;      // largest tangent turn (radians)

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

fn wind_sinc(x: f32) -> f32 {
    let safe = select(x, 1.0, x == 0.0);
    return select(sin(safe) / safe, 1.0 - x * x / 6.0, abs(x) < 1e-4);
}

// How far v moves when rotated about omega / |omega| by |omega| radians (stable at omega = 0,
// exactly 0 there).
fn wind_rotate_delta(v: vec3<f32>, omega: vec3<f32>) -> vec3<f32> {
    let th = length(omega);
    let h = wind_sinc(0.5 * th);
    let c1 = cross(omega, v);
    return wind_sinc(th) * c1 + (0.5 * h * h) * cross(omega, c1);
}

// The turn, then the flutter: the change of v under both rotations.
fn wind_leaf_delta(v: vec3<f32>, turn: vec3<f32>, flutter: vec3<f32>) -> vec3<f32> {
    let d1 = wind_rotate_delta(v, turn);
    return d1 + wind_rotate_delta(v + d1, flutter);
}

// G(u) - 1 = i u sum_{n>=1} (i u)^(n-1) / (n! (m n + 1)), n < 12, by Horner's rule:
// (real, imaginary); exactly 0 at u = 0.
fn wind_bend_series(u: f32, m: f32) -> vec2<f32> {
    var inv_fact = 1.0 / 39916800.0;               // 1 / 11!
    var h = vec2<f32>(inv_fact / (11.0 * m + 1.0), 0.0);
    for (var n = 10; n >= 1; n = n - 1) {
        inv_fact = inv_fact * f32(n + 1);
        let c = inv_fact / (f32(n) * m + 1.0);
        h = vec2<f32>(c - h.y * u, h.x * u);
    }
    return vec2<f32>(-u * h.y, u * h.x);
}

fn wind_clock_now() -> WindClock {
    return WindClock(wind.clock, wind.rates.xy);
}

fn wind_clock_previous() -> WindClock {
    return WindClock(wind.clock_prev, wind.rates_prev.xy);
}

// Level k's curve offset C_k.
fn wind_curve(curve: mat3x4<f32>, k: u32) -> vec3<f32> {
    return vec3<f32>(curve[0][k], curve[1][k], curve[2][k]);
}

// One level's bend at noise phase `clock` (the level's c_k), for a vertex of weight w and
// curve offset cv: the straight rod, plus cv turned by the tangent's turn u about A x dir.
fn wind_bend_term(k: u32, right: vec3<f32>, up: vec3<f32>, phase: f32, w: f32, cv: vec3<f32>,
                  clock: f32) -> vec3<f32> {
    let w_dir = wind.dir_strength.xyz;
    let push = wind.leaf.x;
    let n = wind_noise(vec2<f32>(clock + phase, phase + 0.25 * f32(k))).rg;
    let sway = wind.amplitude[k] * wind.dir_strength.w
        * ((n.x + push * dot(w_dir, right)) * right + (n.y + push * dot(w_dir, up)) * up);
    let mag = length(sway);
    let toward = sway / max(mag, 1e-30);
    let bend = wind.bend[k];
    let len = max(wind.level_length[k], 1e-9);
    let beta = WIND_BEND_LIMIT * tanh(bend * mag / len / WIND_BEND_LIMIT);
    let u = select(0.0, beta * pow(max(w, 1e-30), bend - 1.0), w > 0.0);
    let g = wind_bend_series(u, bend - 1.0);
    let axis = cross(right, up);
    return (w * len) * (g.x * axis + g.y * toward) + wind_rotate_delta(cv, u * cross(axis, toward));
}

struct WindFrame {
    right: vec3<f32>,
    up: vec3<f32>,
    phase: f32,
};

// Row r's frame and phase from its packed texel: THE branch fetch of a level.
fn wind_frame(r: f32) -> WindFrame {
    let packed = branches[u32(r + 0.5) * 4u];
    let m = length(packed);
    let q = packed / max(m, 1e-30);
    return WindFrame(quat_rotate(q, vec3<f32>(1.0, 0.0, 0.0)),
                     quat_rotate(q, vec3<f32>(0.0, 1.0, 0.0)), m - 1.0);
}

// Branch bend D at clock c: one branch-table fetch per level.
fn wind_bend(weights: vec4<f32>, rows: vec4<f32>, curve: mat3x4<f32>, c: WindClock) -> vec3<f32> {
    let levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    var d = vec3<f32>(0.0);
    for (var k = 0u; k < levels; k = k + 1u) {
        if (rows[k] < 0.0) {
            continue;
        }
        let f = wind_frame(rows[k]);
        d = d + wind_bend_term(k, f.right, f.up, f.phase, weights[k], wind_curve(curve, k),
                               c.level[k]);
    }
    return d;
}

struct WindBendPair {
    now: vec3<f32>,
    before: vec3<f32>,
};

// The bend now and at the previous frame's clock, sharing each level's one fetch (motion
// vectors at 4 branch fetches per vertex).
fn wind_bend_pair(weights: vec4<f32>, rows: vec4<f32>, curve: mat3x4<f32>) -> WindBendPair {
    let levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    var d = WindBendPair(vec3<f32>(0.0), vec3<f32>(0.0));
    for (var k = 0u; k < levels; k = k + 1u) {
        if (rows[k] < 0.0) {
            continue;
        }
        let f = wind_frame(rows[k]);
        let cv = wind_curve(curve, k);
        d.now = d.now + wind_bend_term(k, f.right, f.up, f.phase, weights[k], cv, wind.clock[k]);
        d.before = d.before + wind_bend_term(k, f.right, f.up, f.phase, weights[k], cv,
                                             wind.clock_prev[k]);
    }
    return d;
}

// The bend now (kept for callers of the first version).
fn wind_branch_offset(weights: vec4<f32>, rows: vec4<f32>, curve: mat3x4<f32>) -> vec3<f32> {
    return wind_bend(weights, rows, curve, wind_clock_now());
}

struct WindLeaf {
    position: vec3<f32>,
    normal: vec3<f32>,
    tangent: vec3<f32>,
};

// Leaves at clock c: the turn into the wind, then gusts and flutter, as rotations about the
// petiole p0, which rides on its twig (d = wind_bend of the leaf's weights at the same c).
fn wind_leaf_at(p: vec3<f32>, n: vec3<f32>, tangent: vec3<f32>, pivot: vec4<f32>,
                d: vec3<f32>, c: WindClock) -> WindLeaf {
    let w_dir = wind.dir_strength.xyz;
    let strength = wind.dir_strength.w;
    let turn = (wind.leaf.y * strength) * normalize(cross(WIND_Y, w_dir));
    let p0 = pivot.xyz;
    let phi = pivot.w;
    let side = cross(w_dir, WIND_Y);
    let lg = wind.rates.z;
    let g = wind_noise(vec2<f32>(dot(p0, w_dir) / lg - c.leaf.y, dot(p0, side) / lg));
    let h = wind_noise(vec2<f32>(c.leaf.x + phi, phi + 0.5));
    let e = wind.leaf.z * g + wind.leaf.w * h;
    let flutter = strength * (e.x * w_dir + e.y * WIND_Y + e.z * side);
    var out: WindLeaf;
    out.position = p + d + wind_leaf_delta(p - p0, turn, flutter);
    out.normal = n + wind_leaf_delta(n, turn, flutter);
    out.tangent = tangent + wind_leaf_delta(tangent, turn, flutter);
    return out;
}

fn wind_leaf(p: vec3<f32>, n: vec3<f32>, tangent: vec3<f32>, pivot: vec4<f32>,
             d: vec3<f32>) -> WindLeaf {
    return wind_leaf_at(p, n, tangent, pivot, d, wind_clock_now());
}

// Previous frame's positions (motion vectors): the same wind at the previous clock.
fn wind_bark_previous(p: vec3<f32>, weights: vec4<f32>, rows: vec4<f32>,
                      curve: mat3x4<f32>) -> vec3<f32> {
    return p + wind_bend(weights, rows, curve, wind_clock_previous());
}

fn wind_leaf_previous(p: vec3<f32>, weights: vec4<f32>, rows: vec4<f32>, curve: mat3x4<f32>,
                      pivot: vec4<f32>) -> vec3<f32> {
    let c = wind_clock_previous();
    return wind_leaf_at(p, vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(1.0, 0.0, 0.0), pivot,
                        wind_bend(weights, rows, curve, c), c).position;
}
