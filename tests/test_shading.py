"""The lighting terms: the numpy oracle (vegbake/viewer/shading.py) against its physics, and
the WGSL and GLSL shaders against the oracle (a compute pass calls the shaders' own functions
from lighting.wgsl / lighting.glsl)."""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.viewer import shading

from gpu_util import dispatch, requires_glslang, requires_gpu

M, ETA = 0.35, 1.45                       # the leaves' GGX width m and index (docs/translucency.md)
COUNTS = np.array([2.0, 1.0, 0.0, 3.0, 1.0, 0.0, 2.0, 1.0])   # leaves per light-depth slice


def _hemisphere(rng, n):
    u1, u2 = rng.random(n), rng.random(n)
    st = np.sqrt(1 - u1 ** 2)
    return np.stack([st * np.cos(2 * np.pi * u2), st * np.sin(2 * np.pi * u2), u1], axis=-1)


# ------------------------------------------------------------------ oracle physics
@pytest.mark.parametrize("theta", [0.0, 45.0, 75.0, 85.0, 89.0])
def test_specular_directional_albedo_is_below_fresnel_at_normal_and_below_one(theta, rng):
    """Energy: the integral of f (N.L) over the hemisphere stays below 1 at every view (the
    unnormalised 1982 form gives 4x this and diverges at grazing views)."""
    light = _hemisphere(rng, 400_000)
    t = np.radians(theta)
    v = np.array([np.sin(t), 0.0, np.cos(t)])
    n = np.array([0.0, 0.0, 1.0])
    albedo = 2 * np.pi * shading.cook_torrance(n, v, light, M, ETA).mean()
    assert 0.0 < albedo < 0.5
    if theta == 0.0:
        # rough lobe at normal view: a little below the normal-incidence Fresnel reflectance
        assert albedo < shading.fresnel(1.0, ETA) * 1.05


def test_specular_is_reciprocal_and_zero_below_the_horizon(rng):
    n = np.array([0.0, 0.0, 1.0])
    a, b = _hemisphere(rng, 1000), _hemisphere(rng, 1000)
    fa = shading.cook_torrance(n, a, b, M, ETA) / b[:, 2]
    fb = shading.cook_torrance(n, b, a, M, ETA) / a[:, 2]
    assert np.allclose(fa, fb, rtol=1e-9)
    below = b * np.array([1, 1, -1])
    assert np.all(shading.cook_torrance(n, a, below, M, ETA) == 0)


def test_ggx_is_normalised():
    # integral of D(h) (N.H) over the hemisphere = 1
    ct = (np.arange(200_000) + 0.5) / 200_000
    integral = 2 * np.pi * np.sum(shading.ggx_d(ct, M) * ct) / len(ct)
    assert integral == pytest.approx(1.0, rel=2e-3)


def test_hl2_flat_leaf_transmits_tot_times_cosine():
    """A flat leaf's coefficients are T (n . b_i): t(l) = T |l_z| for light from behind."""
    t_tot = 0.05
    coeffs = t_tot * shading.HL2_BASIS[:, 2]
    for lz in (-1.0, -0.5, -0.2):
        l_ts = np.array([np.sqrt(1 - lz * lz), 0.0, lz])
        assert shading.hl2_transmission(coeffs, l_ts) == pytest.approx(t_tot * -lz, rel=1e-9)


def test_leaf_layers_never_count_the_leaf_itself():
    # a leaf alone in its slice, nothing in front: 0 layers wherever it sits in the slice
    counts = np.zeros(8)
    counts[3] = 1.0
    for s in (3.0, 3.3, 3.999):
        assert shading.leaf_layers(counts, s, 1.0) == 0.0
    # the bark or ground right behind it (own = 0) sees that leaf
    assert shading.leaf_layers(counts, 4.2, 0.0) == 1.0
    # behind every slice: all leaves; in front of every slice: none
    assert shading.leaf_layers(COUNTS, 9.0, 0.0) == COUNTS.sum()
    assert shading.leaf_layers(COUNTS, -1.0, 1.0) == 0.0
    # a leaf with other leaves in its own slice (the crown's sunlit surface has them behind
    # it): none of them count; bark at the same depth counts them by the fraction in front;
    # the slices wholly in front count whole for both
    counts = np.zeros(8)
    counts[2], counts[3] = 2.0, 5.0
    assert shading.leaf_layers(counts, 3.6, 1.0) == 2.0
    assert shading.leaf_layers(counts, 3.6, 0.0) == pytest.approx(2.0 + 0.6 * 5.0)
    # two layers in front dim the sun by tint^2, never to black
    vis = shading.layer_visibility(2.0, (0.095, 0.17, 0.0014))
    assert np.allclose(vis, [0.095 ** 2, 0.17 ** 2, 0.0014 ** 2])


# ------------------------------------------------------------------ shaders vs oracle
WGSL_HARNESS = """
#include "frame.wgsl"
#include "lighting.wgsl"

struct Case {
    n: vec4<f32>, v: vec4<f32>, l: vec4<f32>,
    p: vec4<f32>,          // m, eta, light depth in slices, own
    c: vec4<f32>,          // HL2 coefficients
};
@group(1) @binding(0) var<storage, read> cases: array<Case>;
@group(1) @binding(1) var<storage, read_write> results: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&cases)) {
        return;
    }
    let k = cases[i];
    let ls = vec4<f32>(0.5, 0.5, frame.layers.x + k.p.z / frame.layers.y, 1.0);
    let bounce = vegbake_leaf_bounce(abs(k.n.xyz), 0.5 * abs(k.l.xyz), 10.0 * abs(k.c.x),
                                     10.0 * abs(k.c.y), vec3<f32>(58.0, 55.0, 50.0),
                                     vec3<f32>(20.0, 22.0, 30.0));
    results[i] = vec4<f32>(cook_torrance(k.n.xyz, k.v.xyz, k.l.xyz, k.p.x, k.p.y),
                           hl2_transmission(k.c.xyz, k.l.xyz), leaf_layers(ls, k.p.w), bounce.y);
}
"""

GLSL_HARNESS = """#version 450
#include "frame.glsl"
#include "lighting.glsl"

layout(local_size_x = 64) in;
struct Case { vec4 n; vec4 v; vec4 l; vec4 p; vec4 c; };
layout(std430, set = 1, binding = 0) buffer Cases { Case cases[]; };
layout(std430, set = 1, binding = 1) buffer Results { vec4 results[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(cases.length())) {
        return;
    }
    Case k = cases[i];
    vec4 ls = vec4(0.5, 0.5, frame.layers.x + k.p.z / frame.layers.y, 1.0);
    vec3 bounce = vegbake_leaf_bounce(abs(k.n.xyz), 0.5 * abs(k.l.xyz), 10.0 * abs(k.c.x),
                                      10.0 * abs(k.c.y), vec3(58.0, 55.0, 50.0),
                                      vec3(20.0, 22.0, 30.0));
    results[i] = vec4(cook_torrance(k.n.xyz, k.v.xyz, k.l.xyz, k.p.x, k.p.y),
                      hl2_transmission(k.c.xyz, k.l.xyz), leaf_layers(ls, k.p.w), bounce.y);
}
"""


def _cases(rng, n=3000):
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    # views and lights mostly above the surface, many near grazing
    def around(k):
        d = rng.normal(size=(n, 3)) + nrm * rng.uniform(-0.3, 2.0, (n, 1)) * k
        return d / np.linalg.norm(d, axis=1, keepdims=True)
    v, l = around(1.0), around(1.0)
    m = rng.uniform(0.15, 0.6, n)
    eta = rng.uniform(1.3, 1.6, n)
    s = rng.uniform(-1.0, 9.0, n)
    s[:200] = np.floor(s[:200]) + 0.5
    own = (rng.random(n) < 0.5).astype(np.float64)
    coeffs = rng.uniform(-0.005, 0.08, (n, 3))
    return nrm, v, l, m, eta, s, own, coeffs


def _run_shader(language, cases, front=(0.0, 0.0), growth=1.0, texel_range=False):
    import wgpu

    from vegbake import shaders
    from vegbake.viewer.gpu import compile_glsl, get_device, read_buffer

    dev = get_device()
    nrm, v, l, m, eta, s, own, coeffs = cases
    n = len(nrm)
    rec = np.zeros((n, 5, 4), np.float32)
    rec[:, 0, :3], rec[:, 1, :3], rec[:, 2, :3] = nrm, v, l
    rec[:, 3] = np.stack([m, eta, s, own], axis=1)
    rec[:, 4, :3] = coeffs
    if language == "wgsl":
        code = shaders.expand(WGSL_HARNESS, "wgsl")
        module = dev.create_shader_module(code=code)
    else:
        module = dev.create_shader_module(code=compile_glsl(shaders.expand(GLSL_HARNESS, "glsl"),
                                                            "comp"))
    SS, BT = wgpu.ShaderStage.COMPUTE, wgpu.BufferBindingType
    tex = {"sample_type": "float", "view_dimension": "2d"}
    g0 = dev.create_bind_group_layout(entries=[
        {"binding": 0, "visibility": SS, "buffer": {"type": BT.uniform}},
        {"binding": 3, "visibility": SS, "sampler": {"type": "filtering"}},
        {"binding": 4, "visibility": SS, "texture": tex},
        {"binding": 5, "visibility": SS, "texture": tex},
        {"binding": 6, "visibility": SS, "texture": tex}])
    ro = BT.storage if language == "glsl" else BT.read_only_storage
    g1 = dev.create_bind_group_layout(entries=[
        {"binding": 0, "visibility": SS, "buffer": {"type": ro}},
        {"binding": 1, "visibility": SS, "buffer": {"type": BT.storage}}])
    pipe = dev.create_compute_pipeline(
        layout=dev.create_pipeline_layout(bind_group_layouts=[g0, g1]),
        compute={"module": module, "entry_point": "main"})
    frame = np.zeros(64, np.float32)
    frame[52:56] = [0.2, 10.0, 8.0, growth]  # layers: z0, slices per unit, count, growth
    frame.view(np.uint32)[51] = 8 if texel_range else 0      # flags.w bit 3: the texel's range
    frame[56:59] = [0.095, 0.17, 0.0014]
    fbuf = dev.create_buffer_with_data(data=frame.tobytes(), usage=wgpu.BufferUsage.UNIFORM)
    views = []
    # slices 0-3, 4-7, the first and (negated) last leaf
    for part in (COUNTS[:4], COUNTS[4:], np.array([front[0], front[1], 0.0, 0.0])):
        t = dev.create_texture(size=(1, 1, 1), format="rgba16float",
                               usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST)
        dev.queue.write_texture({"texture": t}, part.astype(np.float16).tobytes(),
                                {"bytes_per_row": 8, "rows_per_image": 1}, (1, 1, 1))
        views.append(t.create_view())
    sampler = dev.create_sampler(mag_filter="linear", min_filter="linear")
    inp = dev.create_buffer_with_data(data=rec.tobytes(), usage=wgpu.BufferUsage.STORAGE)
    out = dev.create_buffer(size=n * 16, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC)
    b0 = dev.create_bind_group(layout=g0, entries=[
        {"binding": 0, "resource": {"buffer": fbuf}}, {"binding": 3, "resource": sampler},
        {"binding": 4, "resource": views[0]}, {"binding": 5, "resource": views[1]},
        {"binding": 6, "resource": views[2]}])
    b1 = dev.create_bind_group(layout=g1, entries=[
        {"binding": 0, "resource": {"buffer": inp}}, {"binding": 1, "resource": {"buffer": out}}])
    dispatch(dev, pipe, [b0, b1], n)
    return np.frombuffer(read_buffer(dev, out, n * 16), np.float32).reshape(n, 4)


LANGUAGES = ["wgsl", pytest.param("glsl", marks=requires_glslang())]


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_shader_lighting_equals_oracle(language, rng):
    cases = _cases(rng)
    nrm, v, l, m, eta, s, own, coeffs = cases
    got = _run_shader(language, cases)
    spec = shading.cook_torrance(nrm, v, l, m, eta)
    assert (spec > 0).sum() > 500
    assert np.allclose(got[:, 0], spec, rtol=2e-3, atol=1e-5), \
        f"{language}: specular off by {np.abs(got[:, 0] - spec).max():.3g}"
    t = shading.hl2_transmission(coeffs, l)
    assert np.allclose(got[:, 1], t, rtol=1e-4, atol=1e-7)
    layers = shading.leaf_layers(np.broadcast_to(COUNTS, (len(s), 8)), s, own)
    assert np.allclose(got[:, 2], layers, atol=1e-4)
    # light between leaves (vegbake_leaf_bounce; the series' floor reached on some cases)
    bn, bf = 10 * np.abs(coeffs[:, 0]), 10 * np.abs(coeffs[:, 1])
    albedo, tau = np.abs(nrm), 0.5 * np.abs(l)
    want = shading.leaf_bounce(albedo, tau, bn, bf, (58.0, 55.0, 50.0), (20.0, 22.0, 30.0))[:, 1]
    assert (1 - (albedo[:, 1] + tau[:, 1]) * 0.5 * (bn + bf) < 0.05).sum() >= 5
    assert np.allclose(got[:, 3], want, rtol=1e-4, atol=1e-5), np.abs(got[:, 3] - want).max()


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
@pytest.mark.parametrize("first,last,growth", [(0.25, 0.5, 2.0), (0.25, 0.27, 1.0), (0.1, 0.9, 1.0)])
def test_shader_leaf_layers_per_texel_equal_oracle(language, rng, first, last, growth):
    """The leaf-layer slices of a texel from its first to its last leaf (deep opacity maps,
    docs/translucency.md §17): lighting.vsl ``layer_coordinate`` through ``leaf_layers`` in
    WGSL and GLSL against ``shading.layer_coordinate``; (0.25, 0.27) is under the 1/16 floor."""
    cases = _cases(rng)
    s, own = cases[5], cases[6]
    f16 = [float(np.float16(v)) for v in (first, -last)]
    got = _run_shader(language, cases, front=(first, -last), growth=growth, texel_range=True)
    coord = shading.layer_coordinate(s / 8.0, f16[0], -f16[1], growth=growth)
    layers = shading.leaf_layers(np.broadcast_to(COUNTS, (len(s), 8)), coord, own)
    assert (coord > 0).sum() > 1000 and (coord < 8).sum() > 1000
    assert np.allclose(got[:, 2], layers, atol=1e-4), np.abs(got[:, 2] - layers).max()
