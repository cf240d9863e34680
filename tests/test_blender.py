"""Blender round trips: the default file through Blender 4.2's glTF importer (PyPI bpy in its own
venv, `make bpy`) keeps every row index exactly and the weights and pivots to <= 1e-4; the
--compact file does not (that is why it is not the default); Blender 3.4 (Debian's `blender`)
drops every custom attribute. tools/blender/roundtrip.py runs inside Blender."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from consumers import ROOT, bpy_python, example_tree, requires
from gpu_util import requires_gpu
from vegbake.viewer.gltf import load_scene

SCRIPT = ROOT / "tools/blender/roundtrip.py"


def _run(cmd, tmp, timeout=240):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=tmp)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


@pytest.fixture(scope="module")
def trees(tmp_path_factory):
    d = tmp_path_factory.mktemp("blender")
    return {"default": example_tree(d / "default"), "compact": example_tree(d / "compact", extra=("--compact",))}


def _import(python, glb, tmp, export=None):
    out = tmp / f"{glb.stem}.{'export' if export else 'import'}.json"
    _run([python, str(SCRIPT), str(glb), str(out), *([str(export)] if export else [])], tmp)
    return json.loads(out.read_text())


def _blender_vertices(result):
    """Positions and wind attributes of the one imported mesh, in glTF axes."""
    (mesh,) = result["meshes"].values()
    attrs = {k: np.asarray(v["values"], np.float64).reshape(v["count"], -1)
             for k, v in mesh["attributes"].items()}
    return np.asarray(mesh["positions"]), attrs, mesh


def _original(glb):
    s = load_scene(glb)
    prims = [p for p in s.primitives if p.rows is not None]
    return s, prims


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
def test_blender_42_imports_the_wind_exactly(trees, tmp_path):
    glb = trees["default"]
    result = _import(bpy_python(), glb, tmp_path, export=tmp_path / "reexport.glb")
    assert result["blender"].startswith("4.2")
    pos, attrs, mesh = _blender_vertices(result)
    scene, prims = _original(glb)
    ref_pos = np.concatenate([p.positions for p in prims])
    assert mesh["vertices"] == len(ref_pos)
    # the importer keeps glTF's vertex order (bark, then leaves): compare vertex by vertex
    assert np.abs(pos - ref_pos).max() <= 1e-6 * scene.height
    rows = attrs["_VEGBAKE_WIND_ROWS"]
    ref_rows = np.concatenate([p.rows for p in prims])
    assert set(np.unique(ref_rows)) > {-1.0, 0.0, 1.0}   # real indices, not just flags
    np.testing.assert_array_equal(rows, ref_rows)        # every row index exact
    w = attrs["_VEGBAKE_WIND_WEIGHTS"]
    assert np.abs(w - np.concatenate([p.weights for p in prims])).max() <= 1e-4
    leaves = prims[1]
    nb = len(prims[0].positions)
    piv = attrs["_VEGBAKE_LEAF_PIVOT"][nb:]
    assert np.abs(piv[:, :3] - leaves.pivots[:, :3]).max() <= 1e-4 * scene.height
    assert np.abs(piv[:, 3] - leaves.pivots[:, 3]).max() <= 1e-6
    # Blender's exporter (export_attributes) writes the attributes back, but not the extension
    back = load_scene(tmp_path / "reexport.glb")
    assert back.wind is None
    got = {p.name: p for p in back.primitives}
    assert got["bark"].rows is not None and set(np.unique(got["bark"].rows)) == set(np.unique(prims[0].rows))


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
def test_blender_42_destroys_the_compact_rows(trees, tmp_path):
    """The measured reason the 16-bit encodings are opt-in: 8-bit colours clamped to [0, 1]."""
    glb = trees["compact"]
    _, attrs, _ = _blender_vertices(_import(bpy_python(), glb, tmp_path))
    _, prims = _original(glb)
    ref_rows = np.concatenate([p.rows for p in prims])
    rows = attrs["_VEGBAKE_WIND_ROWS"]
    assert rows.max() <= 1.0 and ref_rows.max() > 1
    assert (np.abs(rows * 65535 - np.where(ref_rows < 0, 65535, ref_rows)) > 0.5).any()


@pytest.mark.skipif(shutil.which("blender") is None, reason="Debian's blender (3.4) is not installed")
def test_blender_34_drops_the_custom_attributes(trees, tmp_path):
    blender = shutil.which("blender")
    ver = subprocess.run([blender, "--version"], capture_output=True, text=True).stdout
    if not ver.startswith("Blender 3."):
        pytest.skip(f"system blender is {ver.splitlines()[0]}")
    out = tmp_path / "b34.json"
    proc = subprocess.run([blender, "-b", "--factory-startup", "-P", str(SCRIPT), "--",
                           str(trees["default"]), str(out)], capture_output=True, text=True,
                          timeout=240)
    if not out.exists():
        pytest.skip("Blender 3.4's importer did not run: " + (proc.stdout + proc.stderr)[-300:])
    _, attrs, mesh = _blender_vertices(json.loads(out.read_text()))
    assert mesh["vertices"] > 0 and attrs == {}


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
def test_blender_42_hides_the_coarser_levels(tmp_path):
    """#21: Blender's importer knows no MSFT_lod and shows all four levels on top of each other;
    with vegbake/blender/vegbake_lod.py enabled, LOD 0 alone is visible and LOD k is hidden (in
    the viewport and in renders) in its own collection, with its level and switch height."""
    glb = example_tree(tmp_path, extra=("--lods", "4", "--lod-chain", "halving"))
    plain = _import(bpy_python(), glb, tmp_path)
    assert sum(m["visible"] for m in plain["meshes"].values()) == 4   # what the issue saw
    out = tmp_path / "addon.json"
    _run([bpy_python(), str(SCRIPT), str(glb), str(out), "--lod-addon"], tmp_path)
    meshes = json.loads(out.read_text())["meshes"]
    scene = load_scene(glb)
    assert len(meshes) == 4 == len(scene.lods)
    levels = {m["lod_level"]: m for m in meshes.values()}
    assert sorted(levels) == [0, 1, 2, 3]
    assert levels[0]["visible"] and not levels[0]["hide_render"]
    for k in (1, 2, 3):
        m = levels[k]
        assert not m["visible"] and m["hide_render"] and len(m["collections"]) == 1
        assert m["collections"][0].endswith(f"LOD {k}")
        # the level's mesh is the file's level k (the LOD-0 vertices its indices use)
        assert m["vertices"] == sum(len(np.unique(p.indices)) for p in scene.lods[k])


@requires_gpu()
@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
def test_blender_42_hides_the_measured_chains_coarser_levels(measured_chain, tmp_path):
    """#21 "Done when" on the default chain's file (LOD 0, the 55 % level, the impostor's
    fallback cards): with the add-on, LOD 0 alone is shown; each coarser level is hidden in
    its own collection with the file's measured switch height, and its mesh is that level's.
    The file is today's impostor: the default view grid with per-view gains
    (``viewLevelGain``), which Blender's importer passes over as an unknown extension."""
    from vegbake.lod.impostor import VIEWS

    glb = measured_chain["glb"]
    out = tmp_path / "addon.json"
    _run([bpy_python(), str(SCRIPT), str(glb), str(out), "--lod-addon"], tmp_path)
    meshes = json.loads(out.read_text())["meshes"]
    scene = load_scene(glb)
    n = len(scene.lods)
    assert n >= 3 and scene.lods[-1][0].impostor is not None
    imp = scene.lods[-1][0].impostor
    assert imp.views == VIEWS and imp.view_gain is not None
    assert imp.view_gain.shape[0] == VIEWS * VIEWS
    levels = {m["lod_level"]: m for m in meshes.values() if m["lod_level"] is not None}
    assert sorted(levels) == list(range(n)) and len(meshes) == n
    assert levels[0]["visible"] and not levels[0]["hide_render"]
    for k in range(1, n):
        m = levels[k]
        assert not m["visible"] and m["hide_render"] and len(m["collections"]) == 1
        assert m["collections"][0].endswith(f"LOD {k}")
        assert m["switch_height_px"] == pytest.approx(scene.lod_heights[k])
        assert m["vertices"] == sum(len(np.unique(p.indices)) for p in scene.lods[k])
