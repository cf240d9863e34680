// Per-pass uniforms and the shadow map (bind group 0), shared by every tree and ground shader.

#include "ids.wgsl"

struct Frame {
    view_proj: mat4x4<f32>,        // this pass's camera (the light's in the shadow pass)
    light_view_proj: mat4x4<f32>,  // the shadow map's projection, fitted to the tree's bounds
    camera_pos: vec4<f32>,         // xyz world position of the eye
    sun_dir: vec4<f32>,            // xyz unit vector towards the sun, w = 1 / shadow-map size
    sun_color: vec4<f32>,          // rgb sun irradiance (Preetham), w = shadow depth bias
    ambient: vec4<f32>,            // rgb ambient sky radiance (mean of the Preetham sky),
                                   // w sky irradiance fit e0 (klx, sky.sky_irradiance_fit)
    flags: vec4<u32>,              // x translucency on, y shadows on, z specular on,
                                   // w sky light on leaves: bit 0 irradiance facing n, bit 1
                                   // also through the leaf
    layers: vec4<f32>,             // leaf-layer map: x light depth of slice 0, y slices per unit
                                   // of light depth, z slice count (8), w 1 in the layer pass
    leaf_tint: vec4<f32>,          // rgb transmittance of one leaf layer (AO's), w unused
    haze: vec4<f32>,               // x extinction of the aerial haze per metre, yzw the sky
                                   // irradiance fit e: E(n) = ambient.w + dot(haze.yzw, n) klx
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;
@group(0) @binding(3) var material_sampler: sampler;
// Leaf layers between the sun and a point (translucent shadow): leaves counted per light-depth
// slice, slices 0-3 in layers_a.rgba, 4-7 in layers_b.rgba (additive, linear filtering).
@group(0) @binding(4) var layers_a: texture_2d<f32>;
@group(0) @binding(5) var layers_b: texture_2d<f32>;

struct TreeVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) color: vec3<f32>,       // per-vertex ambient occlusion (RGB), front side
    @location(5) color_back: vec3<f32>,  // leaves: AO of the back side (_VEGBAKE_AO_BACK)
};

