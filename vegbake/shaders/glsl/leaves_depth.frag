#version 450
// Alpha test and LOD cross-fade only: the leaves' fragment stage in the shadow-map and early-Z
// passes (as fs_leaves_depth in wgsl/leaves.frag.wgsl).

#include "frame.glsl"
#include "material.glsl"
#include "lighting.glsl"
#include "shading.glsl"
#include "lod_fade.glsl"

layout(location = 3) in vec2 v_uv;

void main() {
    if (leaf_cut(MATERIAL_SAMPLE(albedo_tex, v_uv).a * material.base_color.a)
        || !lod_fade_keep(material.fade, gl_FragCoord.xy)) {    // LOD cross-fade (lod_fade.vsl)
        discard;
    }
}
