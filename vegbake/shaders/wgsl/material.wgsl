// Material of the primitive being drawn (bind group 1).

struct Material {
    base_color: vec4<f32>,          // baseColorFactor
    translucency: vec4<f32>,        // rgb diffuseTransmissionColorFactor, w = alpha cutoff
    hl2_scale: vec4<f32>,           // HL2 coefficient c_i = texel * scale + bias
    hl2_bias: vec4<f32>,
    optics: vec4<f32>,              // x Beckmann roughness m, y refractive index eta,
                                    // z normal-map scale, w specular weight
    flags: vec4<u32>,               // x leaf, y has AO, z has HL2 map, w alpha test
};

@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var albedo_tex: texture_2d<f32>;        // baseColorTexture (sRGB)
@group(1) @binding(2) var normal_tex: texture_2d<f32>;        // normalTexture (tangent space)
@group(1) @binding(3) var hl2_tex: texture_2d<f32>;           // VEGBAKE_leaf HL2 coefficients
@group(1) @binding(4) var translucency_tex: texture_2d<f32>;  // diffuseTransmissionColorTexture
@group(1) @binding(5) var back_albedo_tex: texture_2d<f32>;   // VEGBAKE_leaf back.baseColorTexture
@group(1) @binding(6) var back_normal_tex: texture_2d<f32>;   // VEGBAKE_leaf back.normalTexture
@group(1) @binding(7) var back_hl2_tex: texture_2d<f32>;      // VEGBAKE_leaf back.hl2Texture
@group(1) @binding(8) var back_translucency_tex: texture_2d<f32>;  // back.translucencyTexture
