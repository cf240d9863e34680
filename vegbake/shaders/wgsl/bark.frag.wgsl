// Bark fragment stage: albedo and normal maps, Lambert diffuse with the sun that reaches it
// (bark shadow, leaf layers), AO ambient; id 2 into the id target.

#include "frame.wgsl"
#include "material.wgsl"
#include "lighting.wgsl"

@fragment
fn fs_bark(in: TreeVarying) -> ShadedOut {
    let albedo = textureSample(albedo_tex, material_sampler, in.uv).rgb * material.base_color.rgb;
    let normal_s = textureSample(normal_tex, material_sampler, in.uv).rgb;
    let n_geo = normalize(in.normal);
    let n = perturb_normal(n_geo, in.tangent, normal_s, material.optics.z);
    let l = frame.sun_dir.xyz;
    let ao = select(vec3<f32>(1.0), in.color, material.flags.y != 0u);
    let sun = sun_visibility(in.world, 0.0) * frame.sun_color.rgb;
    let color = albedo * ao * frame.ambient.rgb
              + albedo / PI * max(dot(n, l), 0.0) * sun;
    return ShadedOut(vec4<f32>(color, 1.0), ID_BARK);
}
