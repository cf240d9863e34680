"""glTF-Transform round trip: the repo's extension module (js/gltf-transform/) keeps VEGBAKE_wind
and VEGBAKE_leaf through copy/prune/dedup/weld/quantize/meshopt/optimize of the real CLI, and
the wind of each transformed file equals the numpy oracle of the original to 1e-4 of the height
(the Node script js/gltf-transform/test/roundtrip.mjs does the check; this runs it in CI)."""

from __future__ import annotations

import json
import subprocess

import pytest

from consumers import (ROOT, TOLERANCE, example_tree, has_node_module, node, oracle, oracle_json,
                       requires)

pytestmark = requires(bool(node() and has_node_module("@gltf-transform/cli")),
                      "node and @gltf-transform/cli are needed (npm ci)")
COMMANDS = ["copy", "prune", "dedup", "weld", "quantize", "meshopt", "optimize"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("gltf_transform")
    glb = example_tree(d)
    ref = oracle_json(oracle(glb), d / "oracle.json")
    proc = subprocess.run([node(), str(ROOT / "js/gltf-transform/test/roundtrip.mjs"), str(glb),
                           str(ref), str(d), *COMMANDS], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert proc.stdout.strip(), proc.stderr[-3000:]
    return json.loads(proc.stdout), proc


def test_js_wind_equals_oracle_on_the_original(report):
    rep, _ = report
    orig = rep["original"]
    assert orig["failures"] == []
    for name in ("bark", "leaves"):
        e = orig["errors"][name]
        assert e["unmatched"] == 0 and e["maxRestError"] == 0.0
        assert e["maxPositionError"] <= 1e-6, e   # same maths, float64 both sides


@pytest.mark.parametrize("command", COMMANDS)
def test_transform_keeps_the_wind(report, command):
    rep, proc = report
    r = rep[command]
    assert r["failures"] == [], (r, proc.stderr[-2000:])
    assert r["windExtension"] and r["branchTexture"] and r["noiseTexture"]
    assert r["leafExtension"] == 1 and r["leafTextures"] >= 5
    for name in ("bark", "leaves"):
        e = r["errors"][name]
        assert e["unmatched"] == 0
        assert e["maxPositionError"] <= TOLERANCE, (command, name, e)


def test_quantize_moves_the_pivot_with_position(report):
    rep, _ = report
    for command in ("quantize", "meshopt"):
        space = rep[command]["windSpace"]
        assert space is not None and abs(space[0] - 1) > 0.1   # POSITION really moved
    assert rep["copy"]["windSpace"] is None
    assert rep["meshopt"]["bytes"] < rep["copy"]["bytes"]   # the geometry really was compressed
