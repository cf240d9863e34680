// Leaf fragment stage (paper §3.3, §3.5).
//
// fs_leaves        full shading: albedo and normal maps, diffuse, normalised Cook-Torrance
//                  specular on the side facing the light, HL2 translucency on the side away
//                  from it (times the translucency colour and the sun that reaches the lit
//                  side), per-vertex AO ambient, alpha test; id 3 into the id target.
// fs_leaves_depth  alpha test only (early-Z pass).
// fs_leaf_layers   the leaf-layer map (translucent shadow): one count into this fragment's
//                  light-depth slice, additively blended.

#include "frame.wgsl"
#include "material.wgsl"
#include "lighting.wgsl"

fn leaf_alpha(uv: vec2<f32>) -> f32 {
    return textureSample(albedo_tex, material_sampler, uv).a * material.base_color.a;
}

@fragment
fn fs_leaves_depth(in: TreeVarying) {
    let alpha = leaf_alpha(in.uv);
    if (material.flags.w != 0u && alpha < material.translucency.w) {
        discard;
    }
}

struct LayerOut {
    @location(0) a: vec4<f32>,      // slices 0-3
    @location(1) b: vec4<f32>,      // slices 4-7
};

@fragment
fn fs_leaf_layers(in: TreeVarying) -> LayerOut {
    let alpha = leaf_alpha(in.uv);
    if (material.flags.w != 0u && alpha < material.translucency.w) {
        discard;
    }
    let s = clamp(floor((in.clip.z - frame.layers.x) * frame.layers.y), 0.0, f32(LAYER_SLICES - 1));
    let k = vec4<f32>(s);
    var o: LayerOut;
    o.a = select(vec4<f32>(0.0), vec4<f32>(1.0), k == vec4<f32>(0.0, 1.0, 2.0, 3.0));
    o.b = select(vec4<f32>(0.0), vec4<f32>(1.0), k == vec4<f32>(4.0, 5.0, 6.0, 7.0));
    return o;
}

// E(n) / pi in the sky's colour (kcd/m^2): the sky's irradiance on a surface facing unit n, a
// linear fit frame.ambient.w + frame.haze.yzw . n (klx, vegbake/viewer/sky.py sky_irradiance_fit).
fn sky_light(n: vec3<f32>) -> vec3<f32> {
    let e = max(frame.ambient.w + dot(frame.haze.yzw, n), 0.0);
    let chroma = frame.ambient.rgb / max(dot(frame.ambient.rgb, vec3<f32>(0.2126, 0.7152, 0.0722)), 1e-6);
    return chroma * e / PI;
}

@fragment
fn fs_leaves(in: TreeVarying, @builtin(front_facing) front: bool) -> ShadedOut {
    // Each side has its own texture set (VEGBAKE_leaf.back): sample both, pick by facing.
    let albedo_s = textureSample(albedo_tex, material_sampler, in.uv);
    let normal_f = textureSample(normal_tex, material_sampler, in.uv).rgb;
    let hl2_f = textureSample(hl2_tex, material_sampler, in.uv).rgb;
    let trans_f = textureSample(translucency_tex, material_sampler, in.uv).rgb;
    let back_s = textureSample(back_albedo_tex, material_sampler, in.uv).rgb;
    let normal_b = textureSample(back_normal_tex, material_sampler, in.uv).rgb;
    let hl2_b = textureSample(back_hl2_tex, material_sampler, in.uv).rgb;
    let trans_b = textureSample(back_translucency_tex, material_sampler, in.uv).rgb;
    let normal_s = select(normal_b, normal_f, front);
    let hl2_s = select(hl2_b, hl2_f, front);
    let trans_s = select(trans_b, trans_f, front);
    if (material.flags.w != 0u && albedo_s.a * material.base_color.a < material.translucency.w) {
        discard;
    }
    // The side being looked at: flip the frame on the back face.
    let side = select(-1.0, 1.0, front);
    let n_geo = normalize(in.normal) * side;
    let tangent = vec4<f32>(in.tangent.xyz, in.tangent.w * side);
    let n = perturb_normal(n_geo, tangent, normal_s, material.optics.z);
    let v = normalize(frame.camera_pos.xyz - in.world);
    let l = frame.sun_dir.xyz;
    let albedo = select(back_s, albedo_s.rgb, front) * material.base_color.rgb;
    // The sun reaching this leaf's lit side: other leaves and bark, never the leaf itself.
    let sun = sun_visibility(in.world, 1.0) * frame.sun_color.rgb;
    let ao = select(vec3<f32>(1.0), select(in.color_back, in.color, front), material.flags.y != 0u);

    // Skylight on the viewed side: the sky's irradiance facing n (sky_light), or with the
    // sky-transmission flag off the mean sky radiance as before.
    var color = albedo * ao * frame.ambient.rgb;
    if ((frame.flags.w & 1u) != 0u) {
        color = albedo * ao * sky_light(n);
    }
    let nl_geo = dot(n_geo, l);
    if (nl_geo > 0.0) {
        // The light is on the side we see: diffuse + Cook-Torrance.
        let nl = max(dot(n, l), 0.0);
        color = color + albedo / PI * nl * sun;
        if (frame.flags.z != 0u) {
            let spec = cook_torrance(n, v, l, material.optics.x, material.optics.y);
            color = color + material.optics.w * spec * sun;
        }
    } else if (frame.flags.x != 0u && material.flags.z != 0u) {
        // The light arrives from behind: translucency from the HL2 map in tangent space.
        let t_raw = tangent.xyz - n_geo * dot(n_geo, tangent.xyz);
        let tt = normalize(t_raw + vec3<f32>(1e-7, 0.0, 0.0));
        let bb = cross(n_geo, tt) * select(1.0, -1.0, tangent.w < 0.0);
        let l_ts = vec3<f32>(dot(l, tt), dot(l, bb), dot(l, n_geo));
        let coeffs = hl2_s * material.hl2_scale.rgb + material.hl2_bias.rgb;
        let t = hl2_transmission(coeffs, l_ts);
        let tcol = trans_s * material.translucency.rgb;
        color = color + t * tcol * sun / PI;
    }
    if (frame.flags.x != 0u && material.flags.z != 0u && (frame.flags.w & 2u) != 0u) {
        // Skylight through the leaf: the sky's irradiance on the far side, at the far side's
        // AO, through the diffuse transmittance t((0, 0, -1)) (T_tot for a flat leaf): T E / pi.

        let ao_far = select(vec3<f32>(1.0), select(in.color, in.color_back, front),
                            material.flags.y != 0u);
        let coeffs_d = hl2_s * material.hl2_scale.rgb + material.hl2_bias.rgb;
        let t_d = hl2_transmission(coeffs_d, vec3<f32>(0.0, 0.0, -1.0));
        color = color + t_d * trans_s * material.translucency.rgb * ao_far * sky_light(-n_geo);
    }
    return ShadedOut(vec4<f32>(color, 1.0), ID_LEAVES);
}
