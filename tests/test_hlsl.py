"""HLSL: the wind and the leaf translucency that Unreal and Unity users include, compiled by a
real HLSL compiler (glslangValidator's HLSL front end, -D) to SPIR-V and run through wgpu (a
compute pass), held to the numpy oracles: every vertex of a real tree, several times and
strengths, within 1e-4 of its height (docs/engines.md)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from vegbake import shaders
from vegbake.wind import animate
from vegbake.wind.params import WindParams

from gpu_util import build_example, dispatch, glslang, requires_glslang, requires_gpu

TOLERANCE = 1e-4      # of the tree's height
BRANCH_WIDTH = 64     # texels per row of the harness's branch texture (a real file: <= 1024)

# The kernel calls the Unity Shader Graph functions (vegbake_unity.hlsl), which call the plain
# ones of vegbake.hlsl (the Unreal include): both are what the engines compile.
WIND_KERNEL = """
struct UnityTexture2D { Texture2D<float4> tex; };   // Unity's Core RP type, reduced to .tex
#include "vegbake_unity.hlsl"

[[vk::binding(0, 0)]] cbuffer WindBlock {
    float4 u_dir_strength; float4 u_amplitude; float4 u_clock; float4 u_bend; float4 u_leaf;
    float4 u_rates; uint4 u_counts; float4 u_level_length; float4 u_clock_prev; float4 u_rates_prev;
};
[[vk::binding(1, 0)]] Texture2D<float4> u_branches;
[[vk::binding(2, 0)]] Texture2D<float4> u_noise;
[[vk::binding(3, 0)]] StructuredBuffer<float4> u_rest;     // 9 per vertex (RestVertex)
[[vk::binding(4, 0)]] RWStructuredBuffer<float4> u_out;    // 4 per vertex

[numthreads(64, 1, 1)]
void main(uint3 id : SV_DispatchThreadID) {
    uint count, stride;
    u_out.GetDimensions(count, stride);
    uint i = id.x;
    if (i * 4u >= count) {
        return;
    }
    float4 r[9];
    for (uint j = 0u; j < 9u; j++) {
        r[j] = u_rest[i * 9u + j];
    }
    UnityTexture2D b;
    b.tex = u_branches;
    UnityTexture2D nz;
    nz.tex = u_noise;
    float4 counts = float4(u_counts);
    float3 bark;
    VegbakeWindBark_float(r[0].xyz, r[3], r[4], r[6], r[7], r[8], u_dir_strength, u_amplitude,
                          u_clock, u_bend, u_leaf, u_rates, counts, u_level_length, b, nz, bark);
    float3 p, n, t;
    VegbakeWindLeaf_float(r[0].xyz, r[1].xyz, r[2].xyz, r[3], r[4], r[5], r[6], r[7], r[8],
                          u_dir_strength, u_amplitude, u_clock, u_bend, u_leaf, u_rates, counts,
                          u_level_length, b, nz, p, n, t);
    u_out[i * 4u] = float4(bark, 1.0);
    u_out[i * 4u + 1u] = float4(p, 1.0);
    u_out[i * 4u + 2u] = float4(n, 0.0);
    u_out[i * 4u + 3u] = float4(t, 0.0);
}
"""

def unity_kernel(cases: str, body: str) -> str:
    """An HLSL compute kernel over vegbake_unity.hlsl for :func:`run_hlsl_kernel`: binding 0
    holds the float4 records (``cases`` says what they are), binding 1 takes one float4 per
    record; ``body`` (4-space indented HLSL) runs for record ``i``."""
    return ("struct UnityTexture2D { Texture2D<float4> tex; };\n"
            '#include "vegbake_unity.hlsl"\n\n'
            f"[[vk::binding(0, 0)]] StructuredBuffer<float4> u_cases;    // {cases}\n"
            "[[vk::binding(1, 0)]] RWStructuredBuffer<float4> u_out;\n\n"
            "[numthreads(64, 1, 1)]\n"
            "void main(uint3 id : SV_DispatchThreadID) {\n"
            "    uint count, stride;\n"
            "    u_out.GetDimensions(count, stride);\n"
            "    uint i = id.x;\n"
            "    if (i >= count) {\n"
            "        return;\n"
            "    }\n" + body.strip("\n") + "\n}\n")


LIGHT_KERNEL = unity_kernel("n, v, l, (m, eta, 0, 0), hl2", """
    float4 n = u_cases[i * 5u], v = u_cases[i * 5u + 1u], l = u_cases[i * 5u + 2u];
    float4 p = u_cases[i * 5u + 3u], c = u_cases[i * 5u + 4u];
    float3 tr;
    VegbakeLeafTranslucency_float(c.xyz, l.xyz, float3(0.5, 1.0, 0.25), float3(2.0, 3.0, 4.0), tr);
    u_out[i] = float4(cook_torrance(n.xyz, v.xyz, l.xyz, p.x, p.y), hl2_transmission(c.xyz, l.xyz),
                      tr.x, tr.z);
""")


def compile_hlsl(source: str, tmp_path) -> bytes:
    """HLSL compute shader -> SPIR-V with glslangValidator's HLSL front end."""
    src = tmp_path / "kernel.hlsl"
    src.write_text(source)
    out = tmp_path / "kernel.spv"
    proc = subprocess.run([glslang(), "-D", "-V", "-S", "comp", "-e", "main",
                           "--target-env", "vulkan1.1", str(src), "-o", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out.read_bytes()


def run_hlsl_kernel(kernel: str, rec: np.ndarray, tmp_path) -> np.ndarray:
    """Run an HLSL compute kernel (VSL-expanded, compiled by :func:`compile_hlsl`) that reads
    binding 0 (``rec``, (n, ...) float32 records) and writes one float4 per record to
    binding 1, one invocation per record.

    Returns
    -------
    (n, 4) float32
    """
    import wgpu

    from vegbake.viewer.gpu import get_device, read_buffer

    n = len(rec)
    dev = get_device()
    module = dev.create_shader_module(code=compile_hlsl(shaders.expand(kernel, "hlsl"), tmp_path))
    SS, BT = wgpu.ShaderStage.COMPUTE, wgpu.BufferBindingType
    layout = dev.create_bind_group_layout(entries=[
        {"binding": 0, "visibility": SS, "buffer": {"type": BT.read_only_storage}},
        {"binding": 1, "visibility": SS, "buffer": {"type": BT.storage}}])
    pipe = dev.create_compute_pipeline(
        layout=dev.create_pipeline_layout(bind_group_layouts=[layout]),
        compute={"module": module, "entry_point": "main"})
    inb = dev.create_buffer_with_data(data=np.ascontiguousarray(rec, np.float32).tobytes(),
                                      usage=wgpu.BufferUsage.STORAGE)
    out = dev.create_buffer(size=n * 16, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC)
    group = dev.create_bind_group(layout=layout, entries=[
        {"binding": 0, "resource": {"buffer": inb}}, {"binding": 1, "resource": {"buffer": out}}])
    dispatch(dev, pipe, [group], n)
    return np.frombuffer(read_buffer(dev, out, n * 16), np.float32).reshape(n, 4)


def _texture(dev, rgba: np.ndarray):
    import wgpu

    h, w = rgba.shape[:2]
    tex = dev.create_texture(size=(w, h, 1), format=wgpu.TextureFormat.rgba32float,
                             usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST)
    dev.queue.write_texture({"texture": tex}, np.ascontiguousarray(rgba, np.float32).tobytes(),
                            {"bytes_per_row": w * 16, "rows_per_image": h}, (w, h, 1))
    return tex.create_view()


class HlslWind:
    """The compiled wind kernel with one tree's branch table and noise bound."""

    def __init__(self, tmp_path, table, noise):
        import wgpu

        from vegbake.viewer.gpu import get_device

        self.dev = dev = get_device()
        module = dev.create_shader_module(code=compile_hlsl(
            shaders.expand(WIND_KERNEL, "hlsl"), tmp_path))
        table = np.asarray(table, np.float32).reshape(-1, 4)
        rows = -(-len(table) // BRANCH_WIDTH)
        tex = np.zeros((rows * BRANCH_WIDTH, 4), np.float32)
        tex[:len(table)] = table        # the branchTableLayout idea: texel i at (i % w, i / w)
        s = noise.shape[0]
        rgba = np.zeros((s, s, 4), np.float32)
        rgba[..., :3] = noise
        self.noise_size = s
        self.views = (_texture(dev, tex.reshape(rows, BRANCH_WIDTH, 4)), _texture(dev, rgba))
        SS, BT = wgpu.ShaderStage.COMPUTE, wgpu.BufferBindingType
        tex_entry = {"sample_type": "unfilterable-float", "view_dimension": "2d"}
        self.layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": SS, "buffer": {"type": BT.uniform}},
            {"binding": 1, "visibility": SS, "texture": tex_entry},
            {"binding": 2, "visibility": SS, "texture": tex_entry},
            {"binding": 3, "visibility": SS, "buffer": {"type": BT.read_only_storage}},
            {"binding": 4, "visibility": SS, "buffer": {"type": BT.storage}}])
        self.pipe = dev.create_compute_pipeline(
            layout=dev.create_pipeline_layout(bind_group_layouts=[self.layout]),
            compute={"module": module, "entry_point": "main"})

    def run(self, params: dict, t: float, levels: int, rest: bytes) -> np.ndarray:
        """(n, 4, 4): bark position, leaf position, leaf normal, leaf tangent."""
        import wgpu

        from vegbake.viewer.gpu import pack_wind_uniform, read_buffer

        dev = self.dev
        u = bytearray(pack_wind_uniform(params, time=t, levels=levels,
                                        noise_size=self.noise_size))
        u[104:108] = np.uint32(BRANCH_WIDTH).tobytes()       # counts.z: the texture's width
        n = len(rest) // 144
        ubuf = dev.create_buffer_with_data(data=bytes(u), usage=wgpu.BufferUsage.UNIFORM)
        rbuf = dev.create_buffer_with_data(data=rest, usage=wgpu.BufferUsage.STORAGE)
        obuf = dev.create_buffer(size=n * 64, usage=wgpu.BufferUsage.STORAGE
                                 | wgpu.BufferUsage.COPY_SRC)
        group = dev.create_bind_group(layout=self.layout, entries=[
            {"binding": 0, "resource": {"buffer": ubuf}},
            {"binding": 1, "resource": self.views[0]}, {"binding": 2, "resource": self.views[1]},
            {"binding": 3, "resource": {"buffer": rbuf}},
            {"binding": 4, "resource": {"buffer": obuf}}])
        dispatch(dev, self.pipe, [group], n)
        return np.frombuffer(read_buffer(dev, obuf, n * 64), np.float32).reshape(n, 4, 4)


def _compare(kernel, inp, params: WindParams, times, levels=4):
    """Largest position error / height and normal error over every vertex and time."""
    from vegbake.viewer.gpu import pack_rest_vertices

    h = inp["height"]
    rest = pack_rest_vertices(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                              tangents=inp.get("tan"), pivots=inp["pivot"],
                              curve=inp["curve"].transpose(0, 2, 1))
    worst = {"bark": 0.0, "leaves": 0.0, "normal": 0.0}
    for t in times:
        got = kernel.run(params.to_extension(), t, levels, rest)
        ref_b = animate.animate_bark(inp["pos"], inp["weights"], inp["rows"], inp["packed"],
                                     inp["noise"], params, t, levels, inp["curve"])
        ref_l, ref_n = animate.animate_leaves(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                              inp["pivot"], inp["packed"], inp["noise"], params,
                                              t, levels, inp["curve"])
        assert np.abs(ref_b - inp["pos"]).max() > 1e-3 * h       # the wind moved things
        worst["bark"] = max(worst["bark"], np.abs(got[:, 0, :3] - ref_b).max() / h)
        worst["leaves"] = max(worst["leaves"], np.abs(got[:, 1, :3] - ref_l).max() / h)
        worst["normal"] = max(worst["normal"], np.abs(got[:, 2, :3] - ref_n).max())
    return worst


@pytest.fixture(scope="module")
def example_glb(tmp_path_factory):
    # its own folder: build_example reuses a small.glb found there, whatever its options
    return build_example(tmp_path_factory.mktemp("hlsl_example"), extra=("--no-ao",))


@pytest.fixture(scope="module")
def eztree_glb(tmp_path_factory):
    """A tree we did not write: ez-tree's "Bush 1" (seed 1), built by the real CLI."""
    import sys

    from corpus import generate

    d = tmp_path_factory.mktemp("eztree")
    (entry,) = generate(d, presets=["Bush 1"], seeds=[1])
    glb = d / "bush.glb"
    proc = subprocess.run([sys.executable, "-m", "vegbake", "build", str(entry.obj), "-o",
                           str(glb), "--no-ao", "-q"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return glb


@requires_glslang()
def test_every_hlsl_file_compiles_as_hlsl(tmp_path):
    """Each include on its own (the way an engine pastes it), with a trivial entry point."""
    for name in ("wind.hlsl", "lighting.hlsl", "vegbake.hlsl"):
        text = shaders.load(name, "hlsl") + "[numthreads(1, 1, 1)] void main() {}\n"
        compile_hlsl(text, tmp_path)


@requires_gpu()
@requires_glslang()
@pytest.mark.parametrize("which", ["example", "eztree"])
def test_hlsl_wind_equals_oracle_on_every_vertex_of_a_real_tree(which, request, tmp_path):
    from vegbake.viewer.gltf import load_scene

    scene = load_scene(request.getfixturevalue(f"{which}_glb"))
    w = scene.wind
    base = WindParams.from_extension(w.params)
    kernel = HlslWind(tmp_path, w.branch_table, w.noise)
    packed = w.branch_table.reshape(-1, 4, 4)[:, 0].astype(np.float64)
    assert len(w.branch_table) > BRANCH_WIDTH      # the table spans several texture rows
    report = {}
    for prim in scene.primitives:
        n = len(prim.positions)
        inp = dict(pos=prim.positions.astype(np.float64), nrm=prim.normals.astype(np.float64),
                   weights=prim.weights.astype(np.float64), rows=prim.rows.astype(np.float64),
                   packed=packed, noise=w.noise, height=scene.height,
                   pivot=(prim.pivots if prim.pivots is not None else np.concatenate(
                       [prim.positions, np.zeros((n, 1))], axis=1)).astype(np.float64),
                   curve=prim.curve.transpose(0, 2, 1).astype(np.float64))
        assert np.abs(prim.curve).max() > 1e-3 * scene.height     # curved branches
        for strength in (0.5, 1.0, 2.5):
            params = base.__class__.from_extension({**w.params, "strength": strength * base.strength})
            err = _compare(kernel, inp, params, times=[0.0, 0.75, 3.1, 17.0], levels=w.levels)
            report[(prim.name, strength)] = err
            assert err["bark"] <= TOLERANCE and err["leaves"] <= TOLERANCE, (prim.name, strength, err)
            assert err["normal"] <= 1e-4
    worst = {k: max(e[k] for (name, _), e in report.items() if name == prim_name)
             for prim_name, k in (("bark", "bark"), ("leaves", "leaves"))}
    print(f"HLSL vs oracle on {which} ({sum(len(p.positions) for p in scene.primitives)} "
          f"vertices, strengths 0.5-2.5, 4 times): max error / height {worst}, normals "
          f"{max(e['normal'] for e in report.values()):.2g}")


@requires_gpu()
@requires_glslang()
def test_hlsl_wind_equals_oracle_random_fewer_levels_negative_noise(tmp_path, rng):
    from test_shaders import _random_inputs

    inp = _random_inputs(rng, n=800, rows=30, size=16)
    inp["pos"][:, 0] -= 50.0          # gust lookups far in negative u (a true modulo)
    inp["pivot"][:, 0] -= 50.0
    kernel = HlslWind(tmp_path, inp["table"], inp["noise"])
    for levels, kw in ((4, dict(strength=1.4, direction=37.0, push=0.7, leaf_turn=0.5)),
                       (2, dict(strength=0.6, direction=-120.0, gust_speed=9.0,
                                bend=(1.0, 3.0, 4.0, 2.0)))):
        params = WindParams(gust_scale=2.5, **kw).resolved(inp["height"],
                                                           level_length=inp["level_length"])
        err = _compare(kernel, inp, params, times=[0.0, 5.5, 41.25], levels=levels)
        print(f"HLSL vs oracle, random, {levels} levels:", err)
        assert err["bark"] <= TOLERANCE and err["leaves"] <= TOLERANCE, err


@requires_gpu()
@requires_glslang()
def test_hlsl_translucency_and_specular_equal_oracle(tmp_path, rng):
    from vegbake.viewer import shading

    n = 3000
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)

    def around():
        d = rng.normal(size=(n, 3)) + nrm * rng.uniform(-0.3, 2.0, (n, 1))
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    v, l = around(), around()
    m, eta = rng.uniform(0.15, 0.6, n), rng.uniform(1.3, 1.6, n)
    coeffs = rng.uniform(-0.005, 0.08, (n, 3))
    rec = np.zeros((n, 5, 4), np.float32)
    rec[:, 0, :3], rec[:, 1, :3], rec[:, 2, :3] = nrm, v, l
    rec[:, 3, 0], rec[:, 3, 1] = m, eta
    rec[:, 4, :3] = coeffs
    got = run_hlsl_kernel(LIGHT_KERNEL, rec, tmp_path)
    spec = shading.cook_torrance(nrm, v, l, m, eta)
    assert (spec > 0).sum() > 500
    assert np.allclose(got[:, 0], spec, rtol=2e-3, atol=1e-5), np.abs(got[:, 0] - spec).max()
    t = shading.hl2_transmission(coeffs, l)
    assert (t > 0).sum() > 500
    assert np.allclose(got[:, 1], t, rtol=1e-4, atol=1e-7)
    # the Unity node: t x colour x sun / pi, per channel
    assert np.allclose(got[:, 2], t * 0.5 * 2.0 / np.pi, rtol=1e-4, atol=1e-7)
    assert np.allclose(got[:, 3], t * 0.25 * 4.0 / np.pi, rtol=1e-4, atol=1e-7)


BOUNCE_KERNEL = unity_kernel("albedo, tau, (b_near, b_far), sun, sky", """
    float4 a = u_cases[i * 5u], t = u_cases[i * 5u + 1u], b = u_cases[i * 5u + 2u];
    float3 out_rgb;
    VegbakeLeafBounce_float(a.xyz, t.xyz, b.x, b.y, u_cases[i * 5u + 3u].xyz,
                            u_cases[i * 5u + 4u].xyz, out_rgb);
    u_out[i] = float4(out_rgb, vegbake_leaf_bounce(a.xyz, t.xyz, b.y, b.x, u_cases[i * 5u + 3u].xyz,
                                                   u_cases[i * 5u + 4u].xyz).y);
""")


@requires_gpu()
@requires_glslang()
def test_hlsl_leaf_bounce_equals_oracle(tmp_path, rng):
    """The engines' light between leaves (vegbake_leaf_bounce, the Unity node
    VegbakeLeafBounce; the viewer's shade_leaf calls the same VSL function) equals the numpy
    oracle on random leaves, the far side's factor included and the series' floor reached."""
    from vegbake.viewer import shading

    n = 2000
    albedo, tau = rng.uniform(0.0, 0.7, (n, 3)), rng.uniform(0.0, 0.6, (n, 3))
    b = rng.uniform(0.0, 1.0, (n, 2))
    sun, sky = rng.uniform(0.0, 60.0, (n, 3)), rng.uniform(0.0, 25.0, (n, 3))
    rec = np.zeros((n, 5, 4), np.float32)
    rec[:, 0, :3], rec[:, 1, :3], rec[:, 2, :2], rec[:, 3, :3], rec[:, 4, :3] = albedo, tau, b, sun, sky
    got = run_hlsl_kernel(BOUNCE_KERNEL, rec, tmp_path)
    want = shading.leaf_bounce(albedo, tau, b[:, 0], b[:, 1], sun, sky)
    assert (1 - (albedo + tau) * b.mean(axis=1, keepdims=True) < 0.05).sum() >= 10
    assert np.allclose(got[:, :3], want, rtol=1e-4, atol=1e-4), np.abs(got[:, :3] - want).max()
    swapped = shading.leaf_bounce(albedo, tau, b[:, 1], b[:, 0], sun, sky)[:, 1]
    assert np.allclose(got[:, 3], swapped, rtol=1e-4, atol=1e-4)
    assert not np.allclose(swapped, want[:, 1], rtol=0.05)      # b_near and b_far differ


@requires_glslang()
def test_vegbake_shaders_lang_hlsl_writes_self_contained_files(tmp_path):
    """`vegbake shaders OUT --lang hlsl`: four includes, no #include left, each compiles as it
    is written (Unity's file with a stand-in for its UnityTexture2D type)."""
    import json

    from vegbake.cli import main

    out = tmp_path / "hlsl"
    with pytest.raises(SystemExit) as e:
        main(["shaders", str(out), "--lang", "hlsl", "-q"])
    assert e.value.code == 0
    man = json.loads((out / "shaders.json").read_text())
    assert [m["file"] for m in man] == ["wind.hlsl", "lighting.hlsl", "vegbake.hlsl",
                                        "vegbake_unity.hlsl"]
    for m in man:
        text = (out / m["file"]).read_text()
        code = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("//"))
        assert "#include" not in code and "{{" not in text
        stub = "struct UnityTexture2D { Texture2D<float4> tex; };\n" if "unity" in m["file"] else ""
        compile_hlsl(stub + text + "[numthreads(1, 1, 1)] void main() {}\n", tmp_path)
    unity = (out / "vegbake_unity.hlsl").read_text()
    for fn in ("VegbakeWindBark_float", "VegbakeWindLeaf_float", "VegbakeLeafTranslucency_float"):
        assert f"void {fn}(" in unity
    # engines define PI themselves: vegbake's HLSL never declares it
    assert not any(" PI " in ln and "const" in ln for ln in unity.splitlines())


def test_hlsl_and_js_have_one_target(tmp_path, capsys):
    from vegbake.cli import main

    for lang in ("hlsl", "js"):
        with pytest.raises(SystemExit) as e:
            main(["shaders", str(tmp_path / lang), "--lang", lang, "--target", "opengl"])
        err = capsys.readouterr().err
        assert e.value.code == 2 and len(err.strip().splitlines()) == 1 and "GLSL only" in err
        assert not (tmp_path / lang).exists()


@requires_glslang()
def test_the_documented_unreal_custom_node_compiles(tmp_path):
    """docs/engines.md's custom-node code, inside the function Unreal wraps it in (Texture
    Object inputs arrive as Texture2D + SamplerState), with vegbake.hlsl included."""
    body = ("WindParams w = vegbake_wind_params(DirStrength, Amplitude, Clock, Bend, Leaf, Rates,"
            " Counts,\n                                   LevelLength);\n"
            "return vegbake_wind_bark(w, Branches, Noise, P, Weights, Rows, CurveX, CurveY, "
            "CurveZ) - P;")
    from consumers import ROOT

    assert body in (ROOT / "docs/engines.md").read_text()
    inputs = ", ".join(f"float4 {n}" for n in (
        "Weights", "Rows", "CurveX", "CurveY", "CurveZ", "DirStrength", "Amplitude", "Clock",
        "Bend", "Leaf", "Rates", "Counts", "LevelLength"))
    text = (shaders.load("vegbake.hlsl", "hlsl") +
            "float3 CustomExpression0(Texture2D Branches, SamplerState BranchesSampler, "
            f"Texture2D Noise, SamplerState NoiseSampler, float3 P, {inputs}) {{\n{body}\n}}\n"
            "[[vk::binding(0, 0)]] Texture2D u_b;\n[[vk::binding(1, 0)]] Texture2D u_n;\n"
            "[[vk::binding(2, 0)]] SamplerState u_s;\n"
            "[[vk::binding(3, 0)]] RWStructuredBuffer<float4> u_out;\n"
            "[numthreads(1, 1, 1)] void main() { float4 z = u_out[1];\n"
            "  u_out[0] = float4(CustomExpression0(u_b, u_s, u_n, u_s, z.xyz, z, z, z, z, z, z, "
            "z, z, z, z, z, z, z), 1.0); }\n")
    compile_hlsl(text, tmp_path)
