// The ground under the tree (viewer only; not part of the asset): a procedural mix of grass
// and soil that receives the tree's shadow, fading into the horizon through aerial haze.

#include "frame.wgsl"
#include "lighting.wgsl"
#include "sky_model.wgsl"

struct GroundVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_ground(@location(0) position: vec3<f32>) -> GroundVarying {
    var o: GroundVarying;
    o.clip = frame.view_proj * vec4<f32>(position, 1.0);
    o.world = position;
    return o;
}

// Integer-lattice hash to [0, 1) (no trigonometry: the same on every GPU to float precision).
fn ground_hash(p: vec2<f32>) -> f32 {
    var q = fract(p * vec2<f32>(0.1031, 0.1030));
    q = q + dot(q, q.yx + vec2<f32>(33.33));
    return fract((q.x + q.y) * q.x);
}

fn value_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let u = f * f * (vec2<f32>(3.0) - 2.0 * f);
    let a = ground_hash(i);
    let b = ground_hash(i + vec2<f32>(1.0, 0.0));
    let c = ground_hash(i + vec2<f32>(0.0, 1.0));
    let d = ground_hash(i + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

// Four octaves; `fade` (0..1) drops the fine octaves where a pixel covers many of their cells,
// so the far ground averages to its mean instead of aliasing into noise.
fn ground_fbm(p: vec2<f32>, footprint: f32) -> f32 {
    var sum = 0.0;
    var amp = 0.5;
    var freq = 1.0;
    for (var i = 0; i < 4; i = i + 1) {
        let fade = clamp(1.5 - footprint * freq, 0.0, 1.0);
        sum = sum + amp * mix(0.5, value_noise(p * freq), fade);
        freq = freq * 2.03;
        amp = amp * 0.5;
    }
    return sum / 0.9375;
}

@fragment
fn fs_ground(in: GroundVarying) -> ShadedOut {
    let n = vec3<f32>(0.0, 1.0, 0.0);
    let xz = in.world.xz;
    let footprint = length(fwidth(xz));
    // patches of grass and bare soil (metre scale), tufts (decimetre scale)
    let patches = ground_fbm(xz * 0.35, footprint * 0.35);
    let tufts = ground_fbm(xz * 4.0 + vec2<f32>(17.0, 5.0), footprint * 4.0);
    let grass = mix(vec3<f32>(0.045, 0.085, 0.022), vec3<f32>(0.085, 0.13, 0.035), tufts);
    let soil = mix(vec3<f32>(0.07, 0.052, 0.034), vec3<f32>(0.11, 0.082, 0.05), tufts);
    let albedo = mix(soil, grass, smoothstep(0.3, 0.55, patches));
    let sun = sun_visibility(in.world, 0.0);
    let l = frame.sun_dir.xyz;
    var color = albedo * frame.ambient.rgb
              + albedo / PI * max(dot(n, l), 0.0) * sun * frame.sun_color.rgb;
    // aerial perspective (Beer-Lambert over the path to the eye): the ground fades into the
    // sky's own horizon radiance in that direction, so there is no hard horizon line
    let to_eye = in.world - frame.camera_pos.xyz;
    let dist = length(to_eye);
    let haze = 1.0 - exp(-dist * frame.haze.x);
    let horizon = sky_radiance(vec3<f32>(to_eye.x, 0.0, to_eye.z) / max(length(to_eye.xz), 1e-6));
    color = mix(color, horizon, haze);
    // alpha marks the tree's shadow (0 where fully lit): tests use it as "where the tree is"
    let shadow = dot(sun, vec3<f32>(0.2126, 0.7152, 0.0722));
    return ShadedOut(vec4<f32>(color, 1.0 - shadow), ID_GROUND);
}
