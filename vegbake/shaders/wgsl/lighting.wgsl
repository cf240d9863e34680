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
const LAYER_SLICES = 8;

// Where `world` falls in the sun's maps: xy texture coordinates, z light depth (0 at the
// near plane, growing away from the sun), w 0 outside the maps.
fn light_space(world: vec3<f32>) -> vec4<f32> {
    let lp = frame.light_view_proj * vec4<f32>(world, 1.0);
    let ndc = lp.xyz / lp.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5);
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) && ndc.z <= 1.0;
    return vec4<f32>(uv, ndc.z, select(0.0, 1.0, inside));
}

// Opaque shadow (the bark's shadow map): the sum of 6 Poisson PCF lookups, 1 lit, 0 shadowed.
fn bark_shadow(ls: vec4<f32>) -> f32 {
    let texel = frame.sun_dir.w;
    let depth = ls.z - frame.sun_color.w;
    var lit = 0.0;
    for (var i = 0u; i < POISSON_TAPS; i = i + 1u) {
        let o = POISSON[i] * (SHADOW_RADIUS_TEXELS * texel);
        lit = lit + textureSampleCompareLevel(shadow_map, shadow_sampler, ls.xy + o, depth);
    }
    return lit / f32(POISSON_TAPS);
}

// Leaf layers between the sun and the point, from the leaf-layer map (8 light-depth slices
// of leaf counts, each slice's leaves taken as spread evenly over its depth).  `own` is 1
// for a leaf: its own entry in its slice is left out, so a leaf never shadows itself.
fn leaf_layers(ls: vec4<f32>, own: f32) -> f32 {
    let a = textureSampleLevel(layers_a, material_sampler, ls.xy, 0.0);
    let b = textureSampleLevel(layers_b, material_sampler, ls.xy, 0.0);
    let s = (ls.z - frame.layers.x) * frame.layers.y;
    var n = 0.0;
    for (var j = 0; j < LAYER_SLICES; j = j + 1) {
        let count = select(a[j & 3], b[j & 3], j >= 4);
        let fj = f32(j);
        let in_front = clamp(s - fj, 0.0, 1.0);
        let own_j = select(0.0, own, s >= fj && s < fj + 1.0);
        n = n + max(count - own_j, 0.0) * in_front;
    }
    return n;
}

// Fraction of the sun (rgb) that reaches `world`: the bark's opaque shadow times the leaf
// transmittance once per leaf layer in front (paper §3.4's per-layer attenuation, as the AO).
// `own` = 1 on leaves (see leaf_layers), 0 elsewhere.
fn sun_visibility(world: vec3<f32>, own: f32) -> vec3<f32> {
    if (frame.flags.y == 0u) {
        return vec3<f32>(1.0);
    }
    let ls = light_space(world);
    if (ls.w == 0.0) {
        return vec3<f32>(1.0);
    }
    let n = leaf_layers(ls, own);
    let tint = exp(n * log(max(frame.leaf_tint.rgb, vec3<f32>(1e-6))));
    return bark_shadow(ls) * tint;
}

// Smith's masking of one direction for the Beckmann distribution (Walter et al. 2007, eq. 27:
// the rational approximation of the exact erf form, within 0.35 %).
fn smith_beckmann_g1(cos_t: f32, m: f32) -> f32 {
    let c = clamp(cos_t, 1e-4, 1.0);
    let a = c / (m * sqrt(1.0 - c * c) + 1e-7);
    if (a >= 1.6) {
        return 1.0;
    }
    return (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a);
}

// Microfacet specular, normalised (Walter et al. 2007): f = F D G / (4 (N.L)(N.V)) with the
// normalised Beckmann D = exp(-tan^2(a)/m^2) / (pi m^2 cos^4(a)), Smith's shadowing-masking
// G = G1(N.L) G1(N.V) and the unpolarised Fresnel F of Cook & Torrance (PHYSICS §4).  Its
// directional albedo stays <= F (tests/test_shading.py).  The 1982 form, F D G / (pi (N.L)(N.V))
// with an unnormalised D and the V-cavity G, is 4x brighter and unbounded at grazing angles
// (backlit leaves seen edge-on: N.L, N.V -> 0).  Returns f (N.L).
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
    let d = exp(-tan2 / m2) / (PI * m2 * nh2 * nh2);
    let g = smith_beckmann_g1(nl, m) * smith_beckmann_g1(nv, m);
    let c = vh;
    let g_f = sqrt(max(eta * eta + c * c - 1.0, 0.0));
    let a = (g_f - c) / (g_f + c);
    let b = (c * (g_f + c) - 1.0) / (c * (g_f - c) + 1.0);
    let fresnel = 0.5 * a * a * (1.0 + b * b);
    return fresnel * d * g / (4.0 * nv);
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
