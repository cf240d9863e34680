// Lighting terms (paper §3.3, §3.3.1, §3.5); the GLSL twin of wgsl/lighting.wgsl.

const float PI = 3.14159265358979;
const uint POISSON_TAPS = {{ POISSON_TAPS }}u;
const vec2 POISSON[6] = vec2[6](
    vec2(-0.613392, 0.617481), vec2(0.170019, -0.040254), vec2(-0.299417, 0.791925),
    vec2(0.645680, 0.493210), vec2(-0.651784, -0.717887), vec2(0.421003, -0.797281));
const float SHADOW_RADIUS_TEXELS = 2.0;

// Sum of 6 Poisson-distributed PCF lookups (comparison sampler), normalised.
float shadow_factor(vec3 world, vec3 n_geo) {
    if (frame.flags.y == 0u) {
        return 1.0;
    }
    vec4 lp = frame.light_view_proj * vec4(world, 1.0);
    vec3 ndc = lp.xyz / lp.w;
    vec2 uv = ndc.xy * vec2(0.5, -0.5) + vec2(0.5);
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0))) || ndc.z > 1.0) {
        return 1.0;
    }
    float depth = ndc.z - frame.sun_color.w;
    float lit = 0.0;
    for (uint i = 0u; i < POISSON_TAPS; i++) {
        vec2 o = POISSON[i] * (SHADOW_RADIUS_TEXELS * frame.sun_dir.w);
        lit += textureLod(sampler2DShadow(shadow_map, shadow_sampler), vec3(uv + o, depth), 0.0);
    }
    return lit / float(POISSON_TAPS);
}

// Cook-Torrance 1982 with Beckmann D (PHYSICS §4); returns f * (N.L).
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
    float d = exp(-((1.0 - nh2) / nh2) / m2) / (m2 * nh2 * nh2);
    float g = min(1.0, min(2.0 * nh * nv / vh, 2.0 * nh * nl / vh));
    float c = vh;
    float gf = sqrt(max(eta * eta + c * c - 1.0, 0.0));
    float a = (gf - c) / (gf + c);
    float b = (c * (gf + c) - 1.0) / (c * (gf - c) + 1.0);
    float fresnel = 0.5 * a * a * (1.0 + b * b);
    return fresnel * d * g / (PI * nv);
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
