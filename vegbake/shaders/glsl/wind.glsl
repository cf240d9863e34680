// Wind animation, exactly as docs/wind.md; the GLSL 4.50 twin of wgsl/wind.wgsl, held to the
// numpy oracle vegbake/wind/animate.py by tests/test_shaders.py.
//
// Branches bend like inextensible rods (lengths kept), children ride on their parent's bent
// point, leaves turn and flutter as rotations about their petiole.  Time arrives as noise
// phases in [0, 1) that the host computes in double precision (fract(t f) per rate; every rate
// is a whole number of tiles per period), so float32 never loses it; every function takes a
// WindClock, and the previous frame's position (motion vectors) is the same call with
// wind_clock_previous().
//
// Bindings (set {{ WIND_GROUP }}):
//   0  uniform WindParams      artist parameters + clocks (std140, vec4 members only, 160 bytes)
//   1  buffer Branches         the branch table, 4 vec4 (64 bytes) per row; texel 0 = q (1 + phase)
//   2  texture2D noise_tex     S x S tiling 1/f^2 noise, RGBA32F, values in [-1, 1]
// Branch fetches per vertex: ONE per level, so at most {{ MAX_LEVELS }}.
//
// Per vertex: weights and rows (one per level), and the curve offsets C_k of a curved branch
// as mat3x4 (_VEGBAKE_WIND_CURVE_X, _Y, _Z; column j holds component j of every level's C_k;
// all zero for straight branches or files without them).
#extension GL_EXT_samplerless_texture_functions : require

layout(std140, set = {{ WIND_GROUP }}, binding = 0) uniform WindParams {
    vec4 dir_strength;   // xyz = wind direction W, w = strength s
    vec4 amplitude;      // A_k (metres)
    vec4 clock;          // fract(t_w f_k): each level's noise phase now
    vec4 bend;           // b_k, in [1, 4]
    vec4 leaf;           // push, leaf_turn, gust, flutter
    vec4 rates;          // fract(t_w f_l), fract(t_w v_g / L_g), gust_scale L_g, t_w
    uvec4 counts;        // levels, noise size S, unused, unused
    vec4 level_length;   // L_k, the weight normaliser of each level (metres)
    vec4 clock_prev;     // clock at the previous frame's time
    vec4 rates_prev;     // rates at the previous frame's time
} wind;

// The noise phases of one instant: per level, then (flutter, gust).
struct WindClock {
    vec4 level;
    vec2 leaf;
};

layout(std430, set = {{ WIND_GROUP }}, binding = 1) readonly buffer Branches {
    vec4 branches[];
};

layout(set = {{ WIND_GROUP }}, binding = 2) uniform texture2D noise_tex;

const vec3 WIND_Y = vec3(0.0, 1.0, 0.0);
const float WIND_BEND_LIMIT = 1.5707963;   // largest tangent turn (radians)

// Index modulo s, always in [0, s).  (Written without `%`: SPIR-V's OpSMod on vectors is not
// accepted by every consumer, e.g. naga's SPIR-V front end.)
int wind_wrap1(int i, int s) {
    int r = i - s * (i / s);
    return r < 0 ? r + s : r;
}

ivec2 wind_wrap(ivec2 i, int s) {
    return ivec2(wind_wrap1(i.x, s), wind_wrap1(i.y, s));
}

// Manual bilinear filtering with wrap: four texelFetch, never hardware filtering.
vec3 wind_noise(vec2 uv) {
    int s = int(wind.counts.y);
    vec2 x = uv * float(s) - vec2(0.5);
    vec2 i0f = floor(x);
    vec2 f = x - i0f;
    ivec2 i0 = wind_wrap(ivec2(i0f), s);
    ivec2 i1 = wind_wrap(ivec2(i0f) + ivec2(1), s);
    vec3 t00 = texelFetch(noise_tex, ivec2(i0.x, i0.y), 0).rgb;
    vec3 t01 = texelFetch(noise_tex, ivec2(i1.x, i0.y), 0).rgb;
    vec3 t10 = texelFetch(noise_tex, ivec2(i0.x, i1.y), 0).rgb;
    vec3 t11 = texelFetch(noise_tex, ivec2(i1.x, i1.y), 0).rgb;
    return mix(mix(t00, t01, f.x), mix(t10, t11, f.x), f.y);
}

vec3 quat_rotate(vec4 q, vec3 v) {
    vec3 t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

float wind_sinc(float x) {
    float safe = x == 0.0 ? 1.0 : x;
    return abs(x) < 1e-4 ? 1.0 - x * x / 6.0 : sin(safe) / safe;
}

// How far v moves when rotated about omega / |omega| by |omega| radians (stable at omega = 0,
// exactly 0 there).
vec3 wind_rotate_delta(vec3 v, vec3 omega) {
    float th = length(omega);
    float h = wind_sinc(0.5 * th);
    vec3 c1 = cross(omega, v);
    return wind_sinc(th) * c1 + (0.5 * h * h) * cross(omega, c1);
}

// The turn, then the flutter: the change of v under both rotations.
vec3 wind_leaf_delta(vec3 v, vec3 turn, vec3 flutter) {
    vec3 d1 = wind_rotate_delta(v, turn);
    return d1 + wind_rotate_delta(v + d1, flutter);
}

// G(u) - 1 = i u sum_{n>=1} (i u)^(n-1) / (n! (m n + 1)), n < 12, by Horner's rule:
// (real, imaginary); exactly 0 at u = 0.
vec2 wind_bend_series(float u, float m) {
    float inv_fact = 1.0 / 39916800.0;             // 1 / 11!
    vec2 h = vec2(inv_fact / (11.0 * m + 1.0), 0.0);
    for (int n = 10; n >= 1; n--) {
        inv_fact = inv_fact * float(n + 1);
        float c = inv_fact / (float(n) * m + 1.0);
        h = vec2(c - h.y * u, h.x * u);
    }
    return vec2(-u * h.y, u * h.x);
}

WindClock wind_clock_now() {
    return WindClock(wind.clock, wind.rates.xy);
}

WindClock wind_clock_previous() {
    return WindClock(wind.clock_prev, wind.rates_prev.xy);
}

// Level k's curve offset C_k.
vec3 wind_curve(mat3x4 curve, uint k) {
    return vec3(curve[0][k], curve[1][k], curve[2][k]);
}

// One level's bend at noise phase `clock` (the level's c_k), for a vertex of weight w and
// curve offset cv: the straight rod, plus cv turned by the tangent's turn u about A x dir.
vec3 wind_bend_term(uint k, vec3 right, vec3 up, float phase, float w, vec3 cv, float clock) {
    vec3 w_dir = wind.dir_strength.xyz;
    float push = wind.leaf.x;
    vec2 n = wind_noise(vec2(clock + phase, phase + 0.25 * float(k))).rg;
    vec3 sway = wind.amplitude[k] * wind.dir_strength.w
        * ((n.x + push * dot(w_dir, right)) * right + (n.y + push * dot(w_dir, up)) * up);
    float mag = length(sway);
    vec3 toward = sway / max(mag, 1e-30);
    float bend = wind.bend[k];
    float len = max(wind.level_length[k], 1e-9);
    float beta = WIND_BEND_LIMIT * tanh(bend * mag / len / WIND_BEND_LIMIT);
    float u = w > 0.0 ? beta * pow(max(w, 1e-30), bend - 1.0) : 0.0;
    vec2 g = wind_bend_series(u, bend - 1.0);
    vec3 axis = cross(right, up);
    return (w * len) * (g.x * axis + g.y * toward) + wind_rotate_delta(cv, u * cross(axis, toward));
}

// Row r's frame (right, up) and phase from its packed texel: THE branch fetch of a level.
void wind_frame(float r, out vec3 right, out vec3 up, out float phase) {
    vec4 packed = branches[uint(r + 0.5) * 4u];
    float m = length(packed);
    vec4 q = packed / max(m, 1e-30);
    right = quat_rotate(q, vec3(1.0, 0.0, 0.0));
    up = quat_rotate(q, vec3(0.0, 1.0, 0.0));
    phase = m - 1.0;
}

// Branch bend D at clock c: one branch-table fetch per level.
vec3 wind_bend(vec4 weights, vec4 rows, mat3x4 curve, WindClock c) {
    uint levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    vec3 d = vec3(0.0);
    for (uint k = 0u; k < levels; k++) {
        if (rows[k] < 0.0) {
            continue;
        }
        vec3 right, up;
        float phase;
        wind_frame(rows[k], right, up, phase);
        d += wind_bend_term(k, right, up, phase, weights[k], wind_curve(curve, k), c.level[k]);
    }
    return d;
}

// The bend now and at the previous frame's clock, sharing each level's one fetch (motion
// vectors at 4 branch fetches per vertex).
void wind_bend_pair(vec4 weights, vec4 rows, mat3x4 curve, out vec3 now, out vec3 before) {
    uint levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    now = vec3(0.0);
    before = vec3(0.0);
    for (uint k = 0u; k < levels; k++) {
        if (rows[k] < 0.0) {
            continue;
        }
        vec3 right, up;
        float phase;
        wind_frame(rows[k], right, up, phase);
        vec3 cv = wind_curve(curve, k);
        now += wind_bend_term(k, right, up, phase, weights[k], cv, wind.clock[k]);
        before += wind_bend_term(k, right, up, phase, weights[k], cv, wind.clock_prev[k]);
    }
}

// The bend now (kept for callers of the first version).
vec3 wind_branch_offset(vec4 weights, vec4 rows, mat3x4 curve) {
    return wind_bend(weights, rows, curve, wind_clock_now());
}

// Leaves at clock c: the turn into the wind, then gusts and flutter, as rotations about the
// petiole p0, which rides on its twig (d = wind_bend of the leaf's weights at the same c).
void wind_leaf_at(vec3 p, vec3 n, vec3 tangent, vec4 pivot, vec3 d, WindClock c,
                  out vec3 p_out, out vec3 n_out, out vec3 t_out) {
    vec3 w_dir = wind.dir_strength.xyz;
    float strength = wind.dir_strength.w;
    vec3 turn = (wind.leaf.y * strength) * normalize(cross(WIND_Y, w_dir));
    vec3 p0 = pivot.xyz;
    float phi = pivot.w;
    vec3 side = cross(w_dir, WIND_Y);
    float lg = wind.rates.z;
    vec3 g = wind_noise(vec2(dot(p0, w_dir) / lg - c.leaf.y, dot(p0, side) / lg));
    vec3 h = wind_noise(vec2(c.leaf.x + phi, phi + 0.5));
    vec3 e = wind.leaf.z * g + wind.leaf.w * h;
    vec3 flutter = strength * (e.x * w_dir + e.y * WIND_Y + e.z * side);
    p_out = p + d + wind_leaf_delta(p - p0, turn, flutter);
    n_out = n + wind_leaf_delta(n, turn, flutter);
    t_out = tangent + wind_leaf_delta(tangent, turn, flutter);
}

void wind_leaf(vec3 p, vec3 n, vec3 tangent, vec4 pivot, vec3 d,
               out vec3 p_out, out vec3 n_out, out vec3 t_out) {
    wind_leaf_at(p, n, tangent, pivot, d, wind_clock_now(), p_out, n_out, t_out);
}

// Previous frame's positions (motion vectors): the same wind at the previous clock.
vec3 wind_bark_previous(vec3 p, vec4 weights, vec4 rows, mat3x4 curve) {
    return p + wind_bend(weights, rows, curve, wind_clock_previous());
}

vec3 wind_leaf_previous(vec3 p, vec4 weights, vec4 rows, mat3x4 curve, vec4 pivot) {
    WindClock c = wind_clock_previous();
    vec3 p_out, n_out, t_out;
    wind_leaf_at(p, vec3(0.0, 1.0, 0.0), vec3(1.0, 0.0, 0.0), pivot,
                 wind_bend(weights, rows, curve, c),
                 c, p_out, n_out, t_out);
    return p_out;
}
