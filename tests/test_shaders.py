"""Shaders: the loader's templating, GLSL/WGSL compilation, and the wind equivalence of WGSL
and GLSL with the numpy oracle (docs/wind.md) within 1e-4 of the tree height."""

from __future__ import annotations

import numpy as np
import pytest

from vegbake import shaders
from vegbake.wind import animate
from vegbake.wind.params import WindParams

from gpu_util import build_example, requires_glslang, requires_gpu

TOLERANCE = 1e-4      # of the tree's height


# ------------------------------------------------------------------ loader
def test_load_expands_includes_and_variables():
    src = shaders.load("animate.comp.wgsl", "wgsl", WIND_GROUP=0)
    assert "fn wind_branch_offset" in src and "#include" not in src
    assert "{{" not in src
    assert "@group(0) @binding(1) var<storage, read> branches" in src


def test_load_includes_each_file_once():
    src = shaders.load("leaves.frag.wgsl")
    assert src.count("struct Frame {") == 1


def test_missing_variable_raises():
    with pytest.raises(shaders.ShaderError, match="LEAVES"):
        shaders.load("animate.comp", "glsl")


def test_missing_file_and_language_raise():
    with pytest.raises(shaders.ShaderError, match="no wgsl shader named"):
        shaders.load("nope.wgsl")
    with pytest.raises(shaders.ShaderError, match="must be one of"):
        shaders.load("wind.wgsl", "msl")


def test_missing_include_raises(monkeypatch):
    real = shaders.read_source

    def fake(name, language="wgsl"):
        if name == "broken.wgsl":
            return '#include "does_not_exist.wgsl"\n'
        return real(name, language)

    monkeypatch.setattr(shaders, "read_source", fake)
    with pytest.raises(shaders.ShaderError, match="does_not_exist.wgsl"):
        shaders.load("broken.wgsl")


def test_include_cycle_raises(monkeypatch):
    def fake(name, language="wgsl"):
        return {"a.wgsl": '#include "b.wgsl"\n', "b.wgsl": '#include "a.wgsl"\n'}[name]

    monkeypatch.setattr(shaders, "read_source", fake)
    with pytest.raises(shaders.ShaderError, match="cycle"):
        shaders.load("a.wgsl")


def test_fetch_count():
    assert shaders.branch_fetches_per_vertex(4) == 4
    src = shaders.load("wind.wgsl")
    assert src.count("branches[") == 1           # one fetch, inside the per-level loop


# ------------------------------------------------------------------ compilation
GLSL_VARIANTS = [("animate.comp", "comp", {"LEAVES": l, "MOTION_VECTORS": m}) for l in (0, 1) for m in (0, 1)]
GLSL_VARIANTS += [("tree.vert", "vert", {"WIND_IN_VERTEX": w, "LEAVES": l, "WIND_GROUP": 2})
                  for w in (0, 1) for l in (0, 1)]
GLSL_VARIANTS += [(f, "frag", {}) for f in ("bark.frag", "leaves.frag", "leaves_depth.frag",
                                             "leaves_layers.frag", "leaves_front.frag")]


@requires_glslang()
@pytest.mark.parametrize("name,stage,variables", GLSL_VARIANTS,
                         ids=[f"{n}-{'-'.join(f'{k}{v}' for k, v in d.items())}"
                              for n, _, d in GLSL_VARIANTS])
def test_glsl_compiles(name, stage, variables):
    from vegbake.viewer.gpu import compile_glsl

    spirv = compile_glsl(shaders.load(name, "glsl", **variables), stage)
    assert spirv[:4] == b"\x03\x02#\x07"


@requires_glslang()
def test_a_glsl_source_is_compiled_once_and_a_failure_every_time(monkeypatch):
    """The SPIR-V of a source and stage is kept for the process (each renderer and wind
    animator of the GLSL path started glslangValidator again: 18 s of one test's 40 frames);
    a source that fails to compile raises on every call, not from a cache."""
    import subprocess

    from vegbake.viewer import gpu

    runs = []
    real = subprocess.run

    def counted(*args, **kwargs):
        runs.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(gpu.subprocess, "run", counted)
    src = shaders.load("animate.comp", "glsl", WIND_GROUP=0, LEAVES=1, MOTION_VECTORS=1)
    src += "\n// test_a_glsl_source_is_compiled_once\n"          # not compiled before in this process
    first = gpu.compile_glsl(src, "comp")
    assert gpu.compile_glsl(src, "comp") == first and first[:4] == b"\x03\x02#\x07"
    assert len(runs) == 1
    assert gpu.compile_glsl(src + "// another source\n", "comp") == first and len(runs) == 2
    bad = "#version 450\nvoid main() { undefined_call(); }\n"
    for _ in range(2):
        with pytest.raises(shaders.ShaderError, match="glslangValidator failed"):
            gpu.compile_glsl(bad, "comp")
    assert len(runs) == 4


def test_every_glsl_stage_file_is_covered():
    stages = {n for n in shaders.list_shaders("glsl") if not n.endswith(".glsl")}
    assert stages == {n for n, _, _ in GLSL_VARIANTS}


WGSL_MODULES = [n for n in shaders.list_shaders("wgsl") if n not in
                ("wind.wgsl", "frame.wgsl", "material.wgsl", "lighting.wgsl", "shading.wgsl",
                 "ids.wgsl", "sky_model.wgsl", "animate.wgsl")]


@requires_gpu()
@pytest.mark.parametrize("name", WGSL_MODULES)
def test_wgsl_compiles(name):
    from vegbake.viewer.gpu import get_device

    device = get_device()
    module = device.create_shader_module(label=name, code=shaders.load(name, WIND_GROUP=2))
    assert module is not None


# ------------------------------------------------------------------ equivalence
def _random_inputs(rng, n=1500, rows=40, size=32, height=8.0):
    pos = rng.uniform(-3, 3, (n, 3))
    pos[:, 1] = rng.uniform(0, height, n)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    weights = rng.uniform(0, 1, (n, 4))
    weights[rng.random((n, 4)) < 0.15] = 0.0
    weights[rng.random((n, 4)) < 0.05] = 1.0
    row = rng.integers(-1, rows, (n, 4)).astype(np.float64)
    q = rng.normal(size=(rows, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    phase = rng.uniform(0, 1, rows)
    packed = q * (1 + phase)[:, None]
    table = np.zeros((rows, 4, 4))
    table[:, 0] = packed
    table[:, 1:] = rng.normal(size=(rows, 3, 4))       # the other texels must not be read
    noise = np.round(rng.uniform(0, 65535, (size, size, 3))) / 65535 * 2 - 1
    pivot = np.concatenate([pos + rng.normal(scale=0.15, size=(n, 3)),
                            rng.uniform(0, 1, (n, 1))], axis=1)
    curve = rng.normal(scale=0.05 * height, size=(n, 4, 3))     # curved branches' offsets
    curve[rng.random(n) < 0.2] = 0.0
    return dict(pos=pos, nrm=nrm, weights=weights, rows=row, packed=packed, curve=curve,
                table=table.reshape(-1, 4), noise=noise, pivot=pivot, height=height,
                level_length=(height, 0.4 * height, 0.15 * height, 0.05 * height))


def _compare(language, inp, params: WindParams, times, levels=4):
    from vegbake.viewer.gpu import WindAnimator, WindData, get_device, pack_rest_vertices

    device = get_device()
    h = inp["height"]
    wind = WindData.create(device, branch_table=inp["table"], noise=inp["noise"],
                           params=params.to_extension(), levels=levels)
    bark = WindAnimator(device, leaves=False, language=language)
    leaves = WindAnimator(device, leaves=True, language=language)
    cols = None if inp["curve"] is None else inp["curve"].transpose(0, 2, 1)
    rest_bark = pack_rest_vertices(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                   curve=cols)
    rest_leaves = pack_rest_vertices(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                     pivots=inp["pivot"], curve=cols)
    worst = 0.0
    worst_normal = 0.0
    for t in times:
        wind.update(device, time=t)
        ref_b = animate.animate_bark(inp["pos"], inp["weights"], inp["rows"], inp["packed"],
                                     inp["noise"], params, t, levels, inp["curve"])
        ref_l, ref_n = animate.animate_leaves(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                              inp["pivot"], inp["packed"], inp["noise"], params,
                                              t, levels, inp["curve"])
        got_b = bark.run(wind, rest_bark)
        got_l = leaves.run(wind, rest_leaves)
        worst = max(worst, np.abs(got_b[:, 0, :3] - ref_b).max() / h,
                    np.abs(got_l[:, 0, :3] - ref_l).max() / h)
        worst_normal = max(worst_normal, np.abs(got_l[:, 1, :3] - ref_n).max(),
                           np.abs(got_b[:, 1, :3] - inp["nrm"]).max())
        # the wind moved things (a vacuous pass is no pass)
        assert np.abs(ref_b - inp["pos"]).max() > 1e-3 * h
    return worst, worst_normal


LANGUAGES = ["wgsl", pytest.param("glsl", marks=requires_glslang())]


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_wind_equals_oracle_random(language, rng):
    inp = _random_inputs(rng)
    params = WindParams(strength=1.4, direction=37.0, gust_scale=2.5, push=0.7,
                        leaf_turn=0.5).resolved(inp["height"], level_length=inp["level_length"])
    err, err_n = _compare(language, inp, params, times=[0.0, 0.73, 5.5, 41.25])
    assert err <= TOLERANCE, f"{language}: max position error {err:.3g} of the height"
    assert err_n <= 1e-4


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_wind_equals_oracle_fewer_levels_and_negative_noise_coords(language, rng):
    inp = _random_inputs(rng, n=500, rows=10, size=16)
    inp["pos"][:, 0] -= 50.0        # gust lookups far in negative u (wrap must be a true modulo)
    inp["pivot"][:, 0] -= 50.0
    params = WindParams(strength=0.6, direction=-120.0, gust_speed=9.0,
                        bend=(1.0, 3.0, 4.0, 2.0)).resolved(inp["height"],
                                                            level_length=inp["level_length"])
    err, _ = _compare(language, inp, params, times=[2.0, 13.0], levels=2)
    assert err <= TOLERANCE


@pytest.fixture(scope="module")
def example_glb(tmp_path_factory):
    return build_example(tmp_path_factory.getbasetemp(), extra=("--ao-rays", "8"))


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_wind_equals_oracle_on_example_tree(language, example_glb):
    """The real exported tree: attributes, branch table and noise as the viewer reads them."""
    from vegbake.viewer.gltf import load_scene
    from vegbake.wind.params import WindParams as WP

    scene = load_scene(example_glb)
    w = scene.wind
    assert w is not None
    params = WP.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 4, 4)[:, 0].astype(np.float64)
    for prim in scene.primitives:
        inp = dict(pos=prim.positions.astype(np.float64), nrm=prim.normals.astype(np.float64),
                   weights=prim.weights.astype(np.float64), rows=prim.rows.astype(np.float64),
                   packed=packed, table=w.branch_table, noise=w.noise,
                   pivot=(prim.pivots if prim.pivots is not None else
                          np.concatenate([prim.positions, np.zeros((len(prim.positions), 1))],
                                         axis=1)).astype(np.float64),
                   curve=prim.curve.transpose(0, 2, 1).astype(np.float64), height=scene.height)
        assert np.abs(prim.curve).max() > 1e-3 * scene.height     # the tree's branches curve
        err, _ = _compare(language, inp, params, times=[0.0, 3.3, 17.0], levels=w.levels)
        assert err <= TOLERANCE, f"{prim.name}: {err:.3g}"


# ------------------------------------------------------------------ motion vectors, long time
def _animate_gpu(language, inp, params, t, previous_time):
    from vegbake.viewer.gpu import WindAnimator, WindData, get_device, pack_rest_vertices

    device = get_device()
    wind = WindData.create(device, branch_table=inp["table"], noise=inp["noise"],
                           params=params.to_extension(), levels=4)
    wind.update(device, time=t, previous_time=previous_time)
    out = {}
    for leaves in (False, True):
        rest = pack_rest_vertices(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                  pivots=inp["pivot"] if leaves else None,
                                  curve=inp["curve"].transpose(0, 2, 1))
        out[leaves] = WindAnimator(device, leaves=leaves, language=language).run(wind, rest)
    return out


def _oracle_positions(inp, params, t):
    bark = animate.animate_bark(inp["pos"], inp["weights"], inp["rows"], inp["packed"],
                                inp["noise"], params, t, curve=inp["curve"])
    leaves, _ = animate.animate_leaves(inp["pos"], inp["nrm"], inp["weights"], inp["rows"],
                                       inp["pivot"], inp["packed"], inp["noise"], params, t,
                                       curve=inp["curve"])
    return {False: bark, True: leaves}


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_previous_frame_positions_equal_the_oracle_at_t_minus_dt(language, rng):
    inp = _random_inputs(rng, n=600, rows=20, size=32)
    params = WindParams(strength=2.0, direction=15.0).resolved(inp["height"],
                                                               level_length=inp["level_length"])
    t, dt = 12.5, 1.0 / 60.0
    got = _animate_gpu(language, inp, params, t, t - dt)
    now, before = _oracle_positions(inp, params, t), _oracle_positions(inp, params, t - dt)
    h = inp["height"]
    for leaves in (False, True):
        assert np.abs(got[leaves][:, 0, :3] - now[leaves]).max() <= TOLERANCE * h
        assert np.abs(got[leaves][:, 3, :3] - before[leaves]).max() <= TOLERANCE * h
        motion = np.linalg.norm(now[leaves] - before[leaves], axis=1)
        assert motion.max() > 1e-5 * h                   # there is motion to see


@requires_gpu()
@pytest.mark.parametrize("language", LANGUAGES)
def test_a_million_seconds_in_agrees_and_moves_smoothly(language, rng):
    """At t = 1e6 s the float32 shader equals the float64 oracle to 1e-4 of the height, and
    frame-to-frame steps stay even (no step above 3x the median)."""
    inp = _random_inputs(rng, n=300, rows=12, size=32)
    # a smooth (1/f^2) noise texture as vegbake writes: steps then measure the time, not texels
    from vegbake.wind.noise import spectral_noise

    inp["noise"] = spectral_noise(32, rng=np.random.default_rng(5))
    params = WindParams(strength=1.5).resolved(inp["height"], level_length=inp["level_length"])
    h = inp["height"]
    t0 = 1.0e6
    frames, worst = [], 0.0
    for i in range(40):
        t = t0 + i / 60.0
        got = _animate_gpu(language, inp, params, t, t - 1.0 / 60.0)
        ref = _oracle_positions(inp, params, t)
        worst = max(worst, max(np.abs(got[k][:, 0, :3] - ref[k]).max() for k in (False, True)))
        frames.append(got[True][:, 0, :3].astype(np.float64))
    assert worst <= TOLERANCE * h, worst / h
    steps = np.array([np.abs(b - a).max() for a, b in zip(frames, frames[1:])])
    assert np.median(steps) > 0
    assert steps.max() <= 3.0 * np.median(steps), (steps.max(), np.median(steps))
