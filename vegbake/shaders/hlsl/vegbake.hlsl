// vegbake wind and leaf translucency for HLSL engines: the one include for Unreal custom nodes
// (copy it as vegbake.ush) and for vegbake_unity.hlsl (Unity Shader Graph).  docs/engines.md
// has the set-up; the maths is generated from vegbake/shaders/source/*.vsl and held to the numpy
// oracle by tests/test_hlsl.py (compiled HLSL run on a GPU, every vertex of a real tree).
//
// Functions (the tree's glTF frame: metres, +Y up; convert your engine's frame around them):
//   WindParams vegbake_wind_params(dir_strength, amplitude, clock, bend, leaf, rates, counts,
//                                  level_length)                        all float4
//   float3   vegbake_wind_bark(VB_WIND_PARAMS, position, weights, rows, curve_x, curve_y, curve_z)
//   WindLeaf vegbake_wind_leaf(VB_WIND_PARAMS, position, normal, tangent, weights, rows, pivot,
//                              curve_x, curve_y, curve_z)          .position .normal .tangent
//   float3   vegbake_leaf_translucency(hl2, l_ts, color, sun)
//   float3   vegbake_leaf_bounce(albedo, tau, b_near, b_far, sun, sky)   light between leaves
//            (_VEGBAKE_BOUNCE: b_near = .r on the front side, .g on the back; b_far the other)
//   float    vegbake_lod_fade(fade, pixel)      1 where this LOD level draws the pixel, else 0
// VB_WIND_PARAMS = WindParams wind, Texture2D<float4> branches, Texture2D<float4> noise_tex.
#ifndef VEGBAKE_HLSL
#define VEGBAKE_HLSL

#include "wind.hlsl"
#include "lighting.hlsl"
#include "lod_fade.hlsl"

// The WindParams of one frame from float4 material parameters (material and Shader Graph
// inputs are floats).  The host computes the clocks in double precision each frame
// (docs/wind.md, "Time that runs for hours"):
//   dir_strength = (wind direction xyz, strength)   amplitude = A_k (m)   bend = b_k
//   clock = fract(t_w speed_k)                      leaf = (push, leafTurn, gust, flutter)
//   rates = (fract(t_w flutterSpeed), fract(t_w gustSpeed / gustScale), gustScale, t_w)
//   counts = (levels, noise size S, branch-texture width, 0)   level_length = L_k (m)
// with t_w = t mod period and every value from VEGBAKE_wind.parameters.  The previous frame's
// clock is taken as this frame's (engines make their own motion vectors).
WindParams vegbake_wind_params(float4 dir_strength, float4 amplitude, float4 clock, float4 bend,
                               float4 leaf, float4 rates, float4 counts, float4 level_length) {
    return vb_make_WindParams(dir_strength, amplitude, clock, bend, leaf, rates,
                              (uint4)(counts + 0.5), level_length, clock, rates);
}

// The dithered LOD cross-fade (docs/lod.md "Transitions", lod_fade.vsl; the same pixels as
// vegbake's viewer and three.js module): over the band of tree heights about a switch height
// (h_k (1 +- 0.15), MSFT_screencoverage times the viewport height) both levels are drawn and
// each clips the pixels the other draws.  fade = (share handed over: (top - h) / (top - bottom),
// 1 on the coarser level and 0 on the finer, 1 while fading else 0, unused); pixel: the
// fragment's window position (SV_Position.xy, Unreal's SvPosition.xy).  Returns 1 where this
// level draws the pixel and 0 where it does not: an opacity mask (Unreal: OpacityMask, clip
// value 0.5; Unity: Alpha with Alpha Clip Threshold 0.5).
float vegbake_lod_fade(float4 fade, float2 pixel) {
    return lod_fade_keep(fade, pixel) ? 1.0 : 0.0;
}

#endif
