// Log-average and maximum luminance of a frame (Reinhard's Lbar), one workgroup, a fixed
// summation order: the same frame always gives the same bits.

const DELTA = 1e-4;
const N = 256u;

struct Stats {
    log_average: f32,
    max_luminance: f32,
    count: f32,
    pad: f32,
};

@group(0) @binding(0) var frame_tex: texture_2d<f32>;
@group(0) @binding(1) var<storage, read_write> stats: Stats;

var<workgroup> sums: array<f32, 256>;
var<workgroup> maxes: array<f32, 256>;

@compute @workgroup_size(256)
fn cs_luminance(@builtin(local_invocation_index) li: u32) {
    let dims = textureDimensions(frame_tex);
    let total = dims.x * dims.y;
    var s = 0.0;
    var m = 0.0;
    for (var i = li; i < total; i = i + N) {
        let c = textureLoad(frame_tex, vec2<u32>(i % dims.x, i / dims.x), 0).rgb;
        // max(0): a few negative pixels (seen on backlit leaves in the rest pose) made
        // log(DELTA + l) NaN and with it the whole frame's exposure
        let l = max(dot(c, vec3<f32>(0.2126, 0.7152, 0.0722)), 0.0);
        s = s + log(DELTA + l);
        m = max(m, l);
    }
    sums[li] = s;
    maxes[li] = m;
    workgroupBarrier();
    for (var stride = N / 2u; stride > 0u; stride = stride / 2u) {
        if (li < stride) {
            sums[li] = sums[li] + sums[li + stride];
            maxes[li] = max(maxes[li], maxes[li + stride]);
        }
        workgroupBarrier();
    }
    if (li == 0u) {
        stats.log_average = exp(sums[0] / f32(total));
        stats.max_luminance = maxes[0];
        stats.count = f32(total);
        stats.pad = 0.0;
    }
}
