"""three.js in a real browser: headless Chromium (the OS package) driven by selenium through
chromedriver, WebGL2 on SwiftShader, loads examples/web/index.html with a built tree and
js/three/vegbake-three.js. Checks that the page renders the tree, that two times give different
frames, that backlit leaves get HL2 translucency, and that the wind read back from the GPU
(float render target, one point per vertex) equals the numpy oracle to 1e-4 of the height."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from consumers import (BROWSER_WHY, ROOT, TIMES, TOLERANCE, browser_ok, chromium, example_tree,
                       has_node_module, open_page, oracle, requires, serve)
from vegbake.viewer.gltf import decode_image

pytestmark = requires(browser_ok(), BROWSER_WHY)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    d = tmp_path_factory.mktemp("three")
    glb = example_tree(d, preset="demo")
    server, base = serve(d)
    driver = chromium()
    try:
        url = f"{base}/examples/web/index.html"
        info = open_page(driver, f"{url}?still&zoom=3&glb=/__tree__/{glb.name}")
        assert "error" not in info, info
        yield {"driver": driver, "glb": glb, "info": info, "url": url, "dir": d}
    finally:
        driver.quit()
        server.shutdown()


def _image(page, t, **opts):
    url = page["driver"].execute_script("return window.vegbake.renderAt(arguments[0], arguments[1]);",
                                        t, opts)
    return decode_image(base64.b64decode(url.split(",", 1)[1]))[..., :3]


def test_webgl2_on_swiftshader(page):
    gl = page["driver"].execute_script("return window.vegbake.webgl();")
    assert "WebGL 2" in gl["version"], gl
    assert page["info"]["meshes"] == 2


def test_page_renders_the_tree_and_time_moves_it(page):
    a = _image(page, TIMES[0])
    b = _image(page, TIMES[1])
    import os
    if os.environ.get("VEGBAKE_SHOTS"):
        import OpenImageIO as oiio
        for name, img in (("t0", a), ("t1", b), ("backlit", _image(page, 0.0, backlit=True))):
            oiio.ImageBuf(np.ascontiguousarray(img.astype(np.float32))).write(f"{os.environ['VEGBAKE_SHOTS']}/{name}.png")
    empty = _image(page, TIMES[0], tree=False)
    tree = np.abs(a - empty).max(axis=2) > 4 / 255
    # measured on demo: the tree covers 0.286 of the frame and 56 678 pixels move (0.099 and
    # 21 061 before demo's retune, over 0.02 and 100): the bounds keep those 4.9x and 210x
    assert tree.mean() > 0.058, f"the tree covers only {tree.mean():.4f} of the frame"
    moved = np.abs(a - b).max(axis=2) > 4 / 255
    assert moved.sum() > 270, f"only {moved.sum()} pixels changed between t={TIMES[0]} and {TIMES[1]}"
    tree_b = np.abs(b - empty).max(axis=2) > 4 / 255
    assert (moved & ~(tree | tree_b)).mean() < 0.005   # what moves is the tree


def test_backlit_leaves_show_hl2_translucency(page):
    on = _image(page, 0.0, backlit=True, translucency=True)
    off = _image(page, 0.0, backlit=True, translucency=False)
    gain = (on - off).mean(axis=2)
    assert gain.min() > -1 / 255                   # translucency only adds light
    # measured on demo: 0.165 of the frame (0.027 before demo's retune, over 0.005): 5.4x
    assert (gain > 2 / 255).mean() > 0.03, "no visible translucency on backlit leaves"


def test_leaves_get_the_light_scattered_between_them(page):
    """``_VEGBAKE_BOUNCE`` in three.js: vegbake-three.js adds lighting.vsl's
    vegbake_leaf_bounce (the term of the viewer's shade_leaf and of the HLSL engines, held to
    the numpy oracle in test_shading.py and test_hlsl.py) with three's directional, ambient and
    hemisphere lights.  On the demo built with its AO (and so its bounce bake) it brightens
    leaf pixels and nothing else; the page's --no-ao file, without the attribute, is unchanged
    bit for bit."""
    import shutil

    from gpu_util import build_example

    assert np.array_equal(_image(page, 0.0, bounce=True), _image(page, 0.0, bounce=False))
    d = page["dir"]
    src = build_example(d / "ao", preset="demo", leaf_size=64, extra=("--ao-rays", "8"))
    glb = d / "demo_ao.glb"
    shutil.copyfile(src, glb)
    drv = page["driver"]
    try:
        info = open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{glb.name}")
        assert "error" not in info, info
        on, off = _image(page, 0.0, bounce=True), _image(page, 0.0, bounce=False)
        empty = _image(page, 0.0, tree=False)
        tree = np.abs(off - empty).max(axis=2) > 4 / 255
        gain = (on - off).mean(axis=2)
        assert gain.min() > -1 / 255                  # it only adds light
        changed = np.abs(on - off).max(axis=2) > 1.5 / 255
        assert (changed & ~tree).mean() < 0.002, "the bounce changed pixels off the tree"
        lit = gain > 0.5 / 255                        # one 8-bit step or more
        print("bounce: share of the tree's pixels brighter", lit.sum() / tree.sum(),
              "mean gain there", gain[lit].mean() * 255, "/255")
        assert lit.sum() > 0.2 * tree.sum(), "no visible light between leaves"
    finally:   # leave the page as the other tests expect it
        open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{page['glb'].name}")


def test_browser_wind_equals_numpy_oracle(page):
    ref = oracle(page["glb"])
    h = ref["height"]
    worst = {}
    for ti, t in enumerate(TIMES):
        got = page["driver"].execute_script("return window.vegbake.windPositions(arguments[0]);", t)
        names = sorted(m["name"] for m in got)
        assert names == ["bark", "leaves"]
        for m in got:
            pos = np.asarray(m["positions"], np.float64).reshape(-1, 3)
            want = ref[m["name"]]["anim"][ti]
            assert pos.shape == want.shape
            assert np.allclose(m["matrixWorld"], np.eye(4).reshape(-1))
            err = np.linalg.norm(pos - want, axis=1).max() / h
            worst[m["name"]] = max(worst.get(m["name"], 0.0), err)
            # a vacuous pass is no pass: the wind moved the vertices
            moved = np.linalg.norm(want - ref[m["name"]]["rest"], axis=1).max() / h
            assert moved > 1e-3
    print("browser wind error / height:", worst)
    for name, err in worst.items():
        assert err <= TOLERANCE, f"{name}: browser wind differs from the oracle by {err:.3g} of the height"


def test_sliders_drive_the_wind(page):
    """The demo's strength slider at 0 stops the tree; the direction slider changes the wind."""
    drv = page["driver"]
    ref = oracle(page["glb"])
    slide = """const [id, v] = arguments; const el = document.getElementById(id);
               el.value = v; el.dispatchEvent(new Event('input')); return el.value;"""
    base = {m["name"]: np.asarray(m["positions"]).reshape(-1, 3) for m in
            drv.execute_script("return window.vegbake.windPositions(arguments[0]);", TIMES[1])}
    try:
        drv.execute_script(slide, "strength", "0")
        still = drv.execute_script("return window.vegbake.windPositions(arguments[0]);", TIMES[1])
        for m in still:
            pos = np.asarray(m["positions"]).reshape(-1, 3)
            assert np.abs(pos - ref[m["name"]]["rest"]).max() <= 1e-6 * ref["height"]
        drv.execute_script(slide, "strength", "1")
        drv.execute_script(slide, "direction", "90")
        turned = drv.execute_script("return window.vegbake.windPositions(arguments[0]);", TIMES[1])
        for m in turned:
            diff = np.abs(np.asarray(m["positions"]).reshape(-1, 3) - base[m["name"]]).max()
            assert diff > 1e-3 * ref["height"], m["name"]
    finally:
        drv.execute_script(slide, "strength", "1")
        drv.execute_script(slide, "direction", "0")


@requires(has_node_module("@gltf-transform/cli"), "@gltf-transform/cli is needed (npm ci)")
def test_browser_animates_a_meshopt_file_from_gltf_transform(page):
    """The asset-pipeline path: glTF-Transform `meshopt` (quantised POSITION, moved pivots,
    windSpace, EXT_meshopt_compression) -> GLTFLoader + MeshoptDecoder -> vegbake-three."""
    import subprocess

    from consumers import node

    d = page["dir"]
    out = d / "demo.meshopt.glb"
    subprocess.run([node(), str(ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"), "meshopt",
                    str(page["glb"]), str(out), "--config",
                    str(ROOT / "js/gltf-transform/gltf-transform.config.mjs")],
                   check=True, capture_output=True, timeout=120)
    drv = page["driver"]
    try:
        info = open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{out.name}")
        assert "error" not in info, info
        ref = oracle(out)            # vegbake's reader: positions in the tree's metres (windSpace)
        got = drv.execute_script("return window.vegbake.windPositions(arguments[0]);", TIMES[1])
        for m in got:
            local = np.asarray(m["positions"], np.float64).reshape(-1, 3)
            world = np.asarray(m["matrixWorld"]).reshape(4, 4).T   # three's column-major
            assert not np.allclose(world, np.eye(4))                # quantize moved POSITION
            pos = local @ world[:3, :3].T + world[:3, 3]
            want = ref[m["name"]]["anim"][1]
            err = np.linalg.norm(pos - want, axis=1).max() / ref["height"]
            assert err <= TOLERANCE, f"{m['name']}: {err:.3g} of the height"
    finally:   # leave the page as the other tests expect it
        open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{page['glb'].name}")


def test_browser_animates_a_compact_file_like_the_oracle(page):
    """--compact: 16-bit rows and weights, and the curve offsets as normalised SHORT codes of
    C / curveScale, which vegbake-three.js scales back to metres (a curved preset: demo).  The
    browser reads a compact file's noise from its PNG at 8 bits (vegbake-three.js warns), so
    the oracle here takes the noise at 8 bits too."""
    import subprocess
    import sys

    d = page["dir"]
    out = d / "demo.compact.glb"
    subprocess.run([sys.executable, "-m", "vegbake", "build", str(d / "demo.obj"), "-o", str(out),
                    "--leaf-size", "64", "--no-ao", "--compact", "-q"], check=True, timeout=600)
    drv = page["driver"]
    try:
        info = open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{out.name}")
        assert "error" not in info, info
        got = drv.execute_script("return window.vegbake.windPositions(arguments[0]);", TIMES[1])
        assert sorted(m["name"] for m in got) == ["bark", "leaves"]
        ref = _oracle_8bit_noise(out, curve=True)
        straight = _oracle_8bit_noise(out, curve=False)
        h = ref["height"]
        for m in got:
            pos = np.asarray(m["positions"], np.float64).reshape(-1, 3)
            err = np.linalg.norm(pos - ref[m["name"]], axis=1).max() / h
            off = np.linalg.norm(pos - straight[m["name"]], axis=1).max() / h
            print(m["name"], "compact browser wind error / height:", err, "without offsets:", off)
            assert err <= TOLERANCE, f"{m['name']}: {err:.3g} of the height"
            assert off > 2 * TOLERANCE                    # the offsets are there to be decoded
    finally:   # leave the page as the other tests expect it
        open_page(drv, f"{page['url']}?still&zoom=3&glb=/__tree__/{page['glb'].name}")


def _oracle_8bit_noise(glb, curve=True):
    """The oracle of ``glb`` at TIMES[1] with the noise at the 8 bits a browser decodes its
    16-bit PNG to (the high byte); ``curve=False`` leaves the curve offsets out."""
    from vegbake.viewer.gltf import load_scene
    from vegbake.wind import animate
    from vegbake.wind.params import WindParams

    scene = load_scene(glb)
    w = scene.wind
    code = np.round((np.asarray(w.noise, np.float64) + 1.0) / 2.0 * 65535.0).astype(np.int64)
    noise = (code >> 8) / 255.0 * 2.0 - 1.0
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    out = {"height": scene.height}
    for prim in scene.primitives:
        c = prim.curve.transpose(0, 2, 1) if curve else None
        if prim.pivots is not None:
            out["leaves"] = animate.animate_leaves(prim.positions, prim.normals, prim.weights,
                                                   prim.rows, prim.pivots, packed, noise,
                                                   params, TIMES[1], w.levels, c)[0]
        else:
            out["bark"] = animate.animate_bark(prim.positions, prim.weights, prim.rows, packed,
                                               noise, params, TIMES[1], w.levels, c)
    return out
