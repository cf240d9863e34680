// Lighting terms (paper §3.3, §3.3.1, §3.5); the GLSL twin of wgsl/lighting.wgsl.

const float PI = 3.14159265358979;
const uint POISSON_TAPS = {{ POISSON_TAPS }}u;
const vec2 POISSON[6] = vec2[6](
    vec2(-0.613392, 0.617481), vec2(0.170019, -0.040254), vec2(-0.299417, 0.791925),
    vec2(0.645680, 0.493210), vec2(-0.651784, -0.717887), vec2(0.421003, -0.797281));
const float SHADOW_RADIUS_TEXELS = 2.0;

const int LAYER_SLICES = 8;

// xy texture coordinates in the sun's maps, z light depth, w 0 outside them.
vec4 light_space(vec3 world) {
    vec4 lp = frame.light_view_proj * vec4(world, 1.0);
    vec3 ndc = lp.xyz / lp.w;
    vec2 uv = ndc.xy * vec2(0.5, -0.5) + vec2(0.5);
    bool inside = all(greaterThanEqual(uv, vec2(0.0))) && all(lessThanEqual(uv, vec2(1.0)))
               && ndc.z <= 1.0;
    return vec4(uv, ndc.z, inside ? 1.0 : 0.0);
}

// Opaque (bark) shadow: sum of 6 Poisson-distributed PCF lookups, normalised.
float bark_shadow(vec4 ls) {
    float depth = ls.z - frame.sun_color.w;
    float lit = 0.0;
    for (uint i = 0u; i < POISSON_TAPS; i++) {
        vec2 o = POISSON[i] * (SHADOW_RADIUS_TEXELS * frame.sun_dir.w);
        lit += textureLod(sampler2DShadow(shadow_map, shadow_sampler), vec3(ls.xy + o, depth), 0.0);
    }
    return lit / float(POISSON_TAPS);
}

// Leaf layers between the sun and the point; `own` = 1 leaves out a leaf's own entry.
float leaf_layers(vec4 ls, float own) {
    vec4 a = textureLod(sampler2D(layers_a, material_sampler), ls.xy, 0.0);
    vec4 b = textureLod(sampler2D(layers_b, material_sampler), ls.xy, 0.0);
    float s = (ls.z - frame.layers.x) * frame.layers.y;
    float n = 0.0;
    for (int j = 0; j < LAYER_SLICES; j++) {
        float count = j >= 4 ? b[j & 3] : a[j & 3];
        float fj = float(j);
        float in_front = clamp(s - fj, 0.0, 1.0);
        float own_j = (s >= fj && s < fj + 1.0) ? own : 0.0;
        n += max(count - own_j, 0.0) * in_front;
    }
    return n;
}

// Fraction of the sun (rgb) reaching `world`: bark shadow x leaf transmittance per layer.
vec3 sun_visibility(vec3 world, float own) {
    if (frame.flags.y == 0u) {
        return vec3(1.0);
    }
    vec4 ls = light_space(world);
    if (ls.w == 0.0) {
        return vec3(1.0);
    }
    float n = leaf_layers(ls, own);
    return bark_shadow(ls) * exp(n * log(max(frame.leaf_tint.rgb, vec3(1e-6))));
}

// Smith masking of one direction for Beckmann (Walter et al. 2007, eq. 27).
float smith_beckmann_g1(float cos_t, float m) {
    float c = clamp(cos_t, 1e-4, 1.0);
    float a = c / (m * sqrt(1.0 - c * c) + 1e-7);
    if (a >= 1.6) {
        return 1.0;
    }
    return (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a);
}

// Normalised microfacet specular (Walter et al. 2007): normalised Beckmann D, Smith G,
// Cook-Torrance Fresnel F (PHYSICS §4): f = F D G / (4 (N.L)(N.V)); returns f (N.L).
float cook_torrance(vec3 n, vec3 v, vec3 l, float m, float eta) {
    float nl = dot(n, l);
    float nv = dot(n, v);
    if (nl <= 0.0 || nv <= 0.0) {
        return 0.0;
    }
    vec3 h = normalize(l + v);
    float nh = max(dot(n, h), 1e-4);
    float vh = max(dot(v, h), 1e-4);
    float nh2 = nh * nh;
    float m2 = m * m;
    float d = exp(-((1.0 - nh2) / nh2) / m2) / (PI * m2 * nh2 * nh2);
    float g = smith_beckmann_g1(nl, m) * smith_beckmann_g1(nv, m);
    float c = vh;
    float gf = sqrt(max(eta * eta + c * c - 1.0, 0.0));
    float a = (gf - c) / (gf + c);
    float b = (c * (gf + c) - 1.0) / (c * (gf - c) + 1.0);
    float fresnel = 0.5 * a * a * (1.0 + b * b);
    return fresnel * d * g / (4.0 * nv);
}

const vec3 HL2_B0 = vec3(0.816496580927726, 0.0, 0.577350269189626);
const vec3 HL2_B1 = vec3(-0.408248290463863, 0.707106781186548, 0.577350269189626);
const vec3 HL2_B2 = vec3(-0.408248290463863, -0.707106781186548, 0.577350269189626);

// t(l) = sum_i c_i (l_ts . b_i'), b_i' = b_i mirrored into the back hemisphere (z -> -z).
float hl2_transmission(vec3 coeffs, vec3 l_ts) {
    vec3 mirror = vec3(1.0, 1.0, -1.0);
    float t = coeffs.x * dot(l_ts, HL2_B0 * mirror)
            + coeffs.y * dot(l_ts, HL2_B1 * mirror)
            + coeffs.z * dot(l_ts, HL2_B2 * mirror);
    return max(t, 0.0);
}

vec3 perturb_normal(vec3 n, vec4 tangent, vec3 texel, float scale) {
    vec3 t_raw = tangent.xyz - n * dot(n, tangent.xyz);
    if (dot(t_raw, t_raw) < 1e-12) {
        return n;
    }
    vec3 t = normalize(t_raw);
    vec3 b = cross(n, t) * (tangent.w < 0.0 ? -1.0 : 1.0);
    vec3 m = texel * 2.0 - vec3(1.0);
    m = vec3(m.xy * scale, m.z);
    return normalize(m.x * t + m.y * b + m.z * n);
}
