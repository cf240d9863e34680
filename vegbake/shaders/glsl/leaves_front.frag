#version 450
// The leaf-layer map's depth pass: this fragment's light depth over the leaves' range,
// min-blended, the first leaf from the sun per texel (leaf_front_depth: lighting.vsl; as
// fs_leaf_front in wgsl/leaves.frag.wgsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"

layout(location = 3) in vec2 v_uv;
layout(location = 0) out vec4 out_front;

void main() {
    if (leaf_cut(MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a)) {
        discard;
    }
    out_front = leaf_front_depth(gl_FragCoord.z);
}
