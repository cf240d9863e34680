// Wind animation (paper §5.2, §5.3), exactly as docs/wind.md; the GLSL 4.50 twin of
// wgsl/wind.wgsl, held to the numpy oracle vegbake/wind/animate.py by tests/test_shaders.py.
//
// Bindings (set {{ WIND_GROUP }}):
//   0  uniform WindParams      artist parameters + time (std140, vec4 members only)
//   1  buffer Branches         the branch table, 4 vec4 (64 bytes) per row; texel 0 = q (1 + phase)
//   2  texture2D noise_tex     S x S tiling 1/f^2 noise, RGBA32F, values in [-1, 1]
// Branch fetches per vertex: ONE per level, so at most {{ MAX_LEVELS }}.
#extension GL_EXT_samplerless_texture_functions : require

layout(std140, set = {{ WIND_GROUP }}, binding = 0) uniform WindParams {
    vec4 dir_strength;   // xyz = wind direction W, w = strength s
    vec4 amplitude;      // A_k (metres)
    vec4 speed;          // f_k (noise tiles per second)
    vec4 bend;           // b_k
    vec4 leaf;           // push, leaf_turn, gust, flutter
    vec4 rates;          // flutter_speed, gust_speed, gust_scale, time
    uvec4 counts;        // levels, noise size S, unused, unused
} wind;

layout(std430, set = {{ WIND_GROUP }}, binding = 1) readonly buffer Branches {
    vec4 branches[];
};

layout(set = {{ WIND_GROUP }}, binding = 2) uniform texture2D noise_tex;

const vec3 WIND_Y = vec3(0.0, 1.0, 0.0);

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

vec3 rodrigues(vec3 v, vec3 a, float theta) {
    float c = cos(theta);
    float s = sin(theta);
    return v * c + cross(a, v) * s + a * (dot(a, v) * (1.0 - c));
}

// Branch sway D (§5.2): one branch-table fetch per level.
vec3 wind_branch_offset(vec4 weights, vec4 rows) {
    vec3 w_dir = wind.dir_strength.xyz;
    float strength = wind.dir_strength.w;
    float push = wind.leaf.x;
    float t = wind.rates.w;
    uint levels = min(wind.counts.x, {{ MAX_LEVELS }}u);
    vec3 d = vec3(0.0);
    for (uint k = 0u; k < levels; k++) {
        float r = rows[k];
        if (r < 0.0) {
            continue;
        }
        vec4 packed = branches[uint(r + 0.5) * 4u];    // the one fetch for this level
        float m = length(packed);
        float phase = m - 1.0;
        vec4 q = packed / m;
        vec3 right = quat_rotate(q, vec3(1.0, 0.0, 0.0));
        vec3 up = quat_rotate(q, vec3(0.0, 1.0, 0.0));
        vec2 n = wind_noise(vec2(t * wind.speed[k] + phase, phase + 0.25 * float(k))).rg;
        float w = weights[k];
        float wb = w > 0.0 ? pow(max(w, 1e-30), wind.bend[k]) : 0.0;
        d += wind.amplitude[k] * strength * wb
            * ((n.x + push * dot(w_dir, right)) * right + (n.y + push * dot(w_dir, up)) * up);
    }
    return d;
}

// Leaves (§5.3): turn into the wind, rolling gusts and own flutter about the petiole, plus D.
void wind_leaf(vec3 p, vec3 n, vec3 tangent, vec4 pivot, vec3 d,
               out vec3 p_out, out vec3 n_out, out vec3 t_out) {
    vec3 w_dir = wind.dir_strength.xyz;
    float strength = wind.dir_strength.w;
    float t = wind.rates.w;
    vec3 axis = normalize(cross(WIND_Y, w_dir));
    float theta = wind.leaf.y * strength;
    vec3 p0 = pivot.xyz;
    float phi = pivot.w;
    vec3 rel = p - p0;
    vec3 rel_turned = rodrigues(rel, axis, theta);
    float vg = wind.rates.y;
    float lg = wind.rates.z;
    vec3 g = wind_noise(vec2((p0.x - w_dir.x * vg * t) / lg, (p0.z - w_dir.z * vg * t) / lg));
    vec3 h = wind_noise(vec2(t * wind.rates.x + phi, phi + 0.5));
    vec3 e = wind.leaf.z * g + wind.leaf.w * h;
    vec3 side = cross(w_dir, WIND_Y);
    p_out = p0 + rel_turned + strength * length(rel) * (e.x * w_dir + e.y * WIND_Y + e.z * side) + d;
    n_out = rodrigues(n, axis, theta);
    t_out = rodrigues(tangent, axis, theta);
}
