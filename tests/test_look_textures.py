"""The look is measured, not assumed (issue #19, item 2).

Six ez-tree presets with their own textures (``tools/eztree/generate.mjs --textures``: OBJ +
MTL with ez-tree's bark colour/normal/roughness JPEGs and leaf PNGs) are rendered in headless
Chromium twice (tests/look.py, tests/web/look.html): as three.js's own OBJLoader + MTLLoader
shows the input (no wind) and as vegbake's output through js/three/vegbake-three.js at t = 0
with translucency off, with one camera and one light (both with the input's own leaf normals,
``KEEP``).  The mean colour of the tree's pixels
must agree within CIEDE2000 2 and the coverage within 2 %.  Builds use ``--no-ao``: the AO
bake darkens on purpose (the input has none to compare with).

Set ``VEGBAKE_LOOK_OUT=DIR`` to keep the frames (``NAME_look.png``: input left, output right)
and ``look.json`` with every figure.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from consumers import BROWSER_WHY, bpy_python, browser_ok, chromium, node, requires, serve

#: The input's own leaf normals, as three.js draws the input with them: by default a build
#: gives ez-tree's crossed quads (whose second quad's normal lies in its plane) the card's own
#: normal, which changes the lit colour by up to CIEDE2000 4.7 (tests/test_cards.py); this
#: test compares textures, materials and coverage, so both sides keep the file's normals.
KEEP = ("--keep-leaf-normals",)
PRESETS = ("Oak Small", "Ash Small", "Aspen Small", "Pine Small", "Bush 1", "Bush 3")
#: glTF input: the OBJ + MTL converted by Blender 4.2's own OBJ importer and glTF exporter
#: (one tree: the conversion and a second render cost about 20 s; Aspen Small measured 0.30 /
#: -0.10 % too)
GLTF_PRESETS = ("Oak Small",)
_BLENDER = """
import sys, bpy
src, dst = sys.argv[sys.argv.index("--") + 1:][:2]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.obj_import(filepath=src)
bpy.ops.export_scene.gltf(filepath=dst, export_format="GLTF_SEPARATE", export_yup=True)
import os
sys.stdout.flush()
os._exit(0)  # bpy 4.2 as a module can crash in its own teardown (tools/blender/roundtrip.py)
"""

pytestmark = requires(browser_ok() and node() is not None, BROWSER_WHY + " (and node)")


@pytest.fixture(scope="module")
def look_driver():
    """One headless Chromium (320 x 320) for the module's three fixtures: each frame pair loads
    tests/web/look.html afresh (tests/look.py), so they share no page state."""
    driver = chromium("320,320")
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def looks(tmp_path_factory, look_driver):
    from clirun import run_cli
    from corpus import generate
    from look import look_metrics, render_pair

    d = tmp_path_factory.mktemp("look")
    trees = generate(d, presets=PRESETS, seeds=[1], textures=True)
    for t in trees:
        code, _, err = run_cli(["build", str(t.obj), "-o", str(t.obj.with_suffix(".glb")),
                                "--no-ao", "--leaf-size", "64", "--noise-size", "32", "-q", *KEEP])
        assert code == 0, err
    server, url = serve(d)
    driver = look_driver
    out = {}
    keep = os.environ.get("VEGBAKE_LOOK_OUT")
    try:
        for t in trees:
            ref, img = render_pair(driver, url, {"obj": t.obj.name,
                                                 "mtl": t.obj.with_suffix(".mtl").name},
                                   t.obj.with_suffix(".glb").name)
            out[t.name] = look_metrics(ref, img)
            if keep:
                _save(Path(keep), t.name, ref, img)
    finally:
        server.shutdown()
    if keep:
        (Path(keep) / "look.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


_BLENDER_FBX = """
import sys, os, bpy
args = sys.argv[sys.argv.index("--") + 1:]
for src, dst in zip(args[0::2], args[1::2]):  # one Blender for every tree
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.obj_import(filepath=src)
    bpy.ops.export_scene.fbx(filepath=dst, path_mode="RELATIVE")
sys.stdout.flush()
os._exit(0)
"""


@pytest.fixture(scope="module")
def fbx_looks(tmp_path_factory, look_driver):
    """Every look preset's OBJ + MTL exported as FBX by Blender 4.2 (binary FBX 7.4,
    centimetres, the textures by relative path), the input drawn by three.js's FBXLoader (which
    ignores the unit scale: both frames are framed on their own box, the same view of the same
    shape); ``{tree: {"phong": metrics, "no_specular": metrics}}``."""
    import subprocess

    from clirun import run_cli
    from corpus import generate
    from look import look_metrics, render_pair

    bpy = bpy_python()
    if bpy is None:
        pytest.skip("the bpy 4.2 venv (make bpy) converts the OBJ to FBX")
    import importlib.util

    if importlib.util.find_spec("vegbake.io.fbx_materials") is None:
        pytest.skip("the FBX reader hands no materials yet (vegbake/io/fbx_materials.py)")
    d = tmp_path_factory.mktemp("look_fbx")
    trees = generate(d, presets=PRESETS, seeds=[1], textures=True)
    pairs = [str(p) for t in trees for p in (t.obj, t.obj.with_suffix(".fbx"))]
    subprocess.run([bpy, "-c", _BLENDER_FBX, "--", *pairs], check=True, capture_output=True,
                   timeout=600)
    for t in trees:
        code, _, err = run_cli(["build", str(t.obj.with_suffix(".fbx")), "-o",
                                str(d / f"{t.name}_fbx.glb"), "--no-ao", "--leaf-size", "64",
                                "--noise-size", "32", "-q", *KEEP])
        assert code == 0, err
    server, url = serve(d)
    driver = look_driver
    out = {}
    keep = os.environ.get("VEGBAKE_LOOK_OUT")
    try:
        for t in trees:
            out[t.name] = {}
            img = None   # the output, framed on its own box, is the same frame for both keys
            for key, extra in (("phong", {}), ("no_specular", {"noSpecular": True})):
                ref, frame = render_pair(driver, url, {"fbx": t.obj.with_suffix(".fbx").name,
                                                       **extra}, f"{t.name}_fbx.glb",
                                         output_files={"frame": "own"}, output=img is None)
                img = frame if img is None else img
                out[t.name][key] = look_metrics(ref, img)
                if keep:
                    _save(Path(keep), f"{t.name}_fbx_{key}", ref, img)
    finally:
        server.shutdown()
    if keep:
        (Path(keep) / "look_fbx.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


@pytest.fixture(scope="module")
def gltf_looks(tmp_path_factory, look_driver):
    import subprocess

    from clirun import run_cli
    from corpus import generate
    from look import look_metrics, render_pair

    bpy = bpy_python()
    if bpy is None:
        pytest.skip("the bpy 4.2 venv (make bpy) converts the OBJ to glTF")
    d = tmp_path_factory.mktemp("look_gltf")
    trees = generate(d / "obj", presets=GLTF_PRESETS, seeds=[1], textures=True)
    for t in trees:
        dst = d / f"{t.name}.gltf"
        subprocess.run([bpy, "-c", _BLENDER, "--", str(t.obj), str(dst)], check=True,
                       capture_output=True, timeout=300)
        code, _, err = run_cli(["build", str(dst), "-o", str(d / f"{t.name}.glb"), "--no-ao",
                                "--leaf-size", "64", "--noise-size", "32", "-q", *KEEP])
        assert code == 0, err
    server, url = serve(d)
    driver = look_driver
    out = {}
    keep = os.environ.get("VEGBAKE_LOOK_OUT")
    try:
        for t in trees:
            ref, img = render_pair(driver, url, {"gltf": f"{t.name}.gltf"}, f"{t.name}.glb")
            out[t.name] = look_metrics(ref, img)
            if keep:
                _save(Path(keep), t.name + "_gltf", ref, img)
    finally:
        server.shutdown()
    if keep:
        (Path(keep) / "look_gltf.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


def _save(d: Path, name: str, ref, img):
    import numpy as np
    from PIL import Image

    d.mkdir(parents=True, exist_ok=True)
    h, w = ref.shape[:2]
    bg = np.zeros((h, w, 4), np.uint8)
    bg[..., 2], bg[..., 3] = 60, 255
    strip = Image.new("RGBA", (2 * w, h))
    for i, x in enumerate((ref, img)):
        strip.paste(Image.alpha_composite(Image.fromarray(bg), Image.fromarray(x)), (i * w, 0))
    strip.save(d / f"{name}_look.png")


@pytest.mark.parametrize("preset", PRESETS)
def test_output_looks_like_the_input_in_three(looks, preset):
    name = preset.lower().replace(" ", "_") + "_s1"
    m = looks[name]
    assert m["coverage_input"] > 2000, m  # the input was drawn (textures loaded)
    assert m["delta_e00"] <= 2.0, m
    assert abs(m["coverage_rel"]) <= 0.02, m


@pytest.mark.parametrize("preset", GLTF_PRESETS)
def test_gltf_input_looks_the_same_in_three(gltf_looks, preset):
    """The same trees as glTF (Blender's export), through three.js's GLTFLoader."""
    name = preset.lower().replace(" ", "_") + "_s1"
    m = gltf_looks[name]
    assert m["coverage_input"] > 2000, m
    assert m["delta_e00"] <= 2.0, m
    assert abs(m["coverage_rel"]) <= 0.02, m


@pytest.mark.parametrize("preset", PRESETS)
def test_fbx_input_keeps_its_textures_in_three(fbx_looks, preset):
    """The FBX's colour maps and cutouts are kept: coverage within 2 % and, with the exporter's
    Phong highlight off in the reference (vegbake writes no KHR_materials_specular; Blender's
    FBX carries specular 0.5, white, which FBXLoader draws as highlights), mean colour within
    ΔE00 2.  The figure with the highlight is reported in docs/accuracy.md."""
    looks = fbx_looks[preset.lower().replace(" ", "_") + "_s1"]
    m = looks["no_specular"]
    assert m["coverage_input"] > 2000, m
    assert abs(m["coverage_rel"]) <= 0.02, m
    assert m["delta_e00"] <= 2.0, m
    assert abs(looks["phong"]["coverage_rel"]) <= 0.02
