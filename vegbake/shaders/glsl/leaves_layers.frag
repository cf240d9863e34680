#version 450
// The leaf-layer map (translucent shadow): one count into this fragment's light-depth slice,
// blended additively; the GLSL twin of fs_leaf_layers in wgsl/leaves.frag.wgsl.

#include "frame.glsl"
#include "material.glsl"

layout(location = 3) in vec2 v_uv;
layout(location = 0) out vec4 out_a;    // slices 0-3
layout(location = 1) out vec4 out_b;    // slices 4-7

void main() {
    float alpha = MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a;
    if (material.flags.w != 0u && alpha < material.translucency.w) {
        discard;
    }
    float s = clamp(floor((gl_FragCoord.z - frame.layers.x) * frame.layers.y), 0.0, 7.0);
    out_a = vec4(equal(vec4(s), vec4(0.0, 1.0, 2.0, 3.0)));
    out_b = vec4(equal(vec4(s), vec4(4.0, 5.0, 6.0, 7.0)));
}
