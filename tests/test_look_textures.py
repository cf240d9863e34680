"""The look is measured, not assumed (issue #19, item 2).

Six ez-tree presets with their own textures (``tools/eztree/generate.mjs --textures``: OBJ +
MTL with ez-tree's bark colour/normal/roughness JPEGs and leaf PNGs) are rendered in headless
Chromium twice (tests/look.py, tests/web/look.html): as three.js's own OBJLoader + MTLLoader
shows the input (no wind) and as vegbake's output through js/three/vegbake-three.js at t = 0
with translucency off, with one camera and one light.  The mean colour of the tree's pixels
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

from consumers import BROWSER_WHY, browser_ok, chromium, node, requires, serve

PRESETS = ("Oak Small", "Ash Small", "Aspen Small", "Pine Small", "Bush 1", "Bush 3")

pytestmark = requires(browser_ok() and node() is not None, BROWSER_WHY + " (and node)")


@pytest.fixture(scope="module")
def looks(tmp_path_factory):
    from clirun import run_cli
    from corpus import generate
    from look import look_metrics, render_pair

    d = tmp_path_factory.mktemp("look")
    trees = generate(d, presets=PRESETS, seeds=[1], textures=True)
    for t in trees:
        code, _, err = run_cli(["build", str(t.obj), "-o", str(t.obj.with_suffix(".glb")),
                                "--no-ao", "--leaf-size", "64", "--noise-size", "32", "-q"])
        assert code == 0, err
    server, url = serve(d)
    driver = chromium("320,320")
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
        driver.quit()
        server.shutdown()
    if keep:
        (Path(keep) / "look.json").write_text(json.dumps(out, indent=1) + "\n")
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
