// Dithered LOD cross-fade (docs/lod.md "Transitions"; Unity's LOD cross-fade, Unreal's
// dithered LOD transition).  Over a band of screen heights about a switch height both levels
// are drawn; fade.x is the share of pixels the finer level has handed over (0 .. 1), and a
// pixel is kept by the finer level (fade.y = 0) where its 4 x 4 Bayer threshold is >= fade.x
// and by the coarser one (fade.y = 1) where it is < fade.x, so every pixel shows exactly one
// of the two and no switch pops within one frame.  fade.z = 0: no fade (everything kept).

fn lod_bayer(p: vec2<f32>) -> f32 {
    let i = vec2<u32>(p) % vec2<u32>(4u);
    var m = array<f32, 16>(0.0, 8.0, 2.0, 10.0, 12.0, 4.0, 14.0, 6.0,
                           3.0, 11.0, 1.0, 9.0, 15.0, 7.0, 13.0, 5.0);
    return (m[i.y * 4u + i.x] + 0.5) / 16.0;
}

fn lod_fade_keep(fade: vec4<f32>, p: vec2<f32>) -> bool {
    if (fade.z < 0.5) {
        return true;
    }
    let t = lod_bayer(p);
    let incoming = fade.y > 0.5;
    let below = t < fade.x;
    return below == incoming;
}
