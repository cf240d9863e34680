"""The default LOD chain (#21): bark first, measured switch heights, kept materials per level.

The criteria themselves are lod/measure.py's (tests/test_lod.py and bench/bench_lod_criteria.py);
here: what the default chain writes, on a small tree, and the writer's primitives per level.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from clirun import run_cli
from gpu_util import requires_gpu
from test_materials import MTL, _jpeg, _leaf_png, _textured
from validator import problems, validate
from vegbake.io.inputs import gltf_json
from vegbake.lod.measured import LADDER, MIN_PX, search_height
from vegbake.viewer.gltf import load_scene


def _example(d, preset="small"):
    obj = d / f"{preset}.obj"
    code, _, err = run_cli(["example", str(obj), "--preset", preset, "-q"])
    assert code == 0, err
    return obj


def _indices(glb, doc, acc_index):
    raw = glb.read_bytes()
    jl = struct.unpack_from("<I", raw, 12)[0]
    acc = doc["accessors"][acc_index]
    view = doc["bufferViews"][acc["bufferView"]]
    dt = {5123: np.uint16, 5125: np.uint32}[acc["componentType"]]
    start = 20 + jl + 8 + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(raw[start:start + acc["count"] * np.dtype(dt).itemsize], dt)


def test_search_height_finds_the_largest_passing_rung():
    calls = []

    def passes(ok):
        def f(h):
            calls.append(h)
            return {"pass": h in ok}
        return f

    assert search_height(passes({16.0, 22.6, 32.0, 45.3}), 256.0, 16.0)[0] == 45.3
    # fails at the bottom (C2's surface colour at 16 px on paper's 30 % level), passes above
    assert search_height(passes({22.6, 32.0, 45.3, 64.0}), 256.0, 16.0)[0] == 64.0
    assert search_height(passes(set(LADDER)), 90.5, 16.0)[0] == 90.5     # capped by the finer
    assert search_height(passes(set()), 256.0, 16.0)[0] is None
    calls.clear()
    # a level failing its bottom three rungs is left out after three renders
    assert search_height(passes({128.0}), 256.0, MIN_PX)[0] is None and len(calls) == 3


def test_kept_bark_materials_stay_with_their_faces_in_every_level(tmp_path):
    """#21 item 7: with two kept bark materials LOD 0 has three primitives (bark, bark2, leaf);
    a level used to fall back to a copy that gave its primitive i LOD 0's primitive i's
    material, so its leaves were drawn with ``bark2`` and every bark face with ``bark``.  Each
    level's primitives now use LOD 0's material of the same kind, and a bark primitive holds
    only faces whose LOD-0 vertices carry that material."""
    src = _example(tmp_path / "src")
    d = tmp_path / "t"
    d.mkdir()
    _jpeg(d / "bark.jpg")
    _jpeg(d / "bark_n.jpg", rgb=(128, 128, 255))
    _leaf_png(d / "leaf.png")
    _jpeg(d / "bark2.jpg", rgb=(60, 60, 60), seed=3)
    obj = _textured(src, d, MTL + "newmtl bark2\nKd 1 1 1\nmap_Kd bark2.jpg\n", split_bark=True)
    glb = tmp_path / "out.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(glb), "--no-ao", "--leaf-size", "32",
                            "--lods", "3", "--lod-chain", "halving", "--screen-height", "300",
                            "--lod-error", "0.5", "--lod-cell", "2", "-q"])
    assert code == 0, err
    doc = gltf_json(glb)
    names = [m["name"] for m in doc["materials"]]
    lod0 = doc["meshes"][0]["primitives"]
    assert [names[p["material"]] for p in lod0] == ["bark", "bark2", "leaf"]
    # LOD-0 vertex -> its bark material (the two bark primitives share the vertices)
    vmat = {}
    for p in lod0[:2]:
        for v in _indices(glb, doc, p["indices"]):
            vmat.setdefault(int(v), set()).add(names[p["material"]])
    ids = doc["nodes"][0]["extensions"]["MSFT_lod"]["ids"]
    assert len(ids) == 2
    for node in ids:
        prims = doc["meshes"][doc["nodes"][node]["mesh"]]["primitives"]
        got = [names[p["material"]] for p in prims]
        assert got == ["bark", "bark2", "leaf"], got
        for p in prims[:2]:
            assert p["attributes"] == lod0[0]["attributes"]          # LOD 0's vertices
            faces = _indices(glb, doc, p["indices"]).reshape(-1, 3)
            own = np.array([[names[p["material"]] in vmat[int(v)] for v in f] for f in faces])
            assert own.any(axis=1).all()                      # no face of the other material
        assert prims[2]["attributes"]["NORMAL"] == lod0[2]["attributes"]["NORMAL"]
    (report,) = validate(glb)
    assert problems(report) == [], problems(report)


@requires_gpu()
def test_default_chain_saves_and_switches_where_it_passes(measured_chain, tmp_path):
    """``--lods 4`` (the default chain) on the small preset seen from 128 px at the closest:
    every switch height is at most 128 px (``--screen-height`` caps the search); LOD 1 <= 55 % of LOD 0's
    triangles, LOD 2 <= 30 % or left out (the log and ``--json`` say which), the impostor
    last; every switch height is a ladder height at which the file's own report says C1-C4
    passed, falling, written as MSFT_screencoverage; a level sways while its sway at the
    switch is at least half a pixel; the file is at most 1.5x the single-level one and
    validates with no error or warning."""
    obj, glb = measured_chain["obj"], measured_chain["glb"]     # built once (conftest.py)
    one = tmp_path / "one.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(one), "--no-ao", "--lods", "1",
                            "--screen-height", "128", "--leaf-size", "512", "-q"])
    assert code == 0, err
    doc = gltf_json(glb)
    node = doc["nodes"][0]
    info = node["extras"]["vegbake_lod"]
    levels = info["levels"]
    assert levels[-1].get("impostor") and levels[-1]["triangles"] <= 64
    meshes = [lv for lv in levels if not lv.get("impostor")]
    tris0 = meshes[0]["triangles"]
    assert 2 <= len(meshes) <= 3
    assert meshes[1]["triangles"] <= 0.55 * tris0
    if len(meshes) == 3:
        assert meshes[2]["triangles"] <= 0.30 * tris0
    report = measured_chain["report"]
    left = report["counts"].get("lod_left_out", [])
    assert len(meshes) + len(left) == 3           # the 30 % level is kept or said left out
    heights = [lv["switchHeightPx"] for lv in levels]
    assert heights[0] == 128.0 and all(h <= 128.0 for h in heights)
    assert heights == sorted(heights, reverse=True) and len(set(heights[1:])) == len(heights) - 1
    for lv in meshes[1:]:
        assert lv["switchHeightPx"] in LADDER and lv["switchHeightPx"] >= MIN_PX
        m = lv["measured"]
        assert m["pass"] and m["C1"] <= 0.05 and m["C2"] <= 2 and m["C3"] <= 0.15 \
            and m["C4"] <= 1.5
        sway = lv["predictedErrorPx"]["sway_px"]
        assert lv["animated"] == (sway >= 0.5)
        # and at the next level's height, down to which it is drawn ("at h_k and h_(k+1)")
        nxt = lv["measuredNext"]
        assert nxt["pass"] and nxt["pixels"] == levels[lv["level"] + 1]["switchHeightPx"]
        assert nxt["C1"] <= 0.05 and nxt["C2"] <= 2 and nxt["C3"] <= 0.15 and nxt["C4"] <= 1.5
    cov = node["extras"]["MSFT_screencoverage"]
    assert cov == pytest.approx([h / info["viewportHeight"] for h in heights[1:]] + [0.0])
    assert glb.stat().st_size <= 1.5 * one.stat().st_size
    (report,) = validate(glb)
    assert problems(report) == [], problems(report)
    scene = load_scene(glb)
    assert len(scene.lods) == len(levels)


@requires_gpu()
def test_viewer_picks_the_measured_chains_level_for_the_distance(measured_chain, tmp_path):
    """#21 "Done when" on the default chain: the viewer's window path (offscreen canvas)
    draws LOD 0 above the first measured switch height and each coarser level, the impostor
    last, below its own, outside the +-15 % cross-fade bands."""
    from rendercanvas.offscreen import RenderCanvas

    from vegbake.viewer.app import run_window, screen_pixels
    from vegbake.viewer.render import RenderOptions

    scene = load_scene(measured_chain["glb"])
    h = scene.lod_heights
    assert len(scene.lods) >= 3 and scene.lods[-1][0].impostor is not None
    canvas, renderer, state = run_window(
        scene, RenderOptions(width=64, height=48, shadow_size=256), title="lod",
        config_out=tmp_path / "w.toml", canvas_class=RenderCanvas)
    cam = renderer.camera
    wants = [1.6 * h[1]] + [x / 1.25 for x in h[1:]]
    shown = []
    for pixels in wants:
        cam.distance *= screen_pixels(scene, cam, 48) / pixels
        canvas.draw()
        shown.append((state.shown, scene.select_level(pixels)))
    assert [s for s, _ in shown] == [w for _, w in shown] == list(range(len(scene.lods))), \
        (wants, shown)
