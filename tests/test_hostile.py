"""The hostile-input corpus: every case of issue #11 and more, each with its expected outcome.

Each case builds its files in a fresh directory, runs the CLI in-process and checks:

- ``error``: exit code 2, stderr is exactly one ``vegbake: error:`` line holding the
  expected words (file, problem, fix), no traceback, no new file (output, temporary,
  derived) and every file that was there is unchanged;
- ``ok``: exit code 0, the output exists, is finite and (at the end, in one validator run)
  clean; an optional check function asserts on the values.

``CORPUS`` is the table; ``test_corpus_counts`` prints and pins its size and outcomes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from clirun import run_cli
from gltf_make import Doc, box

# --------------------------------------------------------------------------- helpers

TREE_OBJ = None  # text of the small example, filled by the fixture


def small_tree_text(tmp_path_factory) -> str:
    global TREE_OBJ
    if TREE_OBJ is None:
        from vegbake.examples import write_example

        d = tmp_path_factory.mktemp("hostile_src")
        obj, _ = write_example(d / "tree.obj", "small", 0)
        TREE_OBJ = obj.read_text()
    return TREE_OBJ


SIMPLE = ("o Trunk\nv 0 0 0\nv 0.1 0 0\nv 0 0 0.1\nv 0 1 0\nv 0.1 1 0\nv 0 1 0.1\n"
          "f 1 2 5\nf 1 5 4\nf 2 3 6\nf 2 6 5\nf 3 1 4\nf 3 4 6\n"
          "o Leaves\nv 0 1 0\nv 0.2 1 0\nv 0.2 1.2 0\nv 0 1.2 0\nf 7 8 9 10\n")


def tube_obj(scale=1.0, extra="", offset=(0.0, 0.0, 0.0)) -> str:
    """A tapered 8-sided trunk with one branch (a real, segmentable tree)."""
    lines, n = [], 0

    def tube(base, axis, length, radius, name):
        nonlocal n
        lines.append(f"o {name}")
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        u = np.cross(axis, [0, 0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0, 0])
        u /= np.linalg.norm(u)
        w = np.cross(axis, u)
        rings = 6
        for i in range(rings):
            r = radius * (1 - 0.6 * i / (rings - 1))
            c = np.asarray(base) + axis * length * i / (rings - 1)
            for k in range(8):
                a = 2 * np.pi * k / 8
                p = (c + r * (np.cos(a) * u + np.sin(a) * w)) * scale + offset
                lines.append("v %.9g %.9g %.9g" % tuple(p))
        for i in range(rings - 1):
            for k in range(8):
                a, b = n + i * 8 + k + 1, n + i * 8 + (k + 1) % 8 + 1
                lines.append(f"f {a} {b} {b + 8}")
                lines.append(f"f {a} {b + 8} {a + 8}")
        n += rings * 8

    tube([0, 0, 0], [0, 1, 0], 3.0, 0.15, "Trunk")
    tube([0, 1.5, 0], [1, 1, 0], 1.2, 0.05, "Branch1")
    lines += ["o Leaves", *("v %.9g %.9g %.9g" % tuple(np.array(p) * scale + offset) for p in
                            ([0.8, 2.3, 0], [1.0, 2.3, 0], [1.0, 2.5, 0], [0.8, 2.5, 0]))]
    lines.append(f"f {n + 1} {n + 2} {n + 3} {n + 4}")
    return "\n".join(lines) + "\n" + extra


def glb_tree(mutate=None, leaves_mode=4) -> bytes:
    d = Doc()
    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    d.node("Trunk", d.mesh("TrunkMesh", [{"attributes": {"POSITION": d.accessor(v, minmax=True)},
                                         "indices": d.accessor(f.reshape(-1)),
                                         "material": d.material("bark")}]))
    quad = np.array([[0, 2, 0], [0.3, 2, 0], [0.3, 2.3, 0], [0, 2.3, 0]], np.float32)
    idx = {4: [0, 1, 2, 0, 2, 3], 5: [0, 1, 3, 2], 6: [0, 1, 2, 3]}[leaves_mode]
    d.node("Leaves", d.mesh("LeafMesh", [{"attributes": {"POSITION": d.accessor(quad, minmax=True)},
                                         "indices": d.accessor(np.array(idx, np.uint16)),
                                         "mode": leaves_mode, "material": d.material("leaf")}]))
    if mutate:
        mutate(d)
    return d.glb()


def sparse_glb() -> bytes:
    d = Doc()
    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    top = np.flatnonzero(v[:, 1] > 1)
    moved = v[top].copy()
    moved[:, 1] = 4.02
    pos = d.sparse(v, top, moved)
    d.json["accessors"][pos].update(min=[-0.1, 0.0, -0.1], max=[0.1, 4.02, 0.1])
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": pos},
                                  "indices": d.accessor(f.reshape(-1))}]))
    return d.glb()


def quantized_glb() -> bytes:
    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    lo, hi = v.min(0), v.max(0)
    step = (hi - lo) / 65535.0
    q = np.round((v - lo) / step - 32768).astype(np.int16)
    d = Doc()
    d.require("KHR_mesh_quantization")
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": d.accessor(q, minmax=True, stride=8)},
                                  "indices": d.accessor(f.reshape(-1))}]),
           translation=[float(x) for x in lo + 32768 * step], scale=[float(x) for x in step])
    return d.glb()


def meshopt_glb() -> bytes:
    import meshoptimizer as mo

    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    d = Doc()
    d.require("EXT_meshopt_compression")
    bv_v = d.meshopt_view(mo.encode_vertex_buffer(np.ascontiguousarray(v), len(v), 12), 8, 12,
                          "ATTRIBUTES")
    bv_i = d.meshopt_view(mo.encode_index_buffer(f.reshape(-1).astype(np.uint32), f.size, 8),
                          f.size, 4, "TRIANGLES")
    d.json["accessors"] += [
        {"bufferView": bv_v, "componentType": 5126, "count": 8, "type": "VEC3",
         "min": v.min(0).tolist(), "max": v.max(0).tolist()},
        {"bufferView": bv_i, "componentType": 5125, "count": f.size, "type": "SCALAR"}]
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": 0}, "indices": 1}]))
    return d.glb()


def gltf_json(doc: dict) -> bytes:
    return json.dumps(doc).encode()


def ply_ascii(nv=4, nf=2) -> bytes:
    head = (f"ply\nformat ascii 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {nf}\nproperty list uchar int vertex_indices\n"
            "end_header\n")
    return (head + "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n").encode()


LEAF_SET = {}


def leaf_set(tmp: Path, hack=None) -> Path:
    """A tiny baked leaf set (made once), copied to ``tmp/ls`` and its leaf.json hacked."""
    import shutil

    if "dir" not in LEAF_SET:
        import tempfile

        d = Path(tempfile.mkdtemp(prefix="vegbake_ls_")) / "ls"
        assert run_cli(["leaf", "make", str(d), "--size", "16", "-q"])[0] == 0
        LEAF_SET["dir"] = d
    out = tmp / "ls"
    shutil.copytree(LEAF_SET["dir"], out)
    if hack is not None:
        m = json.loads((out / "leaf.json").read_text())
        m = hack(m)
        (out / "leaf.json").write_text(json.dumps(m))
    return out


# --------------------------------------------------------------------------- the table

@dataclass
class Case:
    id: str
    files: dict                      # name -> bytes/str, or callable(tmp) making it
    args: list                       # CLI args; "{d}" is replaced by the directory
    expect: str                      # "ok" or "error"
    words: tuple = ()                # lower-case words stderr (error) must contain
    check: Callable | None = None    # check(tmp, stdout, stderr) for extra assertions
    output: str | None = "o.glb"     # file that must (ok) / must not (error) appear
    tags: tuple = field(default_factory=tuple)


def _tree(tmp):  # the small example OBJ, written by the fixture
    (tmp / "tree.obj").write_text(TREE_OBJ)


def _link_loop(tmp):
    os.symlink(tmp / "b.obj", tmp / "a.obj")
    os.symlink(tmp / "a.obj", tmp / "b.obj")


def _fifo(name):
    def make(tmp):
        os.mkfifo(tmp / name)
    return make


def _user_bin(tmp):
    _tree(tmp)
    (tmp / "o.bin").write_bytes(b"user data")


def _prior_build(tmp):
    _tree(tmp)
    assert run_cli(["build", str(tmp / "tree.obj"), "-o", str(tmp / "o.glb"), "-q", "--no-ao",
                    "--no-translucency"])[0] == 0


def _own_glb(tmp):
    _prior_build(tmp)
    (tmp / "o.glb").rename(tmp / "t.glb")


def _check_height(h):
    def check(tmp, so, se):
        from vegbake.io.load import load_tree

        got = load_tree(tmp / "o.glb").trunk.positions[:, 1].max()
        assert abs(got - h) < 1e-3, got
    return check


def _check_unchanged(name, data):
    def check(tmp, so, se):
        assert (tmp / name).read_bytes() == data
    return check


def _check_overwritten(name, data):
    def check(tmp, so, se):
        assert (tmp / name).read_bytes() != data
    return check


def _check_leaves(n):
    def check(tmp, so, se):
        from vegbake.io.load import load_tree

        tree = load_tree(tmp / "o.glb")
        assert tree.leaves is not None and tree.leaves.n_faces == n
    return check


def _check_leaf_uvs(tmp, so, se):
    from vegbake.io.load import load_tree

    uv = load_tree(tmp / "o.glb").leaves.uvs  # normalized 16-bit codes decoded, not 0..65535
    assert 0.0 <= uv.min() and uv.max() <= 1.0 and uv.max() > 0.5


def _warns(*words):
    """Exactly one warning line holding every word (a bad texture and its fallback)."""
    def check(tmp, so, se):
        lines = [ln for ln in se.splitlines() if "warning" in ln and words[0] in ln]
        assert len(lines) == 1, se
        assert all(w.lower() in lines[0].lower() for w in words), lines[0]
    return check


def _truncated_png():
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (64, 64, 4), np.uint8)).save(buf, "PNG")
    return buf.getvalue()[:-200]


def _huge_png_header():
    import struct
    import zlib

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
    ihdr = struct.pack(">IIBBBBB", 20000, 20000, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")


def _inspect_warns(tmp, so, se):
    assert "warning" in se and "vegbake_wind" in se.lower()


def _garbage_draco(d):
    """Every primitive's data in a KHR_draco_mesh_compression bitstream of zeros."""
    bv = d.view(bytes(64))
    for mesh in d.json["meshes"]:
        for prim in mesh["primitives"]:
            prim["extensions"] = {"KHR_draco_mesh_compression": {
                "bufferView": bv, "attributes": {"POSITION": 0}}}
    d.require("KHR_draco_mesh_compression")


FAST = ["--no-ao", "--no-translucency", "-q"]
B = ["build", "{d}/tree.obj", "-o", "{d}/o.glb"]  # build the small example
T = ["build", "{d}/t.obj", "-o", "{d}/o.glb"]       # build a file named t.obj
G = ["build", "{d}/t.glb", "-o", "{d}/o.glb"]


def _cfg(text):
    return {"tree.obj": _tree, "w.toml": "[wind]\n" + text + "\n"}


CORPUS = [
    # ---- input files
    Case("missing-input", {}, ["build", "{d}/nope.obj", "-q"], "error", ("nope.obj", "not found")),
    Case("input-directory", {"d.obj": lambda t: (t / "d.obj").mkdir()}, ["build", "{d}/d.obj"],
         "error", ("directory",)),
    Case("input-fifo", {"f.obj": _fifo("f.obj")}, ["build", "{d}/f.obj"], "error", ("fifo",)),
    Case("input-device", {}, ["build", "/dev/null", "-o", "{d}/o.glb"], "error", ("device",)),
    Case("input-symlink-loop", {"a.obj": _link_loop}, ["build", "{d}/a.obj"], "error",
         ("symlink loop",)),
    Case("unsupported-extension", {"t.stl": "solid x\n"}, ["build", "{d}/t.stl"], "error",
         ("unsupported format", ".stl")),
    Case("empty-obj", {"t.obj": ""}, T, "error", ("empty",)),
    Case("binary-obj", {"t.obj": b"\x00\xff" * 64}, T, "error", ("binary",)),
    Case("obj-utf8-bom", {"t.obj": b"\xef\xbb\xbf" + tube_obj().encode()}, T + FAST, "ok"),
    Case("obj-crlf", {"t.obj": tube_obj().replace("\n", "\r\n")}, T + FAST, "ok"),
    Case("obj-tabs-comments", {"t.obj": "# c\n" + tube_obj().replace(" ", "\t", 40)}, T + FAST, "ok"),
    Case("obj-nan", {"t.obj": SIMPLE.replace("v 0.1 0 0", "v nan 0 0")}, T, "error", ("not finite",)),
    Case("obj-inf", {"t.obj": SIMPLE.replace("v 0.1 0 0", "v inf 0 0")}, T, "error", ("not finite",)),
    Case("obj-1e39", {"t.obj": SIMPLE.replace("v 0.1 0 0", "v 1e39 0 0")}, T, "error", ("1e+36",)),
    Case("obj-index-out-of-range", {"t.obj": SIMPLE.replace("f 1 2 5", "f 1 2 99")}, T, "error",
         ("out of range", "line")),
    Case("obj-bad-face-token", {"t.obj": SIMPLE.replace("f 1 2 5", "f 1 x 5")}, T, "error",
         ("line",)),
    Case("obj-no-trunk", {"t.obj": SIMPLE.replace("o Trunk", "o Foo").replace("o Leaves", "o Bar")},
         T, "error", ("no trunk", "--trunk")),
    Case("obj-only-degenerate", {"t.obj": "o Trunk\nv 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"}, T,
         "error", ("no usable triangles",)),
    Case("obj-unnamed-o-trunk", {"t.obj": tube_obj().replace("o Trunk", "o").replace(
        "o Branch1\n", "")}, T + FAST, "ok"),
    Case("obj-quads-negative-indices", {"t.obj": tube_obj() + "o Leaves2\nv 1 2 0\nv 1.2 2 0\n"
                                        "v 1.2 2.2 0\nv 1 2.2 0\nf -4 -3 -2 -1\n"}, T + FAST, "ok"),
    Case("tiny-tree", {"t.obj": tube_obj(1e-9)}, T, "error", ("too small", "--scale")),
    Case("tree-1e2", {"t.obj": tube_obj(1e2)}, T + FAST, "ok"),
    Case("tree-1e6", {"t.obj": tube_obj(1e6)}, T + FAST, "error", ("up to 1000 m", "--scale 1e-06")),
    Case("tree-far-from-origin", {"t.obj": tube_obj(extra="", offset=(3e5, 0, 5e5))}, T + FAST,
         "error", ("origin", "float32")),
    Case("tree-1km-from-origin", {"t.obj": tube_obj(offset=(1e3, 0, 1e3))}, T + FAST, "ok"),
    Case("tree-1e-5", {"t.obj": tube_obj(1e-5)}, T + FAST, "ok"),
    # ---- glTF
    Case("glb-garbage", {"t.glb": b"glTF" + bytes(range(256))}, G, "error", ("glb",)),
    Case("glb-truncated", {"t.glb": lambda t: (t / "t.glb").write_bytes(glb_tree()[:150])}, G,
         "error", ("glb",)),
    Case("glb-json-garbage", {"t.gltf": "{not json"}, ["build", "{d}/t.gltf", "-o", "{d}/o.glb"],
         "error", ("json",)),
    Case("glb-draco-garbage", {"t.glb": lambda t: (t / "t.glb").write_bytes(
        glb_tree(_garbage_draco))}, G, "error", ("draco", "cannot be decoded")),
    Case("glb-unknown-required", {"t.glb": lambda t: (t / "t.glb").write_bytes(
        glb_tree(lambda d: d.require("EXT_whatever")))}, G, "error", ("ext_whatever",)),
    Case("glb-sparse", {"t.glb": sparse_glb()}, G + FAST, "ok", check=_check_height(4.02)),
    Case("glb-quantized", {"t.glb": quantized_glb()}, G + FAST, "ok", check=_check_height(3.0)),
    Case("glb-leaves-fan", {"t.glb": glb_tree(leaves_mode=6)}, G + FAST, "ok", check=_check_leaves(2)),
    Case("glb-leaves-strip", {"t.glb": glb_tree(leaves_mode=5)}, G + FAST, "ok",
         check=_check_leaves(2)),
    Case("glb-meshopt", {"t.glb": lambda t: (t / "t.glb").write_bytes(meshopt_glb())}, G + FAST,
         "ok", check=_check_height(3.0)),
    Case("glb-own-output-fed-back", {"t.glb": _own_glb}, G + FAST, "ok", check=_check_leaf_uvs),
    Case("glb-node-cycle", {"t.glb": glb_tree(lambda d: d.json["nodes"][0].update(children=[0]))},
         G, "error", ("own child",)),
    Case("glb-accessor-past-buffer", {"t.glb": glb_tree(
        lambda d: d.json["accessors"][0].update(count=10 ** 6))}, G, "error", ("needs",)),
    Case("glb-count-past-memory", {"t.glb": glb_tree(lambda d: d.json["accessors"][0].update(
        count=2 ** 40, sparse={"count": 1, "indices": {"bufferView": 0, "componentType": 5125},
                                "values": {"bufferView": 0}}))}, G, "error", ("values",)),
    Case("glb-bad-component", {"t.glb": glb_tree(
        lambda d: d.json["accessors"][1].update(componentType=1))}, G, "error", ("componenttype",)),
    Case("gltf-version-1", {"t.gltf": gltf_json({"asset": {"version": "1.0"}})},
         ["build", "{d}/t.gltf", "-o", "{d}/o.glb"], "error", ("version",)),
    Case("gltf-missing-bin", {"t.gltf": gltf_json({
        "asset": {"version": "2.0"}, "buffers": [{"uri": "gone.bin", "byteLength": 96}],
        "bufferViews": [{"buffer": 0, "byteLength": 96}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"name": "Trunk", "mesh": 0}]})},
         ["build", "{d}/t.gltf", "-o", "{d}/o.glb"], "error", ("gone.bin", "not found")),
    Case("gltf-bad-base64", {"t.gltf": gltf_json({
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "data:application/octet-stream;base64,@@@", "byteLength": 3}],
        "bufferViews": [{"buffer": 0, "byteLength": 3}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"name": "Trunk", "mesh": 0}]})},
         ["build", "{d}/t.gltf", "-o", "{d}/o.glb"], "error", ("base64",)),
    Case("glb-no-meshes", {"t.glb": Doc().glb()}, G, "error", ("no faces",)),
    # ---- PLY
    Case("ply-good", {"t.ply": ply_ascii()}, ["build", "{d}/t.ply", "-o", "{d}/o.glb", "--no-ao",
                                              "--no-translucency", "-q"], "ok"),
    Case("ply-vertex-count-lies", {"t.ply": ply_ascii(nv=6)}, ["build", "{d}/t.ply"], "error",
         ("declare",)),
    Case("ply-face-count-lies-short", {"t.ply": ply_ascii(nf=1)}, ["build", "{d}/t.ply"],
         "error", ("lines follow",)),
    Case("ply-face-count-lies-long", {"t.ply": ply_ascii(nf=5)}, ["build", "{d}/t.ply"], "error",
         ("declares 5",)),
    Case("ply-no-header-end", {"t.ply": b"ply\nformat ascii 1.0\n"}, ["build", "{d}/t.ply"],
         "error", ("end_header",)),
    # ---- options
    *[Case(f"scale-{v}", {"tree.obj": _tree}, B + ["--scale", v], "error", ("--scale",))
      for v in ("0", "-1", "nan", "inf", "abc")],
    Case("scale-1e40", {"tree.obj": _tree}, B + ["--scale", "1e40"], "error", ("--scale", "out of range")),
    Case("scale-1e-10", {"tree.obj": _tree}, B + ["--scale", "1e-10"], "error",
         ("too small", "--scale 1")),
    Case("seed-negative", {"tree.obj": _tree}, B + ["--seed", "-1"], "error", ("--seed",)),
    Case("seed-huge", {"tree.obj": _tree}, B + ["--seed", str(2 ** 70)], "error", ("--seed",)),
    Case("ao-rays-zero", {"tree.obj": _tree}, B + ["--ao-rays", "0"], "error", ("--ao-rays",)),
    Case("ao-rays-past-memory", {"tree.obj": _tree}, B + ["--ao-rays", "1000000000"], "error",
         ("gib", "--ao-rays")),
    Case("noise-size-small", {"tree.obj": _tree}, B + ["--noise-size", "3"], "error",
         ("--noise-size", "8..4096")),
    Case("noise-size-huge", {"tree.obj": _tree}, B + ["--noise-size", "100000"], "error",
         ("--noise-size",)),
    Case("leaf-size-small", {"tree.obj": _tree}, B + ["--leaf-size", "8"], "error", ("--leaf-size",)),
    Case("leaf-size-huge", {"tree.obj": _tree}, B + ["--leaf-size", "100000"], "error",
         ("--leaf-size",)),
    Case("up-axis-w", {"tree.obj": _tree}, B + ["--up-axis", "W"], "error", ("--up-axis", "--help")),
    Case("curve-offsets-bogus", {"tree.obj": _tree}, B + ["--curve-offsets", "maybe"], "error",
         ("--curve-offsets", "auto")),
    Case("unknown-option", {"tree.obj": _tree}, B + ["--bogus"], "error", ("--bogus",)),
    Case("missing-argument", {}, ["build"], "error", ("input",)),
    Case("unknown-command", {}, ["bulid"], "error", ("bulid",), output=None),
    Case("trunk-empty-name", {"tree.obj": _tree}, B + ["--trunk", " "], "error", ("--trunk",)),
    Case("trunk-no-such-object", {"tree.obj": _tree}, B + ["--trunk", "nope"], "error",
         ("nope", "found")),
    Case("trunk-and-leaves-same", {"tree.obj": _tree}, B + ["--trunk", "Trunk", "--leaves", "Trunk"],
         "error", ("same object",)),
    # ---- [wind] config
    Case("config-bool", _cfg("strength = true"), B + ["--config", "{d}/w.toml"], "error",
         ("wind.strength", "boolean")),
    Case("config-string", _cfg("push = 'big'"), B + ["--config", "{d}/w.toml"], "error",
         ("wind.push",)),
    Case("config-int-too-big", _cfg("strength = " + "9" * 400), B + ["--config", "{d}/w.toml"],
         "error", ("wind.strength", "range")),
    Case("config-negative", _cfg("gust = -1"), B + ["--config", "{d}/w.toml"], "error",
         ("wind.gust", "range")),
    Case("config-short-list", _cfg("speed = [1, 2]"), B + ["--config", "{d}/w.toml"], "error",
         ("wind.speed", "4 values")),
    Case("config-list-of-strings", _cfg("bend = ['a', 1, 1, 1]"), B + ["--config", "{d}/w.toml"],
         "error", ("wind.bend",)),
    Case("config-unknown-key", _cfg("strenght = 1"), B + ["--config", "{d}/w.toml"], "error",
         ("strenght",)),
    Case("config-bad-toml", _cfg("= ="), B + ["--config", "{d}/w.toml"], "error", ("toml",)),
    Case("config-not-a-table", {"tree.obj": _tree, "w.toml": "wind = 5\n"},
         B + ["--config", "{d}/w.toml"], "error", ("table",)),
    Case("config-missing", {"tree.obj": _tree}, B + ["--config", "{d}/none.toml"], "error",
         ("not found",)),
    Case("config-fifo", {"tree.obj": _tree, "w.toml": _fifo("w.toml")},
         B + ["--config", "{d}/w.toml"], "error", ("regular file",)),
    Case("config-directory", {"tree.obj": _tree}, B + ["--config", "{d}"], "error",
         ("regular file",)),
    Case("config-good", _cfg("strength = 2\nspeed = [0.1, 0.1, 0.2, 0.3]"),
         B + FAST + ["--config", "{d}/w.toml"], "ok"),
    # ---- outputs: never lose data
    Case("format-gltf-with-glb-name", {"tree.obj": _tree}, B + ["--format", "gltf"], "error",
         ("--format gltf", ".glb")),
    Case("format-glb-with-gltf-name", {"tree.obj": _tree},
         ["build", "{d}/tree.obj", "-o", "{d}/o.gltf", "--format", "glb"], "error", ("--format glb",),
         output="o.gltf"),
    Case("output-wrong-extension", {"tree.obj": _tree}, ["build", "{d}/tree.obj", "-o", "{d}/o.txt"],
         "error", (".txt",), output="o.txt"),
    Case("derived-bin-is-users", {"tree.obj": _tree, "o.bin": _user_bin},
         ["build", "{d}/tree.obj", "-o", "{d}/o.gltf"], "error", ("o.bin", "--force"),
         output="o.gltf"),
    Case("issue-a-bin-format-gltf-a-glb", {"tree.obj": _tree, "tree.bin": b"user data"},
         ["build", "{d}/tree.obj", "--format", "gltf", "-o", "{d}/tree.glb"], "error",
         ("--format gltf",), output="tree.glb", check=_check_unchanged("tree.bin", b"user data")),
    Case("default-output-derived-bin-is-users", {"tree.obj": _tree, "tree.bin": b"user data"},
         ["build", "{d}/tree.obj", "--format", "gltf"], "error", ("tree.bin", "--force"),
         output="tree.gltf", check=_check_unchanged("tree.bin", b"user data")),
    Case("derived-bin-forced", {"tree.obj": _tree, "o.bin": _user_bin},
         ["build", "{d}/tree.obj", "-o", "{d}/o.gltf", "--force"] + FAST, "ok", output="o.gltf",
         check=_check_overwritten("o.bin", b"user data")),
    Case("output-is-users-file", {"tree.obj": _tree, "o.glb": b"my own"}, B, "error",
         ("o.glb", "not written by vegbake", "--force"), output=None,
         check=_check_unchanged("o.glb", b"my own")),
    Case("output-users-file-forced", {"tree.obj": _tree, "o.glb": b"my own"}, B + FAST + ["--force"],
         "ok"),
    Case("rebuild-over-own-output", {"tree.obj": _prior_build}, B + FAST, "ok"),
    Case("output-is-input", {"tree.obj": _tree},
         ["build", "{d}/tree.obj", "-o", "{d}/tree.obj", "--force"], "error", ("input",),
         output=None),
    Case("output-is-input-glb", {"t.glb": glb_tree()},
         ["build", "{d}/t.glb", "-o", "{d}/t.glb", "--force"], "error", ("input",), output=None),
    Case("output-is-config", {"tree.obj": _tree, "w.gltf": "[wind]\n"},
         ["build", "{d}/tree.obj", "-o", "{d}/w.gltf", "--config", "{d}/w.gltf"], "error",
         ("input",), output=None),
    Case("output-directory", {"tree.obj": _tree, "o.glb": lambda t: (t / "o.glb").mkdir()}, B,
         "error", ("directory",), output=None),
    Case("output-symlink", {"tree.obj": _tree, "o.glb": lambda t: os.symlink(t / "tree.obj", t / "o.glb")},
         B, "error", ("input",), output=None),
    Case("depfile-is-users", {"tree.obj": _tree, "o.d": "precious\n"},
         B + ["--depfile", "{d}/o.d"], "error", ("o.d", "--force"),
         check=_check_unchanged("o.d", b"precious\n")),
    Case("depfile-is-input", {"tree.obj": _tree}, B + ["--depfile", "{d}/tree.obj"], "error",
         ("input",)),
    # ---- leaf sets
    Case("leaf-json-list", {"tree.obj": _tree, "ls": lambda t: leaf_set(t, lambda m: [m])},
         B + ["--leaf", "{d}/ls"], "error", ("json object",)),
    Case("leaf-json-missing-key", {"tree.obj": _tree,
                                   "ls": lambda t: leaf_set(t, lambda m: {k: v for k, v in m.items()
                                                                          if k != "hl2_bias"})},
         B + ["--leaf", "{d}/ls"], "error", ("'hl2_bias'", "missing")),
    Case("leaf-json-size-big", {"tree.obj": _tree, "ls": lambda t: leaf_set(t, lambda m: {**m, "size": "big"})},
         B + ["--leaf", "{d}/ls"], "error", ("'size'", "big")),
    Case("leaf-json-path-escape", {"tree.obj": _tree, "ls": lambda t: leaf_set(
        t, lambda m: {**m, "files": {**m["files"], "thickness": {"png": "../x.png", "bits": 16}}})},
         B + ["--leaf", "{d}/ls"], "error", ("files.thickness.png",)),
    Case("leaf-json-not-json", {"tree.obj": _tree, "ls": lambda t: (
        leaf_set(t), (t / "ls" / "leaf.json").write_text("{"))}, B + ["--leaf", "{d}/ls"], "error",
         ("leaf manifest",)),
    Case("leaf-dir-missing", {"tree.obj": _tree}, B + ["--leaf", "{d}/none"], "error", ("not found",)),
    Case("leaf-set-good", {"tree.obj": _tree, "ls": lambda t: leaf_set(t)},
         B + ["--leaf", "{d}/ls", "--no-ao", "-q"], "ok"),
    # ---- view (every check runs before the GPU is touched)
    Case("view-zoom-zero", {"t.glb": _own_glb}, ["view", "{d}/t.glb", "--screenshot", "{d}/s.png",
                                                 "--zoom", "0"], "error", ("--zoom",), output="s.png"),
    Case("view-time-nan", {"t.glb": _own_glb}, ["view", "{d}/t.glb", "--screenshot", "{d}/s.png",
                                                "--time", "nan"], "error", ("--time",), output="s.png"),
    Case("view-turbidity", {"t.glb": _own_glb}, ["view", "{d}/t.glb", "--screenshot", "{d}/s.png",
                                                 "--turbidity", "-5"], "error", ("--turbidity",),
         output="s.png"),
    Case("view-sun-below", {"t.glb": _own_glb}, ["view", "{d}/t.glb", "--screenshot", "{d}/s.png",
                                                 "--sun-elevation", "95"], "error",
         ("--sun-elevation",), output="s.png"),
    Case("view-screenshot-not-png", {"t.glb": _own_glb, "t.obj": "precious"},
         ["view", "{d}/t.glb", "--screenshot", "{d}/t.obj"], "error", (".png",), output=None,
         check=_check_unchanged("t.obj", b"precious")),
    Case("view-screenshot-over-users-png", {"t.glb": _own_glb, "s.png": b"\x89PNG mine"},
         ["view", "{d}/t.glb", "--screenshot", "{d}/s.png"], "error", ("--force",), output=None,
         check=_check_unchanged("s.png", b"\x89PNG mine")),
    Case("view-screenshot-is-input", {"t.glb": _own_glb},
         ["view", "{d}/t.glb", "--screenshot", "{d}/t.glb"], "error", (".png",), output=None),
    Case("view-bad-size", {"t.glb": _own_glb}, ["view", "{d}/t.glb", "--screenshot", "{d}/s.png",
                                                "--size", "0x0"], "error", ("size",), output="s.png"),
    # ---- example, leaf make
    Case("example-over-users-obj", {"mine.obj": "my model\n"}, ["example", "{d}/mine.obj"],
         "error", ("--force",), output=None, check=_check_unchanged("mine.obj", b"my model\n")),
    Case("example-forced", {"mine.obj": "my model\n"}, ["example", "{d}/mine.obj", "--force", "-q"],
         "ok", output="mine.obj"),
    Case("example-wrong-extension", {}, ["example", "{d}/t.glb"], "error", (".obj",), output="t.glb"),
    Case("example-bad-preset", {}, ["example", "{d}/t.obj", "--preset", "nope"], "error",
         ("preset",), output="t.obj"),
    Case("leaf-make-azimuths-huge", {}, ["leaf", "make", "{d}/ls", "--azimuths", "100000"],
         "error", ("--azimuths", "3..64"), output="ls"),
    Case("leaf-bake-fifo-input", {"f.png": _fifo("f.png"), "n.png": b"x"},
         ["leaf", "bake", "{d}/ls", "--thickness", "{d}/f.png", "--normal", "{d}/n.png"], "error",
         ("fifo",), output="ls"),
    Case("leaf-make-into-users-dir", {"ls": lambda t: ((t / "ls").mkdir(),
                                                       (t / "ls" / "thickness.png").write_bytes(b"mine"))},
         ["leaf", "make", "{d}/ls", "--size", "16"], "error", ("thickness.png", "--force"),
         output=None),
    Case("leaf-make-over-own-set", {"ls": lambda t: leaf_set(t)},
         ["leaf", "make", "{d}/ls", "--size", "16", "-q"], "ok", output="ls/leaf.json"),
    Case("leaf-make-size-small", {}, ["leaf", "make", "{d}/ls", "--size", "3"], "error", ("--size",),
         output="ls"),
    # ---- textures a material names (issue #19): a warning with the fallback, or an error
    Case("texture-missing", {"tree.obj": _tree, "tree.mtl": "newmtl bark\nmap_Kd gone.jpg\n"},
         B, "ok", check=_warns("gone.jpg", "not found", "procedural bark")),
    Case("texture-missing-strict", {"tree.obj": _tree, "tree.mtl": "newmtl bark\nmap_Kd gone.jpg\n"},
         B + ["--strict-textures"], "error", ("gone.jpg", "not found", "bark")),
    Case("texture-not-image-strict", {"tree.obj": _tree, "x.jpg": "not a picture\n",
                                      "tree.mtl": "newmtl bark\nmap_Kd x.jpg\n"},
         B + ["--strict-textures"], "error", ("x.jpg", "not an image")),
    Case("texture-truncated-strict", {"tree.obj": _tree, "x.png": _truncated_png(),
                                      "tree.mtl": "newmtl leaf\nmap_Kd x.png\n"},
         B + ["--strict-textures"], "error", ("x.png", "truncated", "leaf")),
    Case("texture-huge-strict", {"tree.obj": _tree, "x.png": _huge_png_header(),
                                 "tree.mtl": "newmtl bark\nmap_Kd x.png\n"},
         B + ["--strict-textures"], "error", ("x.png", "16384")),
    Case("texture-directory", {"tree.obj": _tree, "d.png": lambda t: (t / "d.png").mkdir(),
                               "tree.mtl": "newmtl bark\nmap_Kd d.png\n"},
         B, "ok", check=_warns("d.png", "directory")),
    # ---- inspect
    Case("inspect-device", {}, ["inspect", "/dev/null"], "error", ("device",), output=None),
    Case("inspect-no-wind", {"t.glb": glb_tree()}, ["inspect", "{d}/t.glb"], "ok", output=None,
         check=_inspect_warns),
    Case("inspect-garbage", {"t.glb": b"garbage"}, ["inspect", "{d}/t.glb"], "error", ("t.glb",),
         output=None),
]

OK_OUTPUTS: list = []


@pytest.fixture(scope="module", autouse=True)
def _sources(tmp_path_factory):
    small_tree_text(tmp_path_factory)
    yield


def _snapshot(d: Path) -> dict:
    out = {}
    for p in sorted(d.rglob("*")):
        if p.is_symlink() or not p.exists():
            out[str(p)] = "link"
        elif p.is_file():
            out[str(p)] = p.read_bytes()
        elif p.is_dir():
            out[str(p)] = "dir"
        else:
            out[str(p)] = "special"
    return out


@pytest.mark.parametrize("case", CORPUS, ids=[c.id for c in CORPUS])
def test_case(case: Case, tmp_path):
    d = tmp_path
    for name, content in case.files.items():
        if callable(content):
            content(d)
        elif isinstance(content, bytes):
            (d / name).write_bytes(content)
        else:
            (d / name).write_text(content)
    before = _snapshot(d)
    args = [a.replace("{d}", str(d)) for a in case.args]
    code, so, se = run_cli(args)
    if case.expect == "error":
        lines = [ln for ln in se.splitlines() if ln.strip()]
        assert code == 2, (code, se)
        assert len(lines) == 1 and lines[0].startswith("vegbake: error: "), se
        assert "Traceback" not in se
        low = se.lower()
        for w in case.words:
            assert w.lower() in low, (w, se)
        assert _snapshot(d) == before, "an error changed or left files"
    else:
        assert code == 0, se
        assert "Traceback" not in se and "error" not in se.lower(), se
        if case.output is not None:
            out = d / case.output
            assert out.is_file()
            if out.suffix in (".glb", ".gltf"):
                OK_OUTPUTS.append(out)
            leftovers = [p.name for p in d.iterdir() if p.name.endswith(".tmp")]
            assert not leftovers
    if case.check is not None:
        case.check(d, so, se)


def test_ok_outputs_are_finite_and_validator_clean():
    """Every ``ok`` output of the corpus: finite accessors, and no validator errors."""
    from validator import validate

    from vegbake.io.gltf_data import GltfData

    assert OK_OUTPUTS, "run with the corpus"
    for p in OK_OUTPUTS:
        g = GltfData.open(p)
        for i in range(len(g.json["accessors"])):
            assert np.isfinite(g.accessor(i, as_float=True)).all(), (p, i)
    for rep in validate(*OK_OUTPUTS):
        assert rep["issues"]["numErrors"] == 0, (rep["file"], rep["issues"]["messages"][:3])


def test_corpus_counts():
    n_ok = sum(c.expect == "ok" for c in CORPUS)
    n_err = sum(c.expect == "error" for c in CORPUS)
    print(f"hostile corpus: {len(CORPUS)} cases, {n_ok} ok, {n_err} one-line errors")
    assert len({c.id for c in CORPUS}) == len(CORPUS)
    assert len(CORPUS) >= 110 and n_err >= 90


def test_help_shows_every_default():
    """Every non-flag option of every command says its default in --help."""
    import click

    from vegbake.cli import cli

    missing = []

    def walk(cmd, path):
        if isinstance(cmd, click.Group):
            for n in cmd.list_commands(None):
                walk(cmd.get_command(None, n), path + [n])
            return
        ctx = click.Context(cmd, info_name=" ".join(path), show_default=True)
        for p in cmd.params:
            if not isinstance(p, click.Option) or p.is_flag or p.count or p.required:
                continue
            record = p.get_help_record(ctx)
            if record is None or "default" not in record[1].lower():
                missing.append(f"{' '.join(path)} {p.opts[-1]}")

    for name in cli.list_commands(None):
        walk(cli.get_command(None, name), [name])
    assert not missing, missing


def test_view_defaults_are_the_readme_pictures():
    """`vegbake view --screenshot` with no camera/sun options frames the README's tree.png:
    the same camera azimuth, eye height and sun that tools/screenshots.py renders it with."""
    import re

    from vegbake.cli.view import view

    root = Path(__file__).resolve().parents[1]
    text = (root / "tools" / "screenshots.py").read_text()
    call = text[:text.index('"tree.png"')].rsplit("save(", 1)[1]
    got = {k: None if v == "None" else float(v)
           for k, v in re.findall(r"(azimuth|height|sun_elevation|sun_azimuth)=([-\d.]+|None)", call)}
    defaults = {p.name: p.default for p in view.params}
    assert defaults["camera_azimuth"] == got["azimuth"]
    assert defaults["camera_height"] == got["height"] and defaults["camera_elevation"] is None
    assert defaults["sun_elevation"] == got["sun_elevation"]
    assert defaults["sun_azimuth"] == got["sun_azimuth"]
