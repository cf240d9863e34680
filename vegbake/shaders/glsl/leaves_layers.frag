#version 450
// The leaf-layer map (translucent shadow): one count into this fragment's light-depth slice
// behind its texel's first leaf (leaves_front.frag), blended additively (leaf_layer_slice,
// leaf_layer_counts: lighting.vsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"

layout(location = 3) in vec2 v_uv;
layout(location = 0) out vec4 out_a;    // slices 0-3
layout(location = 1) out vec4 out_b;    // slices 4-7

void main() {
    float slope = fwidth(gl_FragCoord.z);   // light depth per texel, before any discard
    if (leaf_cut(MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a)) {
        discard;
    }
    vec2 size = vec2(textureSize(sampler2D(leaf_front, material_sampler), 0));
    float s = leaf_layer_slice(gl_FragCoord.z, slope, leaf_front_at(gl_FragCoord.xy / size));
    out_a = leaf_layer_counts(s, 0.0);
    out_b = leaf_layer_counts(s, 4.0);
}
