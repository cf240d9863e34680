// Per-pass uniforms and the shadow map (set 0); the GLSL twin of wgsl/frame.wgsl.

layout(std140, set = 0, binding = 0) uniform Frame {
    mat4 view_proj;          // this pass's camera (the light's in the shadow pass)
    mat4 light_view_proj;    // the shadow map's projection, fitted to the tree's bounds
    vec4 camera_pos;         // xyz eye
    vec4 sun_dir;            // xyz towards the sun, w = 1 / shadow-map size
    vec4 sun_color;          // rgb sun irradiance (Preetham), w = shadow depth bias
    vec4 ambient;            // rgb mean sky radiance, w sky irradiance fit e0 (klx)
    uvec4 flags;             // x translucency, y shadows, z specular, w sky light on leaves (bit 0 facing n, bit 1 through)
    vec4 layers;             // leaf-layer map: x light depth of slice 0, y slices per unit, z 8
    vec4 leaf_tint;          // rgb transmittance of one leaf layer (AO's)
    vec4 haze;               // x aerial-haze extinction per metre (viewer ground only),
                             // yzw sky irradiance fit e (klx): E(n) = ambient.w + haze.yzw . n
} frame;

layout(set = 0, binding = 1) uniform texture2D shadow_map;
layout(set = 0, binding = 2) uniform samplerShadow shadow_sampler;
layout(set = 0, binding = 3) uniform sampler material_sampler;
// leaf counts per light-depth slice: slices 0-3 in layers_a, 4-7 in layers_b
layout(set = 0, binding = 4) uniform texture2D layers_a;
layout(set = 0, binding = 5) uniform texture2D layers_b;

// values of the main pass's id target (r8uint)
const uint ID_SKY = 0u;
const uint ID_GROUND = 1u;
const uint ID_BARK = 2u;
const uint ID_LEAVES = 3u;
