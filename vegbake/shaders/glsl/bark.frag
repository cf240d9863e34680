#version 450
// Bark fragment stage: albedo and normal maps, Lambert diffuse with the sun that reaches it,
// AO ambient; the GLSL twin of wgsl/bark.frag.wgsl.

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"

layout(location = 0) in vec3 v_world;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec4 v_tangent;
layout(location = 3) in vec2 v_uv;
layout(location = 4) in vec3 v_color;
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

void main() {
    vec3 albedo = MATERIAL_SAMPLE(albedo_tex, v_uv).rgb * material.base_color.rgb;
    vec3 n_geo = normalize(v_normal);
    vec3 n = perturb_normal(n_geo, v_tangent, MATERIAL_SAMPLE(normal_tex, v_uv).rgb,
                            material.optics.z);
    vec3 l = frame.sun_dir.xyz;
    vec3 ao = material.flags.y != 0u ? v_color : vec3(1.0);
    vec3 sun = sun_visibility(v_world, 0.0) * frame.sun_color.rgb;
    out_color = vec4(albedo * ao * frame.ambient.rgb + albedo / PI * max(dot(n, l), 0.0) * sun, 1.0);
    out_id = ID_BARK;
}
