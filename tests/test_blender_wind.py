"""Blender playback (#24): `vegbake blender tree.glb -o tree.blend` and the vegbake_wind add-on.

The .blend is opened by Blender 4.2 (PyPI bpy) and its depsgraph evaluated at 5 frames with
different strengths, directions and time offsets; so is a scene in which the glb was imported
by Blender's own importer and the add-on's operator run on it.  Every vertex, bark and leaves,
is compared with the numpy oracle (vegbake/wind/animate.py) of the file: <= 1e-4 of the tree
height.  One Blender process evaluates both (tools/blender/wind_eval.py).
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from consumers import ROOT, TOLERANCE, bpy_python, example_tree, oracle_at, requires
from vegbake.wind import animate

EVAL = ROOT / "tools/blender/wind_eval.py"
ADDON = ROOT / "vegbake/blender"
#: (frame, strength, direction in degrees, time offset in s): five frames, several winds.
CASES = [(1, 1.0, 0.0, 0.0), (18, 3.0, 37.0, 0.0), (75, 0.5, -120.0, 2.5),
         (140, 6.0, 200.0, 0.0), (250, 10.0, 90.0, 0.0)]
NEEDS_BPY = requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")


def _vegbake(*args, env=None):
    return subprocess.run([sys.executable, "-m", "vegbake", *map(str, args)],
                          capture_output=True, text=True, timeout=600, env=env)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return example_tree(tmp_path_factory.mktemp("blender_wind"))


@NEEDS_BPY
def test_blend_and_addon_play_the_oracles_wind(tree, tmp_path):
    blend = tmp_path / "small.blend"
    t0 = time.perf_counter()
    proc = _vegbake("blender", tree, "-o", blend, "--json", "--strength", "2.5", "--direction", "45")
    command_s = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert blend.is_file() and report["blender"].startswith("4.2")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temp left
    spec_bad = tmp_path / "not_a_tree.glb"
    spec_bad.write_text('{"asset": {"version": "2.0"}}')
    addon = tmp_path / "vegbake_wind.zip"       # the add-on as artists install it
    assert _vegbake("blender", "--addon", addon, "-q").returncode == 0
    spec = tmp_path / "cases.json"
    spec.write_text(json.dumps({
        "blend": str(blend), "glb": str(tree), "addon": str(ADDON), "zip": str(addon),
        "bad": str(spec_bad),
        "cases": [{"frame": f, "strength": s, "direction": d, "time_offset": o}
                  for f, s, d, o in CASES]}))
    out = tmp_path / "eval.npz"
    t0 = time.perf_counter()
    scripts = tmp_path / "user_scripts"
    env = {**os.environ, "BLENDER_USER_SCRIPTS": str(scripts)}
    ev = subprocess.run([bpy_python(), str(EVAL), str(spec), str(out)], capture_output=True,
                        text=True, timeout=600, env=env)
    eval_s = time.perf_counter() - t0
    assert ev.returncode == 0 and out.is_file(), ev.stdout[-2000:] + ev.stderr[-2000:]
    got = np.load(out)
    scene, at, rest, leaf = oracle_at(tree)
    h = scene.height
    assert report["vertices"] == len(rest) and report["leaf_vertices"] == int(leaf.sum())
    # the .blend holds the rest pose (Blender Z-up) of the file's vertices, in glTF order
    rb = got["rest_blend"]
    assert np.abs(np.stack([rb[:, 0], rb[:, 2], -rb[:, 1]], 1) - rest).max() <= 1e-6 * h
    assert bool(got["remembered"]) and "FINISHED" in str(got["operator"])
    # the operator ran from the installed zip, and --strength/--direction reached the .blend
    assert str(got["addon_file"]).startswith(str(scripts)), str(got["addon_file"])
    np.testing.assert_allclose(got["saved_inputs"], [2.5, 45.0], rtol=1e-6)
    # imported without the add-on: a wrong file is one error line and no modifier, the glb works
    assert bool(got["unremembered"]) and not bool(got["bad_modifier"])
    bad = str(got["bad_result"])
    assert bad.startswith("RuntimeError") and str(spec_bad) in bad and "not a vegbake file" in bad, bad
    assert "FINISHED" in str(got["picked_result"])
    f, s0, d0, o0 = CASES[0]
    assert np.abs(got["picked_0"] - at(f / float(got["fps"]) + o0, s0, d0)).max() <= TOLERANCE * h
    fps = float(got["fps"])
    lines = []
    for source in ("blend", "addon"):
        for i, (frame, strength, direction, offset) in enumerate(CASES):
            t = frame / fps + offset
            ref = at(t, strength, direction)
            pos = got[f"{source}_{i}"]
            err = np.abs(pos - ref).max(axis=1) / h
            moved = np.abs(ref - rest).max() / h
            lines.append(f"{source} frame {frame} s={strength} dir={direction}: bark "
                         f"{err[~leaf].max():.2e} leaves {err[leaf].max():.2e} (moved {moved:.3f})")
            assert err.max() <= TOLERANCE, lines[-1]
            assert moved > 100 * TOLERANCE        # the wind moves the tree: the test can fail
            # strength and direction reach the graph: another wind is far from what Blender drew
            other = at(t, strength, direction + 90.0)
            assert np.abs(pos - other).max() / h > 10 * TOLERANCE
            if source == "blend":
                # the leaves' shading normals turn with them: Blender's corner normals of the
                # moved mesh against the oracle's rotated normals (floor at rest: 0.002 deg,
                # the custom normals' encoding; measured up to 0.008 deg at strength 10)
                _, ref_n = at(t, strength, direction, normals=True)
                corner = got["corner_vertex"]
                on_leaf = leaf[corner]
                want = ref_n[corner[on_leaf]]
                want /= np.linalg.norm(want, axis=1)[:, None]
                have = got[f"blend_{i}_normals"][on_leaf]
                have /= np.linalg.norm(have, axis=1)[:, None]
                angle = np.degrees(np.arccos(np.clip((want * have).sum(1), -1.0, 1.0)))
                lines[-1] += f", leaf normals {angle.max():.4f} deg"
                assert angle.max() <= 0.05, lines[-1]
    print(f"\nvegbake blender {command_s:.1f} s, evaluation {eval_s:.1f} s "
          f"(5 frames: {float(got['blend_seconds']):.2f} s)\n" + "\n".join(lines))


def _glb_json(path: Path) -> dict:
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    return json.loads(raw[20:20 + n])


def _rewrite_glb(src: Path, dst: Path, edit):
    """A copy of a glb with its JSON chunk changed by ``edit(doc)`` (the BIN chunk kept)."""
    raw = src.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + n])
    edit(doc)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    rest = raw[20 + n:]
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    dst.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    return dst


def _no_noise_values(doc):
    del doc["extensions"]["VEGBAKE_wind"]["noiseTexture"]["values"]


def _no_extension(doc):
    del doc["extensions"]["VEGBAKE_wind"]


def _window(doc):
    doc["extensions"]["VEGBAKE_wind"]["windSpace"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]


@pytest.mark.parametrize("case, needle", [
    ("text", "not a glTF file"), ("truncated", "damaged GLB"), ("plain", "not a vegbake file"),
    ("compact", "--compact"), ("quantized", "quantize"), ("missing", "cannot read")])
def test_bad_input_is_one_line_and_no_blend(tree, tmp_path, case, needle):
    """A file Blender's wind cannot use: one line naming the file, the problem and the fix;
    exit 2; no .blend and no temporary file; no traceback (checked before Blender starts)."""
    src = tmp_path / f"{case}.glb"
    if case == "text":
        src.write_text("v 0 0 0\n")
    elif case == "truncated":
        src.write_bytes(tree.read_bytes()[:200])
    elif case == "plain":
        _rewrite_glb(tree, src, _no_extension)
    elif case == "compact":
        _rewrite_glb(tree, src, _no_noise_values)
    elif case == "quantized":
        _rewrite_glb(tree, src, _window)
    out = tmp_path / "out" / "t.blend"
    out.parent.mkdir()
    proc = _vegbake("blender", src, "-o", out)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(src) in lines[0] and needle in lines[0] and ";" in lines[0], lines[0]
    assert list(out.parent.iterdir()) == []


def test_no_blender_is_one_line(tree, tmp_path):
    env = {"PATH": "/nonexistent", "HOME": str(tmp_path), "VEGBAKE_BPY": str(tmp_path / "none"),
           "PYTHONPATH": str(ROOT)}
    proc = _vegbake("blender", tree, "-o", tmp_path / "t.blend", env=env)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "Blender >= 4.2" in proc.stderr and "VEGBAKE_BPY" in proc.stderr
    assert not (tmp_path / "t.blend").exists()


def test_addon_zip_is_the_package_and_deterministic(tmp_path):
    import zipfile

    a, b = tmp_path / "a.zip", tmp_path / "b.zip"
    for z in (a, b):
        assert _vegbake("blender", "--addon", z, "-q").returncode == 0
    assert a.read_bytes() == b.read_bytes()
    names = zipfile.ZipFile(a).namelist()
    assert "vegbake_wind/__init__.py" in names and "vegbake_wind/graph.py" in names
    assert sorted(names) == sorted(f"vegbake_wind/{p.name}" for p in (ADDON / "vegbake_wind").glob("*.py"))


def test_graph_constants_are_the_oracles_and_the_single_sources():
    """The add-on cannot import vegbake inside Blender: the constants its graph is built from
    (vegbake_wind/maths.py) are held to the numpy oracle's and to the shaders' one source,
    vegbake/shaders/source/wind.vsl, from which WGSL, GLSL and HLSL are generated."""
    import math
    import re

    from vegbake.blender.vegbake_wind import maths

    assert maths.BEND_TERMS == animate.BEND_TERMS and maths.BEND_LIMIT == animate.BEND_LIMIT
    x = np.array([0.0, 0.5e-4, 0.99e-4, 1.01e-4, 0.3])
    sinc = np.where(np.abs(x) < maths.SINC_SMALL, 1 - x * x / 6, np.sin(x) / np.where(x == 0, 1, x))
    np.testing.assert_array_equal(sinc, animate._sinc(x))
    vsl = (ROOT / "vegbake/shaders/source/wind.vsl").read_text()

    def found(pattern):
        m = re.search(pattern, vsl)
        assert m, pattern
        return m

    limit = float(found(r"WIND_BEND_LIMIT\s*=\s*([0-9.]+)").group(1))
    assert abs(limit - maths.BEND_LIMIT) < 2e-7            # pi/2 in float32
    assert float(found(r"abs\(x\) < ([0-9.e-]+) \?").group(1)) == maths.SINC_SMALL
    assert float(found(r"1\.0 / ([0-9.]+);\s*// 1 / 11!").group(1)) == math.factorial(maths.BEND_TERMS - 1)
    assert float(found(r"max\(mag, ([0-9.e-]+)\)").group(1)) == maths.TINY
    assert float(found(r"max\(wind\.level_length\[k\], ([0-9.e-]+)\)").group(1)) == maths.MIN_LENGTH
    assert float(found(r"phase \+ ([0-9.]+) \* float\(k\)").group(1)) == maths.LEVEL_STEP
    assert float(found(r"phi \+ ([0-9.]+)\)\)").group(1)) == maths.FLUTTER_V


@NEEDS_BPY
def test_lod_file_shows_level_0_swaying(measured_chain, tmp_path):
    """A --lods file (the default, measured chain: conftest.py's session build, which
    test_blender.py uses too): Blender's importer shows every MSFT_lod level on top of LOD 0;
    the .blend has the coarser levels hidden (viewport and render) in their own collections,
    every level with the wind modifier, and LOD 0 plays the oracle's wind."""
    glb = measured_chain["glb"]
    blend = tmp_path / "lods.blend"
    proc = _vegbake("blender", glb, "-o", blend, "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    doc = _glb_json(glb)
    (ids,) = [n["extensions"]["MSFT_lod"]["ids"] for n in doc["nodes"]
              if "MSFT_lod" in n.get("extensions", {})]
    # the levels with wind attributes get the modifier (an impostor level has none); every
    # level k >= 1 is hidden
    swaying = [k for k, i in enumerate(ids, start=1)
               if any("_VEGBAKE_WIND_ROWS" in p["attributes"]
                      for p in doc["meshes"][doc["nodes"][i]["mesh"]]["primitives"])]
    assert len(ids) >= 1 and swaying
    assert len(report["objects"]) == 1 + len(swaying) and report["lod_levels_hidden"] == len(ids)
    spec = tmp_path / "cases.json"
    cases = CASES[1::3]
    spec.write_text(json.dumps({"blend": str(blend), "glb": None, "addon": str(ADDON),
                                "cases": [{"frame": f, "strength": s, "direction": d, "time_offset": o}
                                          for f, s, d, o in cases]}))
    out = tmp_path / "eval.npz"
    ev = subprocess.run([bpy_python(), str(EVAL), str(spec), str(out)], capture_output=True,
                        text=True, timeout=600)
    assert ev.returncode == 0 and out.is_file(), ev.stdout[-2000:] + ev.stderr[-2000:]
    got = np.load(out)
    assert sorted(got["lod_levels"].tolist()) == [[k, 0, 1] for k in swaying]
    scene, at, rest, _ = oracle_at(glb)
    for i, (frame, strength, direction, offset) in enumerate(cases):
        ref = at(frame / float(got["fps"]) + offset, strength, direction)
        assert np.abs(got[f"blend_{i}"] - ref).max() / scene.height <= TOLERANCE


@pytest.mark.parametrize("args, needle", [
    ((), "no TREE given"), (("{tree}", "-o", "{tmp}/x.txt"), "must end in .blend"),
    (("{tree}", "-o", "{tmp}"), "is a directory"),
    (("{tree}", "-o", "{tmp}/dir.blend"), "is a directory"),
    (("{tree}", "-o", "{tmp}/missing/t.blend"), "folder does not exist"),
    (("{tree}", "--addon", "{tmp}/a.zip"), "takes no TREE"), (("--addon", "{tmp}/a.txt"), ".zip"),
    (("{tree}", "--strength", "11"), "11"), (("{tree}", "--direction", "400"), "400"),
    # a folder that exists but takes no new file (Linux /proc, root included): was a traceback
    (("{tree}", "-o", "/proc/t.blend"), "/proc/t.blend: cannot write"),
    (("--addon", "/proc/a.zip"), "/proc/a.zip: cannot write")])
def test_bad_options_are_one_line(tree, tmp_path, args, needle):
    (tmp_path / "dir.blend").mkdir()
    argv = [a.format(tree=tree, tmp=tmp_path) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = _vegbake("blender", *argv)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and needle in lines[0], proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@NEEDS_BPY
@pytest.mark.parametrize("when", ["before Blender", "while Blender runs"])
def test_sigterm_leaves_no_blend_and_no_blender(tree, tmp_path, when):
    """SIGTERM before Blender starts or while it runs (its process seen): exit 143, one line,
    no .blend and no temporary file, and Blender's process does not outlive the command."""
    import signal

    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "vegbake", "blender", str(tree), "-o",
                             str(out / "t.blend")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)

    def blender_running():
        ps = subprocess.run(["ps", "-ww", "-eo", "args"], capture_output=True, text=True).stdout
        return any("make_blend.py" in line and str(out) in line for line in ps.splitlines())

    if when == "before Blender":
        time.sleep(0.2)
    else:
        t0 = time.perf_counter()
        while not blender_running() and proc.poll() is None and time.perf_counter() - t0 < 60:
            time.sleep(0.05)
        time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the command finished before the signal")
    assert proc.returncode == 143 and err.strip().splitlines() == ["vegbake: interrupted (SIGTERM)"], err
    assert list(out.iterdir()) == []
    time.sleep(0.5)
    assert not blender_running()
