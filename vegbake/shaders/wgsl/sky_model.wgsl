// Preetham, Shirley & Smits (1999) analytic daylight (PHYSICS §5), shared by the sky and the
// ground's haze.  The Perez coefficients and zenith values come from vegbake/viewer/sky.py
// (the same model gives the sun's direction and colour); sky_radiance evaluates F(theta, gamma).

struct Sky {
    inv_view_proj: mat4x4<f32>,
    sun_dir: vec4<f32>,          // xyz towards the sun, w = luminance scale
    perez_a: vec4<f32>,          // xyz = (Y, x, y) coefficient A
    perez_b: vec4<f32>,
    perez_c: vec4<f32>,
    perez_d: vec4<f32>,
    perez_e: vec4<f32>,
    zenith: vec4<f32>,           // xyz = (Y_z, x_z, y_z) / F(0, theta_s) per channel, w unused
    sun_disc: vec4<f32>,         // rgb radiance of the drawn sun disc, w cos(its radius)
};

@group({{ SKY_GROUP }}) @binding(0) var<uniform> sky: Sky;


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

// Linear sky radiance towards unit `dir` (the horizon's value below the horizon).
fn sky_radiance(dir: vec3<f32>) -> vec3<f32> {
    let up = max(dir.y, 0.0);
    let s = sky.sun_dir.xyz;
    let gamma = acos(clamp(dot(normalize(vec3<f32>(dir.x, max(dir.y, 0.001), dir.z)), s), -1.0, 1.0));
    let yxy = sky.zenith.xyz * perez(max(up, 0.001), gamma);
    return xyy_to_linear_srgb(yxy) * sky.sun_dir.w;
}
