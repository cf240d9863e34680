#version 450
// Alpha test only: the leaves' fragment stage in the shadow-map and early-Z passes.

#include "frame.glsl"
#include "material.glsl"

layout(location = 3) in vec2 v_uv;

void main() {
    float alpha = MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a;
    if (material.flags.w != 0u && alpha < material.translucency.w) {
        discard;
    }
}
