// Lighting terms (paper §3.3, §3.3.1, §3.5): shadows, Cook-Torrance, HL2 translucency.

const PI = 3.14159265358979;
const POISSON_TAPS = {{ POISSON_TAPS }}u;

// Six Poisson-disc taps (unit disc), paper §3.3.1: the sum of 6 PCF lookups.
const POISSON = array<vec2<f32>, 6>(
    vec2<f32>(-0.613392, 0.617481),
    vec2<f32>(0.170019, -0.040254),
    vec2<f32>(-0.299417, 0.791925),
    vec2<f32>(0.645680, 0.493210),
    vec2<f32>(-0.651784, -0.717887),
    vec2<f32>(0.421003, -0.797281),
);

const SHADOW_RADIUS_TEXELS = 2.0;

// Fraction of the sun that reaches `world` (1 lit, 0 shadowed).
fn shadow_factor(world: vec3<f32>, n_geo: vec3<f32>) -> f32 {
    if (frame.flags.y == 0u) {
        return 1.0;
    }
    let texel = frame.sun_dir.w;
    let offset_world = world + n_geo * 0.0;
    let lp = frame.light_view_proj * vec4<f32>(offset_world, 1.0);
    let ndc = lp.xyz / lp.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5);
    if (any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) || ndc.z > 1.0) {
        return 1.0;
    }
    let depth = ndc.z - frame.sun_color.w;
    var lit = 0.0;
    for (var i = 0u; i < POISSON_TAPS; i = i + 1u) {
        let o = POISSON[i] * (SHADOW_RADIUS_TEXELS * texel);
        lit = lit + textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, depth);
    }
    return lit / f32(POISSON_TAPS);
}

// Cook-Torrance 1982 with the Beckmann distribution (PHYSICS §4); returns f * (N.L).
fn cook_torrance(n: vec3<f32>, v: vec3<f32>, l: vec3<f32>, m: f32, eta: f32) -> f32 {
    let nl = dot(n, l);
    let nv = dot(n, v);
    if (nl <= 0.0 || nv <= 0.0) {
        return 0.0;
    }
    let h = normalize(l + v);
    let nh = max(dot(n, h), 1e-4);
    let vh = max(dot(v, h), 1e-4);
    let nh2 = nh * nh;
    let m2 = m * m;
    let tan2 = (1.0 - nh2) / nh2;
    let d = exp(-tan2 / m2) / (m2 * nh2 * nh2);
    let g = min(1.0, min(2.0 * nh * nv / vh, 2.0 * nh * nl / vh));
    let c = vh;
    let g_f = sqrt(max(eta * eta + c * c - 1.0, 0.0));
    let a = (g_f - c) / (g_f + c);
    let b = (c * (g_f + c) - 1.0) / (c * (g_f - c) + 1.0);
    let fresnel = 0.5 * a * a * (1.0 + b * b);
    return fresnel * d * g / (PI * nv);      // f (N.L) with f = F D G / (pi (N.L)(N.V))
}

// Half-Life 2 basis (PHYSICS §1), tangent space with z along the normal.
const HL2_B0 = vec3<f32>(0.816496580927726, 0.0, 0.577350269189626);
const HL2_B1 = vec3<f32>(-0.408248290463863, 0.707106781186548, 0.577350269189626);
const HL2_B2 = vec3<f32>(-0.408248290463863, -0.707106781186548, 0.577350269189626);

// Transmitted intensity t(l) = sum_i c_i (l_ts . b_i) with the basis mirrored into the back
// hemisphere (z -> -z): plain dot products, negative values allowed, clamped at the end.
fn hl2_transmission(coeffs: vec3<f32>, l_ts: vec3<f32>) -> f32 {
    let mirror = vec3<f32>(1.0, 1.0, -1.0);
    let t = coeffs.x * dot(l_ts, HL2_B0 * mirror)
          + coeffs.y * dot(l_ts, HL2_B1 * mirror)
          + coeffs.z * dot(l_ts, HL2_B2 * mirror);
    return max(t, 0.0);
}

// Tangent-space normal map (glTF: RGB in [0, 1], +Y up in texture space).
fn perturb_normal(n: vec3<f32>, tangent: vec4<f32>, texel: vec3<f32>, scale: f32) -> vec3<f32> {
    let t_raw = tangent.xyz - n * dot(n, tangent.xyz);
    if (dot(t_raw, t_raw) < 1e-12) {
        return n;
    }
    let t = normalize(t_raw);
    let b = cross(n, t) * select(1.0, -1.0, tangent.w < 0.0);
    var m = texel * 2.0 - vec3<f32>(1.0);
    m = vec3<f32>(m.xy * scale, m.z);
    return normalize(m.x * t + m.y * b + m.z * n);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + vec3<f32>(0.055)) / 1.055, vec3<f32>(2.4)), c / 12.92,
                  c <= vec3<f32>(0.04045));
}
