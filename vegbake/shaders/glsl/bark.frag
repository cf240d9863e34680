#version 450
// Bark fragment stage: the texture samples into shade_bark (shading.vsl, shared with
// wgsl/bark.frag.wgsl); inside a LOD cross-fade band it drops the pixels the other level
// draws (lod_fade.vsl).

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
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

void main() {
    if (!lod_fade_keep(material.fade, gl_FragCoord.xy)) {     // LOD cross-fade (lod_fade.vsl)
        discard;
    }
    vec3 albedo_s = MATERIAL_SAMPLE(albedo_tex, v_uv).rgb;
    vec3 normal_s = MATERIAL_SAMPLE(normal_tex, v_uv).rgb;
    out_color = vec4(shade_bark(v_world, v_normal, v_tangent, albedo_s, normal_s, v_color.rgb), 1.0);
    out_id = ID_BARK;
}
