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
// VB_WIND_PARAMS = WindParams wind, Texture2D<float4> branches, Texture2D<float4> noise_tex.
#ifndef VEGBAKE_HLSL
#define VEGBAKE_HLSL

#include "wind.hlsl"
#include "lighting.hlsl"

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

#endif
