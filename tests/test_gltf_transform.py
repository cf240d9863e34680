"""glTF-Transform round trip: the repo's extension module (js/gltf-transform/) keeps VEGBAKE_wind
and VEGBAKE_leaf through copy/prune/dedup/weld/quantize/meshopt/optimize of the real CLI, and
the wind of each transformed file equals the numpy oracle of the original to 1e-4 of the height
(the Node script js/gltf-transform/test/roundtrip.mjs does the check; this runs it in CI)."""

from __future__ import annotations

import json
import re
import subprocess

import pytest

from clirun import run_cli
from consumers import (ROOT, TOLERANCE, example_tree, has_node_module, node, oracle, oracle_json,
                       requires)
from gpu_util import requires_gpu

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
    return json.loads(proc.stdout), proc, d


def test_js_wind_equals_oracle_on_the_original(report):
    rep, *_ = report
    orig = rep["original"]
    assert orig["failures"] == []
    for name in ("bark", "leaves"):
        e = orig["errors"][name]
        assert e["unmatched"] == 0 and e["maxRestError"] == 0.0
        assert e["maxPositionError"] <= 1e-6, e   # same maths, float64 both sides


@pytest.mark.parametrize("command", COMMANDS)
def test_transform_keeps_the_wind(report, command):
    rep, proc, _ = report
    r = rep[command]
    assert r["failures"] == [], (r, proc.stderr[-2000:])
    assert r["windExtension"] and r["branchTexture"] and r["noiseTexture"]
    assert r["leafExtension"] == 1 and r["leafTextures"] >= 5
    for name in ("bark", "leaves"):
        e = r["errors"][name]
        assert e["unmatched"] == 0
        assert e["maxPositionError"] <= TOLERANCE, (command, name, e)


def test_quantize_moves_the_pivot_with_position(report):
    rep, *_ = report
    for command in ("quantize", "meshopt"):
        space = rep[command]["windSpace"]
        assert space is not None and abs(space[0] - 1) > 0.1   # POSITION really moved
    assert rep["copy"]["windSpace"] is None
    assert rep["meshopt"]["bytes"] < rep["copy"]["bytes"]   # the geometry really was compressed


@pytest.mark.parametrize("command", ["quantize", "meshopt", "optimize"])
def test_viewer_reads_quantized_and_meshopt_files(report, command):
    """vegbake's own reader (viewer) decodes KHR_mesh_quantization / EXT_meshopt_compression
    through vegbake/io/gltf_data.py, honours windSpace, and animates like the original."""
    import numpy as np
    from scipy.spatial import cKDTree

    _, _, d = report
    orig = oracle(d / "small.glb")
    got = oracle(d / f"{command}.glb")
    h = orig["height"]
    for name in ("bark", "leaves"):
        o, g = orig[name], got[name]
        tree = cKDTree(o["rest"])
        dist, idx = tree.query(g["rest"], k=4)
        # among the 4 nearest originals, the one with the same rows
        same = (o["rows"][idx] == g["rows"][:, None, :]).all(axis=2)
        assert same.any(axis=1).all()
        j = idx[np.arange(len(idx)), same.argmax(axis=1)]
        assert np.linalg.norm(g["rest"] - o["rest"][j], axis=1).max() <= 1e-4 * h
        for a, b in zip(g["anim"], o["anim"]):
            assert np.linalg.norm(a - b[j], axis=1).max() <= TOLERANCE * h, (command, name)


def _wind_triangles(path):
    """Per wind primitive ('bark', 'leaves'): rest positions (n, 3), rows (n, 4), triangles (t, 3)
    as vegbake's reader (vegbake/io/gltf_data.py, through the viewer) decodes them."""
    import numpy as np

    from vegbake.viewer.gltf import load_scene

    out = {}
    for p in load_scene(path).primitives:
        if p.rows is not None:
            name = "leaves" if p.pivots is not None else "bark"
            out[name] = (p.positions.astype(np.float64), p.rows, p.indices.reshape(-1, 3))
    return out


def _canonical(tri):
    """(t, 9) corner positions of (t, 3, 3) triangles, each rotated (winding kept) to start at
    its smallest corner, rows sorted."""
    import numpy as np

    tri = np.asarray(tri, np.float64)
    _, rank = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    start = rank.reshape(-1, 3).argmin(axis=1)
    rot = (start[:, None] + np.arange(3)[None, :]) % 3
    flat = tri[np.arange(len(tri))[:, None], rot].reshape(len(tri), 9)
    return flat[np.lexsort(flat.T[::-1])]


@pytest.mark.parametrize("command", ["quantize", "meshopt", "optimize"])
def test_transform_keeps_every_triangle(report, command):
    """Triangles, not only vertices: each transformed vertex is mapped to its original (nearest
    with the same rows), and the index lists, mapped to those original positions, must give
    the original triangles.  (16-bit meshopt indices once decoded as packed pairs: the
    vertices matched and no triangle did.)  ``optimize`` simplifies the bark
    (--simplify-error 1e-4): there most triangles are kept and the area is kept to 1 %."""
    import numpy as np
    from scipy.spatial import cKDTree

    _, _, d = report
    orig, got = _wind_triangles(d / "small.glb"), _wind_triangles(d / f"{command}.glb")
    for name in ("bark", "leaves"):
        op, orows, otri = orig[name]
        gp, grows, gtri = got[name]
        dist, idx = cKDTree(op).query(gp, k=4)
        same = (orows[idx] == grows[:, None, :]).all(axis=2)
        assert same.any(axis=1).all()
        j = idx[np.arange(len(idx)), same.argmax(axis=1)]
        a, b = _canonical(op[otri]), _canonical(op[j[gtri]])
        if command == "optimize" and name == "bark":
            common = len({r.tobytes() for r in a} & {r.tobytes() for r in b})
            assert common >= 0.9 * len(a) and len(b) >= 0.95 * len(a), (len(a), len(b), common)

            def area(t):
                t = t.reshape(-1, 3, 3)
                return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]),
                                            axis=1).sum()
            assert abs(area(b) / area(a) - 1) < 0.01
        else:
            assert len(b) == len(a), (command, name)
            np.testing.assert_array_equal(b, a)


def test_viewer_refuses_unknown_required_extensions_in_one_line(report, tmp_path):
    import struct

    from vegbake.errors import VegbakeError
    from vegbake.viewer.gltf import load_scene

    _, _, d = report
    data = (d / "meshopt.glb").read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + jlen])
    doc.setdefault("extensionsRequired", []).append("KHR_draco_mesh_compression")
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + jlen:]
    out = tmp_path / "draco.glb"
    out.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(js) + len(rest))
                    + struct.pack("<I4s", len(js), b"JSON") + js + rest)
    with pytest.raises(VegbakeError) as exc:
        load_scene(out)
    line = exc.value.one_line()
    assert "KHR_draco_mesh_compression" in line and "\n" not in line


def test_check_reads_meshopt_files_like_the_original(report):
    """``vegbake check`` reads through the same decoder: on the meshopt file (16-bit indices)
    it reports the original's figures and verdicts, to meshopt's quantisation (it once said
    "stretch 100 %" or raised IndexError)."""
    from clirun import run_cli

    _, _, d = report
    lines, codes = {}, {}
    for name in ("small", "meshopt"):
        code, out, err = run_cli(["check", str(d / f"{name}.glb")])
        codes[name] = code
        lines[name] = [ln.split(":", 1)[1] for ln in out.splitlines() if ln.strip()]
    assert codes["small"] == 0, lines["small"]
    assert len(lines["meshopt"]) == len(lines["small"])
    edge = re.compile(r"worst length change ([0-9.]+) %")
    for got, want in zip(lines["meshopt"], lines["small"]):
        m, n = edge.search(got), edge.search(want)
        if m and n:
            # every bark edge's length change: meshopt quantises the curve offsets too (12-bit
            # generic attributes), and they hold each vertex's cross-section offset
            # (docs/wind.md, "Cross-sections"): 12-bit steps of a level's range move the ends
            # of the twigs' millimetre tip edges apart, so that figure is meshopt's, not the
            # decoder's; it is read (a number, a verdict) and never better than the original
            assert float(m.group(1)) >= float(n.group(1)) - 0.05, (got, want)
            assert want.endswith("-- ok"), want
            assert codes["meshopt"] == (0 if got.endswith("-- ok") else 1), got
        else:
            # the same figure of the same things (its value moves with the offsets' steps)
            assert re.split(r"[0-9]", got)[0] == re.split(r"[0-9]", want)[0], (got, want)
            assert got.endswith("-- ok") == want.endswith("-- ok"), (got, want)


@requires_gpu()
def test_view_draws_the_meshopt_file_like_the_original(report, tmp_path):
    """The viewer's picture of the meshopt file is the original's: with 16-bit meshopt indices
    decoded as packed pairs it drew no leaves and a broken trunk (118 of 12 288 pixels off by
    more than 40/255 at 128x96; now 1, the quantisation grid)."""
    import numpy as np

    from vegbake.io.images import read_image

    _, _, d = report
    shots = []
    for name in ("small", "meshopt"):
        out = tmp_path / f"{name}.png"
        code, _, err = run_cli(["view", str(d / f"{name}.glb"), "--screenshot", str(out),
                                "--size", "128x96", "--time", "1.5", "--shadow-size", "512",
                                "-q"])
        assert code == 0, err
        shots.append(read_image(out) * 255.0)
    diff = np.abs(shots[0] - shots[1]).max(axis=2)
    assert shots[0].std() > 5
    assert np.count_nonzero(diff > 40) <= 10, np.count_nonzero(diff > 40)


# ------------------------------------------------------------------ data textures (#24 item 5)
def _cli(*args):
    """The real glTF-Transform CLI with the repo's config: (exit code, stdout + stderr)."""
    proc = subprocess.run([node(), str(ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"),
                           *map(str, args), "--config",
                           str(ROOT / "js/gltf-transform/gltf-transform.config.mjs")],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    return proc.returncode, proc.stdout + proc.stderr


def _texture_refs(doc):
    """{path: texture index} of every textureInfo under VEGBAKE_wind and VEGBAKE_leaf."""
    out = {}

    def walk(v, path):
        if isinstance(v, dict):
            if isinstance(v.get("index"), int) and path.rsplit("/", 1)[-1] != "branchTableLayout":
                out[path] = v["index"]
            for k, x in v.items():
                walk(x, f"{path}/{k}")
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{path}/{i}")
    walk(doc.get("extensions", {}).get("VEGBAKE_wind", {}), "wind")
    for m in doc.get("materials", []):
        walk(m.get("extensions", {}).get("VEGBAKE_leaf", {}), "leaf")
    return out


def _is_data(path):
    import re

    return path.startswith("wind/") or re.search(r"/hl2Texture(sRGB)?($|/)", path) is not None


def _images(path):
    """{texture path: (mimeType, PNG (width, height, bit depth) or None, bytes)}, plus every
    material's baseColorTexture under 'base:<material>'."""
    import struct

    from vegbake.io.gltf_data import GltfData

    g = GltfData.open(path)
    doc = g.json
    refs = _texture_refs(doc)
    for m in doc.get("materials", []):
        bc = m.get("pbrMetallicRoughness", {}).get("baseColorTexture")
        if bc is not None:
            refs[f"base:{m.get('name')}"] = bc["index"]
    out = {}
    for key, ti in refs.items():
        img = doc["images"][doc["textures"][ti]["source"]]
        data = g.view(img["bufferView"])
        png = (struct.unpack(">II", data[16:24]) + (data[24],)
               if data[:8] == b"\x89PNG\r\n\x1a\n" else None)
        out[key] = (img.get("mimeType"), png, bytes(data))
    return out


@pytest.fixture(scope="module")
def bush_compact(tmp_path_factory):
    """The bush preset, --compact: 148 rows, so a 1024x1 branch table, and 16-bit noise with
    no float copy (the case glTF-Transform broke)."""
    return example_tree(tmp_path_factory.mktemp("bush"), "bush", extra=("--compact",))


#: label: (command, arguments).  At 128 the bark's 256x256 colour map must shrink (the command
#: acted); at 256 (the size the issue reported) nothing of colour is larger.
TEXTURE_COMMANDS = {"resize": ("resize", ["--width", "128", "--height", "128"]),
                    "optimize": ("optimize", ["--texture-size", "128"]),
                    "optimize256": ("optimize", ["--texture-size", "256"])}


@pytest.fixture(scope="module")
def texture_runs(bush_compact):
    out = {}
    for label, (name, args) in TEXTURE_COMMANDS.items():
        dst = bush_compact.with_name(f"bush.{label}.glb")
        out[label] = (dst, *_cli(name, bush_compact, dst, *args))
    return out


@pytest.mark.parametrize("command", sorted(TEXTURE_COMMANDS))
def test_texture_commands_leave_data_textures_alone(bush_compact, texture_runs, command):
    """resize and optimize --texture-size 256 (glTF-Transform's textureCompress): the branch
    table (1024x1, which they scaled to height 0 and crashed on), the noise and the HL2 maps
    keep their 16-bit PNG bytes; colour textures are still resized; no "Missing attribute
    .channels" warnings (there were 8 per command)."""
    dst, code, log = texture_runs[command]
    assert code == 0, log[-2000:]
    assert "Missing attribute" not in log, log[-2000:]
    before, after = _images(bush_compact), _images(dst)
    data = [k for k in before if _is_data(k)]
    assert {"wind/branchTexture", "wind/noiseTexture"} <= set(data)
    assert any("hl2Texture" in k for k in data)
    assert before["wind/branchTexture"][1][:2] == (1024, 1)
    for k in data:
        assert after[k][0] == "image/png", (k, after[k][0])
        assert after[k][2] == before[k][2], k                   # the same bytes
        assert after[k][1][2] == 16 or before[k][1][2] != 16, k  # still 16-bit
    limit = int(TEXTURE_COMMANDS[command][1][-1])
    colour = [k for k in before if k.startswith("base:") and max(before[k][1][:2]) > limit]
    assert colour or limit == 256
    for k in colour:
        assert max(after[k][1][:2]) <= limit, (k, after[k][1])  # the command really ran


def test_optimize_keeps_the_compact_files_wind(bush_compact, texture_runs):
    """A --compact file has no float noise: optimize re-encoding its 16-bit noise PNG to 8 bits
    moved the wind by 4.4-5.9e-4 of the height; with the noise kept the wind of the optimized
    file equals the original's oracle within the 1e-4 target (quantisation only)."""
    import numpy as np
    from scipy.spatial import cKDTree

    dst, code, log = texture_runs["optimize"]
    assert code == 0, log[-2000:]
    orig, got = oracle(bush_compact), oracle(dst)
    h = orig["height"]
    for name in ("bark", "leaves"):
        o, g = orig[name], got[name]
        _, idx = cKDTree(o["rest"]).query(g["rest"], k=4)
        same = (o["rows"][idx] == g["rows"][:, None, :]).all(axis=2)
        assert same.any(axis=1).all()
        j = idx[np.arange(len(idx)), same.argmax(axis=1)]
        for a, b in zip(g["anim"], o["anim"]):
            err = np.linalg.norm(a - b[j], axis=1).max() / h
            assert err <= TOLERANCE, (name, err)


# ------------------------------------------------------------------ a --lods file (#21)
LOD_COMMANDS = ["prune", "dedup", "quantize", "meshopt", "optimize"]


def _level_oracle(scene, k, times=(0.7, 2.3)):
    """Rest, rows and animated positions of every wind primitive of level ``k``."""
    import numpy as np

    from vegbake.wind import animate
    from vegbake.wind.params import WindParams

    w = scene.wind
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    out = {}
    for prim in scene.level(k).primitives:
        if prim.rows is None:
            continue
        name = "leaves" if prim.pivots is not None else "bark"
        curve = None if prim.curve is None else prim.curve.transpose(0, 2, 1)
        anim = []
        for t in times:
            if name == "leaves":
                p, _ = animate.animate_leaves(prim.positions, prim.normals, prim.weights,
                                              prim.rows, prim.pivots, packed, w.noise, params, t,
                                              w.levels, curve)
            else:
                p = animate.animate_bark(prim.positions, prim.weights, prim.rows, packed,
                                         w.noise, params, t, w.levels, curve)
            anim.append(p)
        out[name] = (prim.positions.astype(np.float64), prim.rows.astype(np.int64), anim)
    return out


def _transformed(glb, d, commands=LOD_COMMANDS):
    """``{command: path}``: what each glTF-Transform command (the repo's config) makes of
    ``glb``, written into ``d``."""
    cli = ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"
    config = ROOT / "js/gltf-transform/gltf-transform.config.mjs"
    out = {}
    for cmd in commands:
        dst = d / f"{cmd}.glb"
        proc = subprocess.run([node(), str(cli), cmd, str(glb), str(dst), "--config", str(config)],
                              capture_output=True, text=True, timeout=300, cwd=ROOT)
        assert proc.returncode == 0, proc.stderr[-2000:]
        out[cmd] = dst
    return out


@pytest.fixture(scope="module")
def lod_files(tmp_path_factory):
    """``small`` with a thinned 4-level chain (animated levels, leaves scaled and shared
    accessors for dedup) and what each glTF-Transform command makes of it."""
    d = tmp_path_factory.mktemp("gltf_transform_lod")
    glb = example_tree(d, extra=("--lods", "4", "--lod-chain", "halving", "--screen-height", "300", "--lod-error", "0.5",
                                 "--lod-cell", "2"))
    return glb, _transformed(glb, d)


@pytest.fixture(scope="module")
def measured_files(measured_chain, tmp_path_factory):
    """The measured (default) chain's file (conftest.py: LOD 0, the 55 % level, the octahedral
    impostor; the 30 % level left out on ``small``) through the same commands."""
    glb = measured_chain["glb"]
    return glb, _transformed(glb, tmp_path_factory.mktemp("gltf_transform_measured"))


@pytest.mark.parametrize("command", LOD_COMMANDS)
def test_lod_chain_survives_gltf_transform(lod_files, command):
    """MSFT_lod and every level are kept (prune used to delete LOD 1-3, every command dropped
    MSFT_lod), the validator reports nothing, and each level's wind read back by vegbake's
    reader equals the original level's within one 14-bit quantisation step of the tree
    (per axis; dedup shared a leaf-pivot accessor between levels and quantize mapped it once per
    level: the leaves were thrown about half a tree height)."""
    glb, files = lod_files
    _check_levels_kept(glb, files[command], command, levels=4)


@requires_gpu()
@pytest.mark.parametrize("command", LOD_COMMANDS)
def test_measured_chain_survives_gltf_transform(measured_files, command):
    """#21 "Done when" on the default chain's file: the levels, the switch heights
    (MSFT_screencoverage and the levels' switchHeightPx), VEGBAKE_impostor (its view grid,
    gains and both atlases, texel for texel) and every level's wind within one quantisation
    step are kept; the validator reports 0 errors and 0 warnings."""
    import numpy as np

    from vegbake.viewer.gltf import load_scene

    glb, files = measured_files
    a = load_scene(glb)
    assert a.lods[-1][0].impostor is not None and len(a.lods) >= 3
    _check_levels_kept(glb, files[command], command, levels=len(a.lods))
    src, doc = json.loads(_glb_json(glb)), json.loads(_glb_json(files[command]))
    for key in ("MSFT_screencoverage", "vegbake_lod"):
        assert doc["nodes"][doc["scenes"][0]["nodes"][0]]["extras"][key] == \
            src["nodes"][src["scenes"][0]["nodes"][0]]["extras"][key], key

    def ext(d):
        (e,) = [p["extensions"]["VEGBAKE_impostor"] for m in d["meshes"] for p in m["primitives"]
                if "VEGBAKE_impostor" in p.get("extensions", {})]
        return {k: v for k, v in e.items() if not k.endswith("Texture")}
    assert ext(doc) == ext(src)
    ia, ib = _impostor(glb), _impostor(files[command])
    for name in ("color", "normal_depth"):
        np.testing.assert_array_equal(getattr(ib, name), getattr(ia, name), err_msg=name)
    np.testing.assert_array_equal(ib.level_gain, ia.level_gain)
    # the impostor's fallback cards (static here: no wind) stay where they were
    from scipy.spatial import cKDTree

    b = load_scene(files[command])
    pa, pb = a.lods[-1][0].positions, b.lods[-1][0].positions
    lo, hi = a.bounds
    _, j = cKDTree(pa).query(pb)
    assert np.abs(pb - pa[j]).max() <= float(np.max(hi - lo)) / (2 ** 14 - 1)
    # the viewer draws the octahedral quad from the cards' bands; optimize's simplify merges
    # the bands (28 -> fewer vertices) and the viewer then draws the fallback cards
    assert (b.lods[-1][0].impostor is not None) == (command != "optimize"), len(pb)


def _impostor(path):
    """The file's VEGBAKE_impostor as the viewer decodes it (whatever the cards became)."""
    from vegbake.viewer.gltf_reader import _Reader
    from vegbake.viewer.impostor import read_impostor

    r = _Reader(path)
    (e,) = [p.extensions["VEGBAKE_impostor"] for m in r.g.meshes for p in m.primitives
            if "VEGBAKE_impostor" in (p.extensions or {})]
    return read_impostor(e, r.image)


def _check_levels_kept(glb, path, command, *, levels):
    """``path`` (``glb`` after ``command``): the validator reports nothing, MSFT_lod and
    ``levels`` levels with the same switch heights, every level's rest and wind (two times)
    within one 14-bit quantisation step of the tree per axis, matched by wind rows."""
    import numpy as np
    from scipy.spatial import cKDTree

    from validator import problems, validate
    from vegbake.viewer.gltf import load_scene

    report = validate(path)[0]
    assert report["issues"]["numErrors"] == 0 and not problems(report), problems(report)
    assert report["issues"]["numWarnings"] == 0, problems(report)
    doc = json.loads(_glb_json(path))
    ids = doc["nodes"][doc["scenes"][0]["nodes"][0]]["extensions"]["MSFT_lod"]["ids"]
    assert len(ids) == levels - 1 and "MSFT_lod" in doc["extensionsUsed"]
    a, b = load_scene(glb), load_scene(path)
    assert len(b.lods) == levels and b.lod_heights == a.lod_heights
    lo, hi = a.bounds
    step = float(np.max(hi - lo)) / (2 ** 14 - 1)       # quantize's default POSITION bits
    for k in range(levels):
        ref, got = _level_oracle(a, k), _level_oracle(b, k)
        assert sorted(ref) == sorted(got)
        for name, (rest, rows, anim) in ref.items():
            g_rest, g_rows, g_anim = got[name]
            # meshopt and optimize drop the vertices a primitive's indices do not use (a level
            # shares LOD 0's), optimize also welds and simplifies: fewer, each an original
            assert len(g_rest) == len(rest) or (command in ("meshopt", "optimize")
                                                and len(g_rest) > 0)
            dist, idx = cKDTree(rest).query(g_rest, k=4)
            same = (rows[idx] == g_rows[:, None, :]).all(axis=2)
            assert same.any(axis=1).all()
            j = idx[np.arange(len(idx)), same.argmax(axis=1)]
            assert np.abs(g_rest - rest[j]).max() <= step, (k, name)   # per axis
            for x, y in zip(g_anim, anim):
                err = np.abs(x - y[j]).max()
                assert err <= step, (command, k, name, err / step)


def _glb_json(path):
    import struct

    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    return data[20:20 + n]
