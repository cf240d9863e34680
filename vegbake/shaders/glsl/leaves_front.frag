#version 450
// The leaf-layer map's depth pass: this fragment's light depth over the leaves' range,
// min-blended, the first leaf from the sun per texel (leaf_front_depth: lighting.vsl; as
// fs_leaf_front in wgsl/leaves.frag.wgsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"

layout(location = 3) in vec2 v_uv;

// The alpha the sun's passes test: at the albedo's full resolution (level 0) with frame.flags.w
// bit 4 (RenderOptions.layer_full_alpha; as leaf_light_cut in wgsl/leaves.frag.wgsl), else at
// the implicit mip level.
float light_pass_alpha(vec2 uv) {
    if ((frame.flags.w & 16u) != 0u) {     // uniform: one texture read either way
        return textureLod(sampler2D(albedo_tex, material_sampler), uv, 0.0).a * material.base_color.a;
    }
    return MATERIAL_SAMPLE(albedo_tex, uv).a * material.base_color.a;
}
layout(location = 0) out vec4 out_front;

void main() {
    float slope = fwidth(gl_FragCoord.z);   // light depth per texel, before any discard
    if (leaf_cut(light_pass_alpha(v_uv))) {
        discard;
    }
    out_front = leaf_front_depth(gl_FragCoord.z, slope);
}
