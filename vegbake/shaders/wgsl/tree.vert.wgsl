// Vertex stage of bark and leaves, for every pass (shadow, early-Z, main).
//
// vs_animated    reads the animation pass's output (position, normal, tangent interleaved,
//                48-byte stride) -- the wind was evaluated once this frame.
// vs_bark_wind   the wind in the vertex shader (for engines without the compute pass):
// vs_leaves_wind reads the glTF attributes and evaluates wind.wgsl per vertex, per pass.
// Locations: 0 position, 1 normal, 2 tangent, 3 uv, 4 COLOR_0 (AO, rgb), 5 _VEGBAKE_AO_BACK
// (w of 4 and 5: the front and back side's _VEGBAKE_BOUNCE, 0 where the file has none),
// 6 _VEGBAKE_WIND_WEIGHTS, 7 _VEGBAKE_WIND_ROWS, 8 _VEGBAKE_LEAF_PIVOT (leaves),
// 9-11 _VEGBAKE_WIND_CURVE_X, _Y, _Z (zeros where the file has none).

#include "frame.wgsl"
#include "wind.wgsl"

fn tree_finish(p: vec3<f32>, n: vec3<f32>, t: vec4<f32>, uv: vec2<f32>, c: vec4<f32>,
               cb: vec4<f32>) -> TreeVarying {
    var o: TreeVarying;
    o.clip = frame.view_proj * vec4<f32>(p, 1.0);
    o.world = p;
    o.normal = n;
    o.tangent = t;
    o.uv = uv;
    o.color = c;
    o.color_back = cb;
    return o;
}

@vertex
fn vs_animated(@location(0) position: vec4<f32>, @location(1) normal: vec4<f32>,
               @location(2) tangent: vec4<f32>, @location(3) uv: vec2<f32>,
               @location(4) color: vec4<f32>, @location(5) color_back: vec4<f32>) -> TreeVarying {
    return tree_finish(position.xyz, normal.xyz, tangent, uv, color, color_back);
}

@vertex
fn vs_bark_wind(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>,
                @location(2) tangent: vec4<f32>, @location(3) uv: vec2<f32>,
                @location(4) color: vec4<f32>, @location(5) color_back: vec4<f32>,
                @location(6) weights: vec4<f32>, @location(7) rows: vec4<f32>,
                @location(9) curve_x: vec4<f32>, @location(10) curve_y: vec4<f32>,
                @location(11) curve_z: vec4<f32>) -> TreeVarying {
    let p = vegbake_wind_bark(position, weights, rows, curve_x, curve_y, curve_z);
    return tree_finish(p, normal, tangent, uv, color, color_back);
}

@vertex
fn vs_leaves_wind(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>,
                  @location(2) tangent: vec4<f32>, @location(3) uv: vec2<f32>,
                  @location(4) color: vec4<f32>, @location(5) color_back: vec4<f32>,
                  @location(6) weights: vec4<f32>, @location(7) rows: vec4<f32>,
                  @location(8) pivot: vec4<f32>, @location(9) curve_x: vec4<f32>,
                  @location(10) curve_y: vec4<f32>, @location(11) curve_z: vec4<f32>) -> TreeVarying {
    let l = vegbake_wind_leaf(position, normal, tangent.xyz, weights, rows, pivot, curve_x,
                              curve_y, curve_z);
    return tree_finish(l.position, l.normal, vec4<f32>(l.tangent, tangent.w), uv, color, color_back);
}
