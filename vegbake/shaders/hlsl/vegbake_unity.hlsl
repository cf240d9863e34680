// vegbake wind and leaf translucency as Unity Shader Graph custom functions (Custom Function
// node, Type File, this file as Source, precision Single; the Name without _float).
// docs/engines.md lists the node inputs; everything here calls vegbake.hlsl, which
// tests/test_hlsl.py holds to the numpy oracle (through these very functions).
//   VegbakeWindBark   -> Out (animated position)
//   VegbakeWindLeaf   -> OutPosition, OutNormal, OutTangent
//   VegbakeLeafTranslucency -> Out (transmitted radiance)
//   VegbakeLeafBounce       -> Out (light scattered between leaves, _VEGBAKE_BOUNCE)
//   VegbakeLodFade          -> Out (1 where this LOD level draws the pixel, 0 where it clips:
//                              Alpha, with Alpha Clip Threshold 0.5; PixelPosition is the
//                              Screen Position node in Pixel mode)
// Positions, normals and pivots are in the tree's glTF frame (metres, +Y up, right-handed):
// Unity's glTF importers mirror one axis; mirror it back around these calls.
#ifndef VEGBAKE_UNITY_HLSL
#define VEGBAKE_UNITY_HLSL

#include "vegbake.hlsl"

void VegbakeWindBark_float(float3 Position, float4 Weights, float4 Rows, float4 CurveX,
                           float4 CurveY, float4 CurveZ, float4 DirStrength, float4 Amplitude,
                           float4 Clock, float4 Bend, float4 Leaf, float4 Rates, float4 Counts,
                           float4 LevelLength, UnityTexture2D Branches, UnityTexture2D Noise,
                           out float3 Out) {
    WindParams wind = vegbake_wind_params(DirStrength, Amplitude, Clock, Bend, Leaf, Rates,
                                          Counts, LevelLength);
    Out = vegbake_wind_bark(wind, Branches.tex, Noise.tex, Position, Weights, Rows, CurveX,
                            CurveY, CurveZ);
}

void VegbakeWindLeaf_float(float3 Position, float3 Normal, float3 Tangent, float4 Weights,
                           float4 Rows, float4 Pivot, float4 CurveX, float4 CurveY,
                           float4 CurveZ, float4 DirStrength, float4 Amplitude, float4 Clock,
                           float4 Bend, float4 Leaf, float4 Rates, float4 Counts,
                           float4 LevelLength, UnityTexture2D Branches, UnityTexture2D Noise,
                           out float3 OutPosition, out float3 OutNormal, out float3 OutTangent) {
    WindParams wind = vegbake_wind_params(DirStrength, Amplitude, Clock, Bend, Leaf, Rates,
                                          Counts, LevelLength);
    WindLeaf l = vegbake_wind_leaf(wind, Branches.tex, Noise.tex, Position, Normal, Tangent,
                                   Weights, Rows, Pivot, CurveX, CurveY, CurveZ);
    OutPosition = l.position;
    OutNormal = l.normal;
    OutTangent = l.tangent;
}

void VegbakeLeafTranslucency_float(float3 HL2, float3 LightTS, float3 Color, float3 Sun,
                                   out float3 Out) {
    Out = vegbake_leaf_translucency(HL2, LightTS, Color, Sun);
}

void VegbakeLeafBounce_float(float3 Albedo, float3 Tau, float BounceNear, float BounceFar,
                             float3 Sun, float3 Sky, out float3 Out) {
    Out = vegbake_leaf_bounce(Albedo, Tau, BounceNear, BounceFar, Sun, Sky);
}

void VegbakeLodFade_float(float4 Fade, float2 PixelPosition, out float Out) {
    Out = vegbake_lod_fade(Fade, PixelPosition);
}

#endif
