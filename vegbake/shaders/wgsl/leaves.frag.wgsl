// Leaf fragment stage (paper §3.3, §3.5).
//
// fs_leaves        full shading (shade_leaf, shading.vsl: albedo and normal maps, diffuse,
//                  normalised Cook-Torrance specular on the side facing the light, HL2
//                  translucency on the side away from it, skylight, per-vertex AO), alpha
//                  test; id 3 into the id target.
// fs_leaves_depth  alpha test only (early-Z pass).
// fs_leaf_front    the leaf-layer map's depth pass: the first leaf from the sun per texel
//                  (min-blended), from which the slices start (deep opacity maps).
// fs_leaf_layers   the leaf-layer map (translucent shadow): one count into this fragment's
//                  light-depth slice behind its texel's first leaf, additively blended.

#include "frame.wgsl"
#include "material.wgsl"
#include "lighting.wgsl"
#include "shading.wgsl"
#include "lod_fade.wgsl"

fn leaf_alpha(uv: vec2<f32>) -> f32 {
    return textureSample(albedo_tex, material_sampler, uv).a * material.base_color.a;
}

// Hashed alpha test (material.flags.w == 2, RenderOptions.hashed_alpha; Wyman & McGuire,
// "Hashed alpha testing", I3D 2017): the albedo's mips 1+ hold the share of level 0's texels
// that pass the test, so a fragment at mip level >= 1 is kept with that probability, against
// a per-pixel hash (interleaved gradient noise, Jimenez 2014); at level 0 the material's cutoff
// as before, blended over the first level.  Every leaf pass computes the same threshold at a
// pixel, so the depth pre-pass and the shading pass keep the same fragments.
fn leaf_threshold(uv: vec2<f32>, pixel: vec2<f32>, world: vec3<f32>) -> f32 {
    let size = vec2<f32>(textureDimensions(albedo_tex, 0));
    let d = max(length(dpdx(uv) * size), length(dpdy(uv) * size));
    let lod = clamp(log2(max(d, 1e-6)), 0.0, 1.0);
    // the pixel's noise shifted by a hash of the fragment's position: leaves overlapping in
    // one pixel draw independent thresholds (one threshold for all keeps max(c1, c2), not the
    // union 1 - (1 - c1)(1 - c2))
    let ign = fract(52.9829189 * fract(dot(floor(pixel), vec2<f32>(0.06711056, 0.00583715))));
    let shift = fract(sin(dot(world, vec3<f32>(12.9898, 78.233, 37.719))) * 43758.5453);
    let hash = fract(ign + shift);
    let t = mix(material.translucency.w, clamp(hash, 0.004, 0.996), lod);
    return select(material.translucency.w, t, material.flags.w == 2u);
}

fn leaf_cut_at(alpha: f32, uv: vec2<f32>, pixel: vec2<f32>, world: vec3<f32>) -> bool {
    let t = leaf_threshold(uv, pixel, world);
    return material.flags.w != 0u && alpha < t;
}

// The alpha test of the sun's passes (fs_leaf_front, fs_leaf_layers): with frame.flags.w bit 4
// (RenderOptions.layer_full_alpha) at the albedo's full resolution, level 0: each texel of the
// maps is one ray from the sun, which the leaf's own shape stops or not (as a path tracer's
// does).  A small leaf covers a texel or two there, where the implicit mip level is the whole
// leaf's or coarser: its averaged alpha failed the cutoff and Sapling's japanese_maple put half
// its leaf area in the 512-texel map (19.6 of 38.6 m^2; docs/translucency.md s18).
fn leaf_light_cut(uv: vec2<f32>, pixel: vec2<f32>, world: vec3<f32>) -> bool {
    if ((frame.flags.w & 16u) != 0u) {     // uniform: one texture read either way
        return material.flags.w != 0u
            && textureSampleLevel(albedo_tex, material_sampler, uv, 0.0).a * material.base_color.a
                < material.translucency.w;
    }
    return leaf_cut_at(leaf_alpha(uv), uv, pixel, world);
}

@fragment
fn fs_leaves_depth(in: TreeVarying) {
    if (leaf_cut_at(leaf_alpha(in.uv), in.uv, in.clip.xy, in.world) || !lod_fade_keep(material.fade, in.clip.xy)) {
        discard;
    }
}

struct LayerOut {
    @location(0) a: vec4<f32>,      // slices 0-3
    @location(1) b: vec4<f32>,      // slices 4-7
};

@fragment
fn fs_leaf_front(in: TreeVarying) -> @location(0) vec4<f32> {
    let slope = fwidth(in.clip.z);      // light depth per texel, before any discard
    if (leaf_light_cut(in.uv, in.clip.xy, in.world)) {
        discard;
    }
    return leaf_front_depth(in.clip.z, slope);
}

@fragment
fn fs_leaf_layers(in: TreeVarying) -> LayerOut {
    let slope = fwidth(in.clip.z);      // light depth per texel, before any discard
    if (leaf_light_cut(in.uv, in.clip.xy, in.world)) {
        discard;
    }
    let s = leaf_layer_slice(in.clip.z, slope, leaf_front_at(light_space(in.world).xy));
    return LayerOut(leaf_layer_counts(s, 0.0), leaf_layer_counts(s, 4.0));
}

@fragment
fn fs_leaves(in: TreeVarying, @builtin(front_facing) front: bool) -> ShadedOut {
    // Each side has its own texture set (VEGBAKE_leaf.back): sample both, pick by facing.
    let albedo_s = textureSample(albedo_tex, material_sampler, in.uv);
    let normal_f = textureSample(normal_tex, material_sampler, in.uv).rgb;
    let hl2_f = textureSample(hl2_tex, material_sampler, in.uv).rgb;
    let trans_f = textureSample(translucency_tex, material_sampler, in.uv).rgb;
    let back_s = textureSample(back_albedo_tex, material_sampler, in.uv).rgb;
    let normal_b = textureSample(back_normal_tex, material_sampler, in.uv).rgb;
    let hl2_b = textureSample(back_hl2_tex, material_sampler, in.uv).rgb;
    let trans_b = textureSample(back_translucency_tex, material_sampler, in.uv).rgb;
    if (leaf_cut_at(albedo_s.a * material.base_color.a, in.uv, in.clip.xy, in.world)
        || !lod_fade_keep(material.fade, in.clip.xy)) {
        discard;
    }
    let color = shade_leaf(in.world, in.normal, in.tangent, front,
                           select(back_s, albedo_s.rgb, front), select(normal_b, normal_f, front),
                           select(hl2_b, hl2_f, front), select(trans_b, trans_f, front),
                           in.color, in.color_back);
    return ShadedOut(vec4<f32>(color, 1.0), ID_LEAVES);
}
