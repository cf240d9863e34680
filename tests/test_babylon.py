"""Babylon.js (npm babylonjs + babylonjs-loaders 9.28) loading a vegbake glb headless, on
Babylon's own NullEngine in Node (js/babylon/test/load.cjs): what its glTF loader keeps of the
wind, and js/babylon/vegbake-babylon.js, the loader extension that keeps the rest."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from consumers import ROOT, env_with_node_path, example_tree, has_node_module, node, requires
from vegbake.viewer.gltf import load_scene

LOAD = ROOT / "js/babylon/test/load.cjs"
CUSTOM = ("_VEGBAKE_WIND_WEIGHTS", "_VEGBAKE_WIND_ROWS", "_VEGBAKE_WIND_CURVE_X",
          "_VEGBAKE_WIND_CURVE_Y", "_VEGBAKE_WIND_CURVE_Z")
NEEDS = requires(node() is not None and has_node_module("babylonjs")
                 and has_node_module("babylonjs-loaders"),
                 "node and babylonjs + babylonjs-loaders (npm ci) are needed")


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return example_tree(tmp_path_factory.mktemp("babylon"))


def _load(glb, tmp, extension):
    out = tmp / f"babylon{'_ext' if extension else ''}.json"
    proc = subprocess.run([node(), str(LOAD), str(glb), str(out), *(["--extension"] if extension else [])],
                          capture_output=True, text=True, timeout=300, env=env_with_node_path())
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert doc["babylon"].startswith("9.")
    return {m["material"]: m for m in doc["meshes"]}


def _values(mesh, kind):
    a = mesh["attributes"][kind]
    return np.asarray(a["values"], np.float64).reshape(-1, a["size"])


@NEEDS
def test_babylon_drops_the_wind_attributes_without_the_extension(tree, tmp_path):
    """Measured: Babylon's glTF loader keeps position, normal, tangent, uv and nothing of the
    wind; the mesh itself loads whole (every vertex, positions as written)."""
    scene = load_scene(tree)
    meshes = _load(tree, tmp_path, extension=False)
    assert set(meshes) == {"bark", "leaves"}
    for prim in (p for p in scene.primitives if p.rows is not None):
        kind = "leaves" if prim.pivots is not None else "bark"
        m = meshes[kind]
        assert m["vertices"] == len(prim.positions)
        assert {"position", "normal", "uv"} <= set(m["kinds"])
        assert not [k for k in m["kinds"] if k.startswith("_VEGBAKE")], m["kinds"]
        np.testing.assert_allclose(_values(m, "position"), prim.positions, atol=1e-7)


@NEEDS
def test_babylon_extension_keeps_every_wind_attribute_exactly(tree, tmp_path):
    """With js/babylon/vegbake-babylon.js every _VEGBAKE_* attribute of each primitive is a
    vertex buffer of the same name, equal to vegbake's reader of the file (float32 exact)."""
    scene = load_scene(tree)
    meshes = _load(tree, tmp_path, extension=True)
    for prim in (p for p in scene.primitives if p.rows is not None):
        leaves = prim.pivots is not None
        m = meshes["leaves" if leaves else "bark"]
        want = set(CUSTOM) | ({"_VEGBAKE_LEAF_PIVOT"} if leaves else set())
        assert want <= set(m["kinds"]), m["kinds"]
        rows = _values(m, "_VEGBAKE_WIND_ROWS")
        assert set(np.unique(rows)) > {-1.0, 0.0, 1.0}
        np.testing.assert_array_equal(rows, prim.rows)
        np.testing.assert_array_equal(_values(m, "_VEGBAKE_WIND_WEIGHTS"),
                                      prim.weights.astype(np.float32))
        curve = np.stack([_values(m, f"_VEGBAKE_WIND_CURVE_{c}") for c in "XYZ"], axis=1)
        np.testing.assert_array_equal(curve, prim.curve.astype(np.float32))
        if leaves:
            np.testing.assert_array_equal(_values(m, "_VEGBAKE_LEAF_PIVOT"),
                                          prim.pivots.astype(np.float32))
        np.testing.assert_allclose(_values(m, "position"), prim.positions, atol=1e-7)
