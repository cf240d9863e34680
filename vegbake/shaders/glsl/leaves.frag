#version 450
// Leaf fragment stage (paper §3.3, §3.5); the GLSL twin of fs_leaves in wgsl/leaves.frag.wgsl.

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"

layout(location = 0) in vec3 v_world;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec4 v_tangent;
layout(location = 3) in vec2 v_uv;
layout(location = 4) in vec3 v_color;
layout(location = 5) in vec3 v_color_back;
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

// E(n) / pi in the sky's colour: the sky's irradiance on a surface facing unit n (a linear fit,
// frame.ambient.w + frame.haze.yzw . n; vegbake/viewer/sky.py sky_irradiance_fit).
vec3 sky_light(vec3 n) {
    float e = max(frame.ambient.w + dot(frame.haze.yzw, n), 0.0);
    vec3 chroma = frame.ambient.rgb / max(dot(frame.ambient.rgb, vec3(0.2126, 0.7152, 0.0722)), 1e-6);
    return chroma * e / PI;
}

void main() {
    vec4 albedo_s = MATERIAL_SAMPLE(albedo_tex, v_uv);
    bool front = gl_FrontFacing;
    vec3 normal_s = front ? MATERIAL_SAMPLE(normal_tex, v_uv).rgb : MATERIAL_SAMPLE(back_normal_tex, v_uv).rgb;
    vec3 hl2_s = front ? MATERIAL_SAMPLE(hl2_tex, v_uv).rgb : MATERIAL_SAMPLE(back_hl2_tex, v_uv).rgb;
    vec3 trans_s = front ? MATERIAL_SAMPLE(translucency_tex, v_uv).rgb
                         : MATERIAL_SAMPLE(back_translucency_tex, v_uv).rgb;
    vec3 back_s = MATERIAL_SAMPLE(back_albedo_tex, v_uv).rgb;
    if (material.flags.w != 0u && albedo_s.a * material.base_color.a < material.translucency.w) {
        discard;
    }
    float side = gl_FrontFacing ? 1.0 : -1.0;
    vec3 n_geo = normalize(v_normal) * side;
    vec4 tangent = vec4(v_tangent.xyz, v_tangent.w * side);
    vec3 n = perturb_normal(n_geo, tangent, normal_s, material.optics.z);
    vec3 v = normalize(frame.camera_pos.xyz - v_world);
    vec3 l = frame.sun_dir.xyz;
    vec3 albedo = (gl_FrontFacing ? albedo_s.rgb : back_s) * material.base_color.rgb;
    // the sun reaching this leaf's lit side: other leaves and bark, never the leaf itself
    vec3 sun = sun_visibility(v_world, 1.0) * frame.sun_color.rgb;
    vec3 ao = material.flags.y != 0u ? (front ? v_color : v_color_back) : vec3(1.0);

    vec3 color = albedo * ao * ((frame.flags.w & 1u) != 0u ? sky_light(n) : frame.ambient.rgb);
    if (dot(n_geo, l) > 0.0) {
        color += albedo / PI * max(dot(n, l), 0.0) * sun;
        if (frame.flags.z != 0u) {
            color += material.optics.w * cook_torrance(n, v, l, material.optics.x, material.optics.y)
                   * sun;
        }
    } else if (frame.flags.x != 0u && material.flags.z != 0u) {
        vec3 tt = normalize(tangent.xyz - n_geo * dot(n_geo, tangent.xyz) + vec3(1e-7, 0.0, 0.0));
        vec3 bb = cross(n_geo, tt) * (tangent.w < 0.0 ? -1.0 : 1.0);
        vec3 l_ts = vec3(dot(l, tt), dot(l, bb), dot(l, n_geo));
        vec3 coeffs = hl2_s * material.hl2_scale.rgb + material.hl2_bias.rgb;
        color += hl2_transmission(coeffs, l_ts) * trans_s * material.translucency.rgb * sun / PI;
    }
    if (frame.flags.x != 0u && material.flags.z != 0u && (frame.flags.w & 2u) != 0u) {
        // skylight through the leaf (far side's irradiance and AO, diffuse transmittance)
        vec3 ao_far = material.flags.y != 0u ? (front ? v_color_back : v_color) : vec3(1.0);
        vec3 coeffs_d = hl2_s * material.hl2_scale.rgb + material.hl2_bias.rgb;
        color += hl2_transmission(coeffs_d, vec3(0.0, 0.0, -1.0)) * trans_s
               * material.translucency.rgb * ao_far * sky_light(-n_geo);
    }
    out_color = vec4(color, 1.0);
    out_id = ID_LEAVES;
}
