// Bark fragment stage: the texture samples into shade_bark (shading.vsl: albedo and normal
// maps, Lambert diffuse with the sun that reaches it, AO ambient); id 2 into the id target.

#include "frame.wgsl"
#include "material.wgsl"
#include "lighting.wgsl"
#include "shading.wgsl"
#include "lod_fade.wgsl"

@fragment
fn fs_bark(in: TreeVarying) -> ShadedOut {
    let albedo_s = textureSample(albedo_tex, material_sampler, in.uv).rgb;
    let normal_s = textureSample(normal_tex, material_sampler, in.uv).rgb;
    if (!lod_fade_keep(material.fade, in.clip.xy)) {
        discard;
    }
    let color = shade_bark(in.world, in.normal, in.tangent, albedo_s, normal_s, in.color.rgb);
    return ShadedOut(vec4<f32>(color, 1.0), ID_BARK);
}
