// A flat ground disc that receives the tree's shadow (viewer only; not part of the asset).

#include "frame.wgsl"
#include "lighting.wgsl"

struct GroundVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_ground(@location(0) position: vec3<f32>) -> GroundVarying {
    var o: GroundVarying;
    o.clip = frame.view_proj * vec4<f32>(position, 1.0);
    o.world = position;
    return o;
}

@fragment
fn fs_ground(in: GroundVarying) -> @location(0) vec4<f32> {
    let n = vec3<f32>(0.0, 1.0, 0.0);
    let albedo = vec3<f32>(0.16, 0.14, 0.09);
    let shadow = shadow_factor(in.world, n);
    let l = frame.sun_dir.xyz;
    let color = albedo * frame.ambient.rgb + albedo / PI * max(dot(n, l), 0.0) * shadow * frame.sun_color.rgb;
    // alpha marks the tree's shadow (0 where fully lit): tests use it as "where the tree is"
    return vec4<f32>(color, 1.0 - shadow);
}
