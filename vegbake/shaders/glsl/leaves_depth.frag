#version 450
// Alpha test only: the leaves' fragment stage in the shadow-map and early-Z passes.

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"

layout(location = 3) in vec2 v_uv;

void main() {
    if (leaf_cut(MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a)) {
        discard;
    }
}
