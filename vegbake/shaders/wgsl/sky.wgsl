// Preetham, Shirley & Smits (1999) analytic daylight as the background (PHYSICS §5).  The
// Perez coefficients and zenith values come from vegbake/viewer/sky.py (the same model gives
// the sun's direction and colour); this shader evaluates F(theta, gamma) per pixel.

struct Sky {
    inv_view_proj: mat4x4<f32>,
    sun_dir: vec4<f32>,          // xyz towards the sun, w = luminance scale
    perez_a: vec4<f32>,          // xyz = (Y, x, y) coefficient A
    perez_b: vec4<f32>,
    perez_c: vec4<f32>,
    perez_d: vec4<f32>,
    perez_e: vec4<f32>,
    zenith: vec4<f32>,           // xyz = (Y_z, x_z, y_z) / F(0, theta_s) per channel, w unused
};

@group(0) @binding(0) var<uniform> sky: Sky;

struct SkyVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyVarying {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - vec2<f32>(1.0);
    var o: SkyVarying;
    o.clip = vec4<f32>(xy, 1.0, 1.0);        // at the far plane: drawn behind everything
    o.ndc = xy;
    return o;
}

fn perez(theta_cos: f32, gamma: f32) -> vec3<f32> {
    let cg = cos(gamma);
    return (vec3<f32>(1.0) + sky.perez_a.xyz * exp(sky.perez_b.xyz / max(theta_cos, 0.01)))
         * (vec3<f32>(1.0) + sky.perez_c.xyz * exp(sky.perez_d.xyz * gamma) + sky.perez_e.xyz * cg * cg);
}

fn xyy_to_linear_srgb(yxy: vec3<f32>) -> vec3<f32> {
    let big_y = yxy.x;
    let x = yxy.y;
    let y = max(yxy.z, 1e-4);
    let xyz = vec3<f32>(x * big_y / y, big_y, (1.0 - x - y) * big_y / y);
    let m = mat3x3<f32>(
        vec3<f32>(3.2404542, -0.9692660, 0.0556434),
        vec3<f32>(-1.5371385, 1.8760108, -0.2040259),
        vec3<f32>(-0.4985314, 0.0415560, 1.0572252));
    return max(m * xyz, vec3<f32>(0.0));
}

@fragment
fn fs_sky(in: SkyVarying) -> @location(0) vec4<f32> {
    let far = sky.inv_view_proj * vec4<f32>(in.ndc, 1.0, 1.0);
    let near = sky.inv_view_proj * vec4<f32>(in.ndc, 0.0, 1.0);
    let dir = normalize(far.xyz / far.w - near.xyz / near.w);
    let up = max(dir.y, 0.0);
    let s = sky.sun_dir.xyz;
    let gamma = acos(clamp(dot(normalize(vec3<f32>(dir.x, max(dir.y, 0.001), dir.z)), s), -1.0, 1.0));
    var yxy = sky.zenith.xyz * perez(max(up, 0.001), gamma);
    var rgb = xyy_to_linear_srgb(yxy) * sky.sun_dir.w;
    if (dir.y < 0.0) {
        // Below the horizon: a dim ground colour lit by the horizon sky.
        rgb = rgb * vec3<f32>(0.35, 0.3, 0.22);
    }
    return vec4<f32>(rgb, 0.0);          // alpha 0: not the tree
}
