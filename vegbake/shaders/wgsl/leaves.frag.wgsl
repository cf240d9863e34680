// Leaf fragment stage (paper §3.3, §3.5).
//
// fs_leaves        full shading (shade_leaf, shading.vsl: albedo and normal maps, diffuse,
//                  normalised Cook-Torrance specular on the side facing the light, HL2
//                  translucency on the side away from it, skylight, per-vertex AO), alpha
//                  test; id 3 into the id target.
// fs_leaves_depth  alpha test only (early-Z pass).
// fs_leaf_layers   the leaf-layer map (translucent shadow): one count into this fragment's
//                  light-depth slice, additively blended.

#include "frame.wgsl"
#include "material.wgsl"
#include "lighting.wgsl"
#include "shading.wgsl"
#include "lod_fade.wgsl"

fn leaf_alpha(uv: vec2<f32>) -> f32 {
    return textureSample(albedo_tex, material_sampler, uv).a * material.base_color.a;
}

@fragment
fn fs_leaves_depth(in: TreeVarying) {
    if (leaf_cut(leaf_alpha(in.uv)) || !lod_fade_keep(material.fade, in.clip.xy)) {
        discard;
    }
}

struct LayerOut {
    @location(0) a: vec4<f32>,      // slices 0-3
    @location(1) b: vec4<f32>,      // slices 4-7
};

@fragment
fn fs_leaf_layers(in: TreeVarying) -> LayerOut {
    if (leaf_cut(leaf_alpha(in.uv))) {
        discard;
    }
    let s = leaf_layer_slice(in.clip.z);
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
    if (leaf_cut(albedo_s.a * material.base_color.a) || !lod_fade_keep(material.fade, in.clip.xy)) {
        discard;
    }
    let color = shade_leaf(in.world, in.normal, in.tangent, front,
                           select(back_s, albedo_s.rgb, front), select(normal_b, normal_f, front),
                           select(hl2_b, hl2_f, front), select(trans_b, trans_f, front),
                           in.color, in.color_back);
    return ShadedOut(vec4<f32>(color, 1.0), ID_LEAVES);
}
