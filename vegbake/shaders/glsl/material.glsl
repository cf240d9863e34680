// Material of the primitive being drawn (set 1); the GLSL twin of wgsl/material.wgsl.

layout(std140, set = 1, binding = 0) uniform Material {
    vec4 base_color;         // baseColorFactor
    vec4 translucency;       // rgb diffuseTransmissionColorFactor, w = alpha cutoff
    vec4 hl2_scale;          // HL2 coefficient c_i = texel * scale + bias
    vec4 hl2_bias;
    vec4 optics;             // x Beckmann m, y eta, z normal scale, w specular weight
    uvec4 flags;             // x leaf, y has AO, z has HL2, w alpha test
} material;

layout(set = 1, binding = 1) uniform texture2D albedo_tex;
layout(set = 1, binding = 2) uniform texture2D normal_tex;
layout(set = 1, binding = 3) uniform texture2D hl2_tex;
layout(set = 1, binding = 4) uniform texture2D translucency_tex;
layout(set = 1, binding = 5) uniform texture2D back_albedo_tex;
layout(set = 1, binding = 6) uniform texture2D back_normal_tex;
layout(set = 1, binding = 7) uniform texture2D back_hl2_tex;
layout(set = 1, binding = 8) uniform texture2D back_translucency_tex;

#define MATERIAL_SAMPLE(tex, uv) texture(sampler2D(tex, material_sampler), uv)
