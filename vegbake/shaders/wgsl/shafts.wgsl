// Light shafts (seed paper §6.1; Mitchell, "Volumetric light scattering as a post-process",
// GPU Gems 3 ch. 13): an occlusion mask of the sky around the sun at half resolution (the
// tree, bark and ground black), blurred radially towards the sun's screen position, added to
// the HDR frame before tone mapping (post.wgsl fs_tonemap; this file includes post.wgsl and
// shares its bindings).
//
//   mask(x)   = L_sky(x) * exp(-|x - sun|^2 / SHAFT_RADIUS^2)        sky pixels only (id 0)
//   shafts(x) = sum_i decay^i * weight * mask(x + i (sun - x) density / N)   i = 0..N-1
//
// The falloff keeps the mask to the circumsolar sky (GPU Gems draws the sun and its glow);
// weight = 1 / N, so the shafts of an unoccluded sky are at most the glow itself.

#include "post.wgsl"

// 24 taps over the same 0.9 of the way to the sun with the decay per tap of 40 taps of 0.95
// (0.95^(40/24)): the same falloff and mean, 40 % fewer taps (docs/translucency.md §10)
const SHAFT_SAMPLES = 24;
const SHAFT_DENSITY = 0.9;
const SHAFT_DECAY = 0.918;
const SHAFT_RADIUS = 0.2;            // in uv units (a fifth of the frame)

// Half-resolution mask: the four full-resolution texels under this one, sky only.
@fragment
fn fs_shafts_mask(in: PostVarying) -> @location(0) vec4<f32> {
    let dims = vec2<i32>(textureDimensions(src_tex));
    let base = vec2<i32>(in.clip.xy) * 2;
    var c = vec3<f32>(0.0);
    for (var k = 0; k < 4; k = k + 1) {
        let p = clamp(base + vec2<i32>(k & 1, k >> 1u), vec2<i32>(0), dims - vec2<i32>(1));
        let sky = textureLoad(id_tex, p, 0).r == 0u;
        c = c + select(vec3<f32>(0.0), textureLoad(src_tex, p, 0).rgb, sky);
    }
    let d = in.uv - post.shafts.xy;
    let fall = exp(-dot(d, d) / (SHAFT_RADIUS * SHAFT_RADIUS));
    return vec4<f32>(c * 0.25 * fall, 1.0);
}

// Radial blur of the mask towards the sun (GPU Gems 3 ch. 13, listing 13-1).
@fragment
fn fs_shafts_blur(in: PostVarying) -> @location(0) vec4<f32> {
    let step = (post.shafts.xy - in.uv) * (SHAFT_DENSITY / f32(SHAFT_SAMPLES));
    var uv = in.uv;
    var c = vec3<f32>(0.0);
    var w = 1.0;
    for (var i = 0; i < SHAFT_SAMPLES; i = i + 1) {
        c = c + textureSampleLevel(src_tex, src_sampler, uv, 0.0).rgb * w;
        w = w * SHAFT_DECAY;
        uv = uv + step;
    }
    return vec4<f32>(c / f32(SHAFT_SAMPLES), 1.0);
}
