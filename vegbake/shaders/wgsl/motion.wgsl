// Motion-vector debug view (`vegbake view --show motion`): each surface's screen-space motion
// between the previous frame and this one, from the animation pass's records (position at
// offset 0, the previous frame's position at offset 48 of the 64-byte AnimatedVertex).
//
// Target 0 (display): grey 0.5 = still; red/green = +x/+y motion, `gain` per pixel of motion (default 0.2).
// Target 1 (rg32float): the motion in pixels (x right, y down), 0 where nothing is drawn.

struct Motion {
    view_proj: mat4x4<f32>,     // the camera (the same for both frames: wind motion only)
    size_gain: vec4<f32>,       // xy = target size in pixels, z = display gain per pixel
};

@group(0) @binding(0) var<uniform> motion: Motion;

struct MotionVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) now: vec4<f32>,
    @location(1) before: vec4<f32>,
};

@vertex
fn vs_motion(@location(0) position: vec4<f32>, @location(1) previous: vec4<f32>) -> MotionVarying {
    var o: MotionVarying;
    o.clip = motion.view_proj * vec4<f32>(position.xyz, 1.0);
    o.now = o.clip;
    o.before = motion.view_proj * vec4<f32>(previous.xyz, 1.0);
    return o;
}

struct MotionOut {
    @location(0) color: vec4<f32>,
    @location(1) pixels: vec2<f32>,
};

@fragment
fn fs_motion(v: MotionVarying) -> MotionOut {
    let ndc = v.now.xy / v.now.w - v.before.xy / v.before.w;
    let px = vec2<f32>(ndc.x, -ndc.y) * 0.5 * motion.size_gain.xy;
    var o: MotionOut;
    let c = clamp(vec2<f32>(0.5) + vec2<f32>(px.x, -px.y) * motion.size_gain.z, vec2<f32>(0.0),
                  vec2<f32>(1.0));
    o.color = vec4<f32>(c, 0.5, 1.0);
    o.pixels = px;
    return o;
}
