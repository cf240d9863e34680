// Octahedral impostor (docs/lod.md "Impostor", vegbake/lod/impostor.py bakes it): one quad of
// side 2 radius facing the camera about the tree's centre.  The three views of the
// hemi-octahedral grid nearest the direction to the camera (lod/octahedral.py nearest3) are
// blended with barycentric weights; each is looked up where the eye ray meets that view's
// surface (one parallax step on the view's depth).  The radiance goes into the HDR frame like
// the mesh levels', relit by the ratio of a wrapped Lambert term under the current sun and the
// sun the views were lit by.  Coverage is an alpha test against interleaved gradient noise
// (Jimenez 2014) or, where the frame is box filtered by gain_info.z pixels per side (the
// criteria's supersampling, as MSAA's samples are resolved), alpha to coverage over each such
// block: it keeps the round(sum of its pixels' coverage) pixels of highest coverage, so each
// output pixel shows its mean coverage without the noise's spread; and the LOD cross-fade
// (lod_fade.wgsl) drops the complementary pixels of a 4 x 4 Bayer pattern.  Kept apart from
// the wind and lighting code: the sway comes in as the animated rows of the fallback cards
// (the compute pass moved them).

#include "ids.wgsl"
#include "lod_fade.wgsl"

struct Impostor {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,            // xyz the camera
    center: vec4<f32>,         // xyz the quad's centre, w its half side (m)
    sun: vec4<f32>,            // xyz towards the sun now
    bake_sun: vec4<f32>,       // xyz towards the sun of the views, w radiance scale
    grid: vec4<f32>,           // x views per side, y texels per view, z relight on, w parallax steps
    fade: vec4<f32>,           // lod_fade.wgsl
    gain: array<vec4<f32>, 12>, // per mip level gain_info.x + i (i < gain_info.y): the
                                // colour's (rgb) and the coverage's factor
    gain_info: vec4<f32>,       // x first mip level, y count, z the resolve block (pixels
                                // per side; under 2: the noise test)
};

@group(0) @binding(0) var<uniform> imp: Impostor;
@group(0) @binding(1) var color_tex: texture_2d<f32>;    // linear radiance / scale, coverage
@group(0) @binding(2) var nd_tex: texture_2d<f32>;       // 0.5 n + 0.5, 0.5 depth + 0.5
@group(0) @binding(3) var atlas_sampler: sampler;

struct VsIn {
    @location(0) animated: vec4<f32>,   // the fallback card's row vertex, moved by the wind
    @location(1) rest: vec4<f32>,       // the same vertex at rest
    @location(2) corner: vec4<f32>,     // x -1/1 across, y -1 (bottom) .. 1 (top)
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,                          // on the quad at rest
    @location(1) quad: vec2<f32>,                           // 0..1 across the quad
    @location(2) @interpolate(flat) cell: vec4<f32>,        // views 0 and 1 (column, row)
    @location(3) @interpolate(flat) cell2: vec4<f32>,       // view 2, -, -
    @location(4) @interpolate(flat) weights: vec4<f32>,
};

fn oct_encode(d: vec3<f32>) -> vec2<f32> {
    let y = max(d.y, 0.0);
    let s = max(abs(d.x) + y + abs(d.z), 1e-12);
    let p = vec2<f32>(d.x, d.z) / s;
    return vec2<f32>(p.x + p.y, p.x - p.y);
}

fn oct_decode(q: vec2<f32>) -> vec3<f32> {
    let px = (q.x + q.y) * 0.5;
    let pz = (q.x - q.y) * 0.5;
    return normalize(vec3<f32>(px, max(1.0 - abs(px) - abs(pz), 0.0), pz));
}

// right and up of the view looking along -d (viewer/camera.py look_at)
fn view_right(d: vec3<f32>) -> vec3<f32> {
    var up = vec3<f32>(0.0, 1.0, 0.0);
    if (abs(d.y) > 0.999) {
        up = vec3<f32>(0.0, 0.0, 1.0);
    }
    return normalize(cross(-d, up));
}

@vertex
fn vs_impostor(v: VsIn) -> VsOut {
    let c = imp.center.xyz;
    let r = imp.center.w;
    let to_eye = normalize(imp.eye.xyz - c);
    let right = view_right(to_eye);
    let up = cross(right, -to_eye);
    let rest = c + (right * v.corner.x + up * v.corner.y) * r;
    let moved = rest + (v.animated.xyz - v.rest.xyz);
    var out: VsOut;
    out.clip = imp.view_proj * vec4<f32>(moved, 1.0);
    out.world = rest;
    out.quad = vec2<f32>(0.5 + 0.5 * v.corner.x, 0.5 - 0.5 * v.corner.y);
    // the three views nearest the direction to the camera, cut along the cell's diagonal
    let n = imp.grid.x;
    let g = (oct_encode(to_eye) * 0.5 + 0.5) * (n - 1.0);
    let cell = clamp(floor(g), vec2<f32>(0.0), vec2<f32>(n - 2.0));
    let f = g - cell;
    if (f.x + f.y < 1.0) {
        out.cell = vec4<f32>(cell, cell + vec2<f32>(1.0, 0.0));
        out.cell2 = vec4<f32>(cell + vec2<f32>(0.0, 1.0), 0.0, 0.0);
        out.weights = vec4<f32>(1.0 - f.x - f.y, f.x, f.y, 0.0);
    } else {
        out.cell = vec4<f32>(cell + vec2<f32>(1.0, 1.0), cell + vec2<f32>(1.0, 0.0));
        out.cell2 = vec4<f32>(cell + vec2<f32>(0.0, 1.0), 0.0, 0.0);
        out.weights = vec4<f32>(f.x + f.y - 1.0, 1.0 - f.y, 1.0 - f.x, 0.0);
    }
    return out;
}

struct ViewSample {
    color: vec4<f32>,    // rgb radiance / scale, a coverage
    normal: vec3<f32>,
};

// tile coordinates (0..1, rows down) of the point x of the ray in view d
fn tile_uv(x: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    let s = view_right(d);
    let u = cross(s, -d);
    let p = (x - imp.center.xyz) / imp.center.w;
    return vec2<f32>(0.5 + 0.5 * dot(s, p), 0.5 - 0.5 * dot(u, p));
}

fn atlas_uv(cell: vec2<f32>, t: vec2<f32>) -> vec2<f32> {
    let texel = 0.5 / imp.grid.y;
    return (cell + clamp(t, vec2<f32>(texel), vec2<f32>(1.0 - texel))) / imp.grid.x;
}

fn view_sample(cell: vec2<f32>, eye: vec3<f32>, dir: vec3<f32>, lod: f32) -> ViewSample {
    let n = imp.grid.x;
    let d = oct_decode(cell / (n - 1.0) * 2.0 - 1.0);
    let c = imp.center.xyz;
    let r = imp.center.w;
    let dd = min(dot(d, dir), -1e-3);
    // the ray meets the view's plane through the centre, then its surface: grid.w steps,
    // each to the ray's point at the depth where the last one ended
    let x0 = eye + dir * (dot(d, c - eye) / dd);
    let t0 = tile_uv(x0, d);
    var t1 = t0;
    for (var k = 0; k < 4; k++) {
        if (f32(k) + 0.5 > imp.grid.w) {
            break;
        }
        let depth = (textureSampleLevel(nd_tex, atlas_sampler, atlas_uv(cell, t1), lod).a * 2.0 - 1.0) * r;
        let x1 = eye + dir * ((depth + dot(d, c - eye)) / dd);
        t1 = tile_uv(x1, d);
    }
    let uv = atlas_uv(cell, t1);
    var s: ViewSample;
    s.color = textureSampleLevel(color_tex, atlas_sampler, uv, lod);
    s.normal = textureSampleLevel(nd_tex, atlas_sampler, uv, lod).xyz * 2.0 - 1.0;
    let inside = all(t1 >= vec2<f32>(0.0)) && all(t1 <= vec2<f32>(1.0));
    s.color.a = select(0.0, s.color.a, inside);
    return s;
}

// the blended coverage alone (no gain) of the ray from the eye through x on the quad
fn blend_alpha(cells: vec4<f32>, cell2: vec2<f32>, weights: vec3<f32>, eye: vec3<f32>,
               x: vec3<f32>, lod: f32) -> f32 {
    let dir = normalize(x - eye);
    let a = view_sample(cells.xy, eye, dir, lod).color.a;
    let b = view_sample(cells.zw, eye, dir, lod).color.a;
    let c = view_sample(cell2, eye, dir, lod).color.a;
    return dot(weights, vec3<f32>(a, b, c));
}

// alpha to coverage over the resolve block of pixel p (block side n pixels): whether p is
// among the round(sum) pixels of the block whose coverage min(gain alpha, 1) is highest (ties
// in the order 7 j mod n^2 of the pixel index j, which spreads them and is not the
// cross-fade's Bayer order).  Each pixel's coverage is looked up where the quad is at that
// pixel (the quad's point here moved by its screen derivatives).
fn block_keep(in: VsOut, dx: vec3<f32>, dy: vec3<f32>, n: i32, gain: f32, lod: f32) -> bool {
    let p = floor(in.clip.xy);
    let o = floor(p / f32(n)) * f32(n);
    let m = n * n;
    var cov: array<f32, 16>;
    var total = 0.0;
    for (var j = 0; j < m; j++) {
        let q = o + vec2<f32>(f32(j % n), f32(j / n)) - p;
        let x = in.world + dx * q.x + dy * q.y;
        let a = min(blend_alpha(in.cell, in.cell2.xy, in.weights.xyz, imp.eye.xyz, x, lod)
                    * gain, 1.0);
        // quantised so that every pixel of the block ranks the same values the same way
        cov[j] = floor(a * 4096.0 + 0.5) / 4096.0;
        total += a;
    }
    let own = i32(p.x - o.x) + n * i32(p.y - o.y);
    let key = (7 * own) % m;
    var rank = 0;
    for (var j = 0; j < m; j++) {
        let kj = (7 * j) % m;
        if (cov[j] > cov[own] || (cov[j] == cov[own] && kj < key)) {
            rank += 1;
        }
    }
    return f32(rank) < floor(total + 0.5);
}

// interleaved gradient noise in [0, 1) (Jimenez, "Next generation post processing in Call
// of Duty: Advanced Warfare", SIGGRAPH 2014)
fn ign(p: vec2<f32>) -> f32 {
    return fract(52.9829189 * fract(dot(floor(p), vec2<f32>(0.06711056, 0.00583715))));
}

// LOD 0's colour and coverage at this footprint over the atlas's (lod/impostor_tiles.py
// level_gains), linear between mip levels
fn level_gain(lod: f32) -> vec4<f32> {
    let count = max(imp.gain_info.y, 1.0);
    let x = clamp(lod - imp.gain_info.x, 0.0, count - 1.0);
    let i = u32(floor(x));
    let j = min(i + 1u, u32(count) - 1u);
    return mix(imp.gain[i], imp.gain[j], x - floor(x));
}

fn wrap_light(n: vec3<f32>, l: vec3<f32>) -> f32 {
    return max(0.5 + 0.5 * dot(n, l), 0.05);
}

@fragment
fn fs_impostor(in: VsOut) -> ShadedOut {
    let q = max(length(dpdx(in.quad)), length(dpdy(in.quad)));
    let lod_raw = log2(max(q * imp.grid.y, 1e-6));
    let lod = max(lod_raw, 0.0);
    let eye = imp.eye.xyz;
    let dir = normalize(in.world - eye);
    let a = view_sample(in.cell.xy, eye, dir, lod);
    let b = view_sample(in.cell.zw, eye, dir, lod);
    let c = view_sample(in.cell2.xy, eye, dir, lod);
    let w = in.weights.xyz * vec3<f32>(a.color.a, b.color.a, c.color.a);
    let alpha = w.x + w.y + w.z;
    let gain = level_gain(lod_raw);
    let dx = dpdx(in.world);
    let dy = dpdy(in.world);
    let block = min(i32(imp.gain_info.z), 4);
    var keep = min(alpha * gain.w, 1.0) > ign(in.clip.xy);
    if (block >= 2) {
        keep = block_keep(in, dx, dy, block, gain.w, lod) && alpha > 0.0;   // (its colour)
    }
    if (!keep || !lod_fade_keep(imp.fade, in.clip.xy)) {
        discard;
    }
    let rgb = (a.color.rgb * w.x + b.color.rgb * w.y + c.color.rgb * w.z) / alpha;
    var radiance = rgb * gain.rgb * imp.bake_sun.w;
    if (imp.grid.z > 0.5) {
        let n = normalize(a.normal * w.x + b.normal * w.y + c.normal * w.z + vec3<f32>(0.0, 1e-4, 0.0));
        radiance *= clamp(wrap_light(n, imp.sun.xyz) / wrap_light(n, imp.bake_sun.xyz), 0.0, 4.0);
    }
    var out: ShadedOut;
    out.color = vec4<f32>(radiance, 1.0);
    out.id = ID_LEAVES;
    return out;
}
