// Main-pass outputs: HDR colour and the id target (r8uint), which tells tests and tools which
// pixels show what: 0 sky, 1 ground, 2 bark, 3 leaves.
const ID_SKY = 0u;
const ID_GROUND = 1u;
const ID_BARK = 2u;
const ID_LEAVES = 3u;

struct ShadedOut {
    @location(0) color: vec4<f32>,
    @location(1) id: u32,
};
