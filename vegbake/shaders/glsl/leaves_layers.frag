#version 450
// The leaf-layer map (translucent shadow): one count into this fragment's light-depth slice
// behind its texel's first leaf (leaves_front.frag), blended additively (leaf_layer_slice,
// leaf_layer_counts: lighting.vsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"

layout(location = 0) in vec3 v_world;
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
layout(location = 0) out vec4 out_a;    // slices 0-3
layout(location = 1) out vec4 out_b;    // slices 4-7

void main() {
    float slope = fwidth(gl_FragCoord.z);   // light depth per texel, before any discard
    if (leaf_cut(light_pass_alpha(v_uv))) {
        discard;
    }
    float s = leaf_layer_slice(gl_FragCoord.z, slope, leaf_front_at(light_space(v_world).xy));
    out_a = leaf_layer_counts(s, 0.0);
    out_b = leaf_layer_counts(s, 4.0);
}
