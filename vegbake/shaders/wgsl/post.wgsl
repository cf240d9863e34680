// Post-processing on the HDR (rgba16float) frame: downsample, log-average luminance (one
// deterministic workgroup), bright pass + separable 9-tap bloom, Reinhard tone mapping
// (Reinhard et al. 2002 global operator, PHYSICS §6).

struct Post {
    texel: vec4<f32>,      // xy = 1 / source size, zw = blur direction
    params: vec4<f32>,     // x key a (< 0: automatic, see auto_key), y bloom strength,
                           // z bloom threshold, w srgb encode
    shafts: vec4<f32>,     // light shafts (shafts.wgsl): xy the sun's uv, z weight (0: off),
                           // w 1 when the sun is in front of the camera
};

struct Stats {
    log_average: f32,      // Lbar = exp(mean(log(delta + Lw)))
    max_luminance: f32,
    count: f32,
    pad: f32,
};

@group(0) @binding(0) var<uniform> post: Post;
@group(0) @binding(1) var src_tex: texture_2d<f32>;
@group(0) @binding(2) var src_sampler: sampler;
@group(0) @binding(3) var<storage, read> stats: Stats;
@group(0) @binding(4) var bloom_tex: texture_2d<f32>;
@group(0) @binding(5) var id_tex: texture_2d<u32>;       // the main pass's ids (shafts mask)
@group(0) @binding(6) var shafts_tex: texture_2d<f32>;   // the light shafts (shafts.wgsl)

// Reinhard's scale a / Lbar.  The frame is in kcd/m^2 (vegbake/viewer/exposure.py); with no
// key given, a = 1.03 - 2 / (2 + log10(Lbar_cd + 1)) (Krawczyk et al. 2005, eq. 11).
fn exposure_scale() -> f32 {
    let lbar = max(stats.log_average, 1e-6);
    var a = post.params.x;
    if (a < 0.0) {
        a = 1.03 - 2.0 / (2.0 + log(lbar * 1000.0 + 1.0) / log(10.0));
    }
    return a / lbar;
}

fn luminance(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
}

struct PostVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> PostVarying {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - vec2<f32>(1.0);
    var o: PostVarying;
    o.clip = vec4<f32>(xy, 0.0, 1.0);
    o.uv = xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5);
    return o;
}

// 2x2 box downsample (one bilinear tap at the corner shared by four source texels).
@fragment
fn fs_downsample(in: PostVarying) -> @location(0) vec4<f32> {
    return vec4<f32>(textureSampleLevel(src_tex, src_sampler, in.uv, 0.0).rgb, 1.0);
}

// Bright pass: what the tone mapper would push above white, scaled by the frame's key.
@fragment
fn fs_bright(in: PostVarying) -> @location(0) vec4<f32> {
    let c = textureSampleLevel(src_tex, src_sampler, in.uv, 0.0).rgb;
    let scale = exposure_scale();
    let l = luminance(c) * scale;
    let k = max(l - post.params.z, 0.0) / max(l, 1e-6);
    return vec4<f32>(c * k, 1.0);
}

const BLOOM_WEIGHTS = array<f32, 5>(0.2270270270, 0.1945945946, 0.1216216216, 0.0540540541, 0.0162162162);

@fragment
fn fs_blur(in: PostVarying) -> @location(0) vec4<f32> {
    let step = post.texel.xy * post.texel.zw;
    var c = textureSampleLevel(src_tex, src_sampler, in.uv, 0.0).rgb * BLOOM_WEIGHTS[0];
    for (var i = 1; i < 5; i = i + 1) {
        let o = step * f32(i);
        c = c + textureSampleLevel(src_tex, src_sampler, in.uv + o, 0.0).rgb * BLOOM_WEIGHTS[i];
        c = c + textureSampleLevel(src_tex, src_sampler, in.uv - o, 0.0).rgb * BLOOM_WEIGHTS[i];
    }
    return vec4<f32>(c, 1.0);
}

fn linear_to_srgb(c: vec3<f32>) -> vec3<f32> {
    return select(1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055), c * 12.92,
                  c <= vec3<f32>(0.0031308));
}

@fragment
fn fs_tonemap(in: PostVarying) -> @location(0) vec4<f32> {
    let dims = vec2<i32>(textureDimensions(src_tex));
    let px = clamp(vec2<i32>(in.clip.xy), vec2<i32>(0), dims - vec2<i32>(1));
    var hdr = textureLoad(src_tex, px, 0).rgb
            + post.params.y * textureSampleLevel(bloom_tex, src_sampler, in.uv, 0.0).rgb;
    if (post.shafts.z > 0.0) {
        hdr = hdr + post.shafts.z * textureSampleLevel(shafts_tex, src_sampler, in.uv, 0.0).rgb;
    }
    let scale = exposure_scale();
    let lw = luminance(hdr);
    let l = lw * scale;
    let l_white = max(stats.max_luminance * scale, 1e-3);
    let ld = l * (1.0 + l / (l_white * l_white)) / (1.0 + l);
    var rgb = clamp(hdr * (ld / max(lw, 1e-9)), vec3<f32>(0.0), vec3<f32>(1.0));
    if (post.params.w != 0.0) {
        rgb = linear_to_srgb(rgb);
    }
    return vec4<f32>(rgb, 1.0);
}
