// The background: the Preetham sky (sky_model.wgsl) with the sun's disc, drawn at the far
// plane.  Below the horizon (past the ground disc) it shows the horizon's haze.

#include "sky_model.wgsl"
#include "ids.wgsl"

struct SkyVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyVarying {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - vec2<f32>(1.0);
    var o: SkyVarying;
    o.clip = vec4<f32>(xy, 1.0, 1.0);        // at the far plane: drawn behind everything
    o.ndc = xy;
    return o;
}

@fragment
fn fs_sky(in: SkyVarying) -> ShadedOut {
    let far = sky.inv_view_proj * vec4<f32>(in.ndc, 1.0, 1.0);
    let near = sky.inv_view_proj * vec4<f32>(in.ndc, 0.0, 1.0);
    let dir = normalize(far.xyz / far.w - near.xyz / near.w);
    var rgb = sky_radiance(dir);
    // the sun's disc, limb-darkened (Neckel & Labs 1994, linear law, u = 0.6)
    let c = dot(dir, sky.sun_dir.xyz);
    if (c > sky.sun_disc.w && dir.y > -0.01) {
        let r2 = clamp((1.0 - c) / (1.0 - sky.sun_disc.w), 0.0, 1.0);
        let mu = sqrt(1.0 - r2);
        rgb = rgb + sky.sun_disc.rgb * (1.0 - 0.6 * (1.0 - mu));
    }
    return ShadedOut(vec4<f32>(rgb, 0.0), ID_SKY);    // alpha 0: not the tree
}
