#version 450
// Leaf fragment stage (paper §3.3, §3.5): the texture samples into shade_leaf (shading.vsl,
// shared with fs_leaves in wgsl/leaves.frag.wgsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"
#include "lod_fade.glsl"

layout(location = 0) in vec3 v_world;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec4 v_tangent;
layout(location = 3) in vec2 v_uv;
layout(location = 4) in vec4 v_color;
layout(location = 5) in vec4 v_color_back;
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

void main() {
    bool front = gl_FrontFacing;
    vec4 albedo_s = MATERIAL_SAMPLE(albedo_tex, v_uv);
    vec3 normal_s = front ? MATERIAL_SAMPLE(normal_tex, v_uv).rgb : MATERIAL_SAMPLE(back_normal_tex, v_uv).rgb;
    vec3 hl2_s = front ? MATERIAL_SAMPLE(hl2_tex, v_uv).rgb : MATERIAL_SAMPLE(back_hl2_tex, v_uv).rgb;
    vec3 trans_s = front ? MATERIAL_SAMPLE(translucency_tex, v_uv).rgb
                         : MATERIAL_SAMPLE(back_translucency_tex, v_uv).rgb;
    vec3 back_s = MATERIAL_SAMPLE(back_albedo_tex, v_uv).rgb;
    if (leaf_cut(albedo_s.a * material.base_color.a)
        || !lod_fade_keep(material.fade, gl_FragCoord.xy)) {    // LOD cross-fade (lod_fade.vsl)
        discard;
    }
    out_color = vec4(shade_leaf(v_world, v_normal, v_tangent, front, front ? albedo_s.rgb : back_s,
                                normal_s, hl2_s, trans_s, v_color, v_color_back), 1.0);
    out_id = ID_LEAVES;
}
