"""Babylon.js (npm babylonjs + babylonjs-loaders 9.28) loading a vegbake glb headless, on
Babylon's own NullEngine in Node (js/babylon/test/load.cjs): what its glTF loader keeps of the
wind, and js/babylon/vegbake-babylon.js, the loader extension that keeps the rest; then in
headless Chromium (WebGL2 on SwiftShader, as the three.js tests): the wind evaluated by
Babylon's engine (js/babylon/vegbake-babylon-wind.mjs, the GLSL ES chunk generated from
wind.vsl) and read back from the GPU, against the numpy oracle."""

from __future__ import annotations

import base64
import json
import subprocess

import numpy as np
import pytest

from consumers import (BROWSER_WHY, ROOT, TOLERANCE, browser_ok, chromium, env_with_node_path,
                       example_tree, has_node_module, node, open_page, oracle_at, requires, serve)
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


#: (t in s, strength, direction in degrees) at which Babylon's GPU wind is compared.
WIND_CASES = [(0.75, 1.0, 0.0), (3.1, 3.0, 37.0), (17.0, 10.0, 200.0)]
BROWSER = requires(browser_ok(), BROWSER_WHY)


@pytest.fixture(scope="module")
def page(tree):
    """js/babylon/test/wind.html with the tree loaded, in headless Chromium."""
    server, base = serve(tree.parent)
    driver = chromium()
    try:
        info = open_page(driver, f"{base}/js/babylon/test/wind.html?glb=/__tree__/{tree.name}")
        assert "error" not in info, info
        yield driver, info
    finally:
        driver.quit()
        server.shutdown()


def _call(driver, fn, *args):
    got = driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        f"window.vegbake.{fn}(...Array.from(arguments).slice(0, -1))"
        ".then(done, (e) => done({error: String(e)}));", *args)
    assert not (isinstance(got, dict) and "error" in got), got
    return got


def _image(driver, fn, *args):
    from vegbake.viewer.gltf import decode_image

    url = _call(driver, fn, *args)
    return decode_image(base64.b64decode(url.split(",", 1)[1]))[..., :3].astype(np.float64)


@NEEDS
@BROWSER
def test_babylon_plays_the_oracles_wind_on_the_gpu(tree, page):
    """Chromium + WebGL2 (SwiftShader): Babylon compiles the generated GLSL ES wind as a
    ShaderMaterial over the attributes the extension loaded, with the branch table and noise
    as RGBA32F RawTextures; every vertex read back equals the oracle within 1e-4 of the
    height (measured, bark / leaves: 7.1e-8 / 1.6e-6 at strength 1, 3.1e-7 / 5.3e-6 at 3,
    4.1e-7 / 4.4e-5 at 10)."""
    driver, info = page
    assert info["webgl"] == 2 and info["meshes"] == 2 and info["babylon"].startswith("9.")
    scene, at, rest, leaf = oracle_at(tree)
    h = scene.height
    lines = []
    for t, strength, direction in WIND_CASES:
        got = _call(driver, "windPositions", t, strength, direction)
        pos = np.concatenate([np.asarray(got["bark"]).reshape(-1, 3),
                              np.asarray(got["leaves"]).reshape(-1, 3)])
        ref = at(t, strength, direction)
        err = np.abs(pos - ref).max(axis=1) / h
        moved = np.abs(ref - rest).max() / h
        lines.append(f"t={t} s={strength} dir={direction}: bark {err[~leaf].max():.2e} "
                     f"leaves {err[leaf].max():.2e} (moved {moved:.3f})")
        assert err.max() <= TOLERANCE, lines[-1]
        assert moved > 100 * TOLERANCE
    print("\n" + "\n".join(lines))


@NEEDS
@BROWSER
def test_babylon_pbr_plugin_sways_the_lit_tree(page):
    """installVegbakeWind: the glTF's own PBR materials with the wind in their vertex stage.
    At strength 0 the frame equals the unpatched one bit for bit; at strengths 3, 6 and 10 the
    tree moves (measured 1388-1646 pixels of 65 536) and its silhouette is exactly that of the
    same meshes with their vertices moved on the CPU to the read-back (oracle-checked) positions
    (measured: 0 pixels differ)."""
    driver, _ = page
    rest = _image(driver, "frame", 0.0, 1.0, False)
    background = np.median(rest.reshape(-1, 3), axis=0)

    def silhouette(img):
        return np.abs(img - background).max(axis=2) > 4 / 255

    assert silhouette(rest).mean() > 0.01            # the tree is in the picture
    np.testing.assert_array_equal(_image(driver, "frame", 0.75, 0.0, True), rest)
    for t, strength in ((0.75, 3.0), (3.1, 6.0), (17.0, 10.0)):
        gpu = _image(driver, "frame", t, strength, True)
        cpu = _image(driver, "cpuFrame", t, strength)
        moved = (silhouette(gpu) ^ silhouette(rest)).sum()
        assert moved > 300, f"only {moved} pixels moved at t={t}, strength {strength}"
        apart = (silhouette(gpu) ^ silhouette(cpu)).sum()
        assert apart <= 5, f"{apart} silhouette pixels differ from the CPU-moved tree"
