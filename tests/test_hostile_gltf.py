"""Hostile glTF (issue #18): silently wrong geometry and malformed files.

Each test fails on the reader before the fix: EXT_meshopt_compression with 16-bit indices
decoded wrongly, filter/stride combinations the extension forbids crashed the C decoder,
content vegbake does not model (instancing, morph targets, skins) was silently altered,
malformed objects gave tracebacks.  Files are built from the specification's rules with
tests/gltf_make.py, and where a real tool makes them (glTF-Transform), with that tool.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from clirun import run_cli
from gltf_make import Doc, box
from vegbake.errors import VegbakeError
from vegbake.io.gltf_data import GltfData
from vegbake.io.load import load_tree

mo = pytest.importorskip("meshoptimizer")


def one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and len(text) < 400, text
    return text


def triangles_of(mesh):
    """(t, 3, 3) corner positions of every triangle, each rotated to start at its smallest
    corner and the whole set sorted: comparable across vertex and triangle reorderings."""
    tri = np.asarray(mesh.positions, np.float64)[np.asarray(mesh.faces)]
    return canonical_triangles(tri)


def canonical_triangles(tri, decimals=5):
    """(t, 9) triangles (t, 3, 3), each rotated (winding kept) to start at its smallest
    corner, rows sorted."""
    tri = np.round(np.asarray(tri, np.float64).reshape(-1, 3, 3), decimals) + 0.0
    _, rank = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    start = rank.reshape(-1, 3).argmin(axis=1)
    rot = (start[:, None] + np.arange(3)[None, :]) % 3
    flat = tri[np.arange(len(tri))[:, None], rot].reshape(len(tri), 9)
    return flat[np.lexsort(flat.T[::-1])]


def write(d, tmp_path, name="t.glb"):
    path = tmp_path / name
    path.write_bytes(d.glb())
    return path


def tree_with_leaves(d, v, f):
    """A trunk box (given encoding) and a leaf quad, both plain."""
    quad = np.array([[0, 2, 0], [0.3, 2, 0], [0.3, 2.3, 0], [0, 2.3, 0]], np.float32)
    lp = d.accessor(quad, minmax=True)
    li = d.accessor(np.array([0, 1, 2, 0, 2, 3], np.uint16))
    d.node("Leaves", d.mesh("LeafMesh", [{"attributes": {"POSITION": lp}, "indices": li,
                                         "material": d.material("leaf")}]))
    return quad


# --------------------------------------------------------------------------- 1. meshopt 16-bit


def meshopt_box_doc(index_size, mode="TRIANGLES", n_boxes=12):
    """Boxes whose positions and indices are EXT_meshopt_compression data (index_size 2 or 4)."""
    vs, fs = [], []
    for k in range(n_boxes):
        v, f = box((0.2, 2.0, 0.2), (k * 0.5, 1, 0))
        fs.append(f.astype(np.int64) + 8 * k)
        vs.append(v)
    v, f = np.concatenate(vs), np.concatenate(fs).astype(np.uint32)
    d = Doc()
    d.require("EXT_meshopt_compression")
    enc_v = mo.encode_vertex_buffer(np.ascontiguousarray(v), len(v), 12)
    if mode == "TRIANGLES":
        enc_i = mo.encode_index_buffer(f.reshape(-1), f.size, len(v))
    else:
        enc_i = mo.encode_index_sequence(f.reshape(-1), f.size, len(v))
    bv_v = d.meshopt_view(enc_v, len(v), 12, "ATTRIBUTES")
    bv_i = d.meshopt_view(enc_i, f.size, index_size, mode)
    d.json["accessors"] += [
        {"bufferView": bv_v, "componentType": 5126, "count": len(v), "type": "VEC3",
         "min": v.min(0).tolist(), "max": v.max(0).tolist()},
        {"bufferView": bv_i, "componentType": 5123 if index_size == 2 else 5125,
         "count": f.size, "type": "SCALAR"}]
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": 0}, "indices": 1,
                                  "material": d.material("bark")}]))
    return d, v, f.reshape(-1, 3)


@pytest.mark.parametrize("mode", ["TRIANGLES", "INDICES"])
@pytest.mark.parametrize("index_size", [2, 4])
def test_meshopt_indices_of_every_size_decode_to_the_same_triangles(tmp_path, index_size, mode):
    d, v, f = meshopt_box_doc(index_size, mode)
    doc = GltfData.open(write(d, tmp_path))
    idx = doc.indices(doc.json["meshes"][0]["primitives"][0], len(v))
    if mode == "INDICES":
        assert idx.tolist() == f.reshape(-1).tolist()
    else:  # the triangle codec may rotate a triangle's corners (winding kept)
        np.testing.assert_array_equal(canonical_triangles(v[idx.reshape(-1, 3)]),
                                      canonical_triangles(v[f]))
    tree_with_leaves(d, v, f)
    tree = load_tree(write(d, tmp_path, "leaves.glb"))
    assert tree.trunk.n_faces == len(f)
    np.testing.assert_array_equal(triangles_of(tree.trunk), canonical_triangles(v[f]))


def test_meshopt_16bit_file_builds_every_triangle(tmp_path):
    d, v, f = meshopt_box_doc(2)
    tree_with_leaves(d, v, f)
    src = write(d, tmp_path)
    code, _, err = run_cli(["build", str(src), "-o", str(tmp_path / "out.glb"), "--no-ao", "-q"])
    assert code == 0, err
    doc = GltfData.open(tmp_path / "out.glb")
    total = sum(doc.json["accessors"][p["indices"]]["count"] // 3
                for mesh in doc.json["meshes"] for p in mesh["primitives"])
    assert total == len(f) + 2   # every bark triangle and the leaf quad's two


def gltfpack(*args, cwd=None):
    """Run the gltfpack CLI (npm ``gltfpack``, WebAssembly) with ``args``."""
    from consumers import ROOT, node

    proc = subprocess.run([node(), str(ROOT / "node_modules/gltfpack/cli.js"), *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=cwd)
    assert proc.returncode == 0, proc.stderr[-2000:]


def requires_gltfpack():
    from consumers import has_node_module, node, requires

    return requires(bool(node() and has_node_module("gltfpack")),
                    "node and the gltfpack npm package are needed (npm ci)")


def mapped_triangles(ref, mesh):
    """``mesh``'s triangles with each vertex moved to its nearest ``ref`` vertex, canonical;
    and the largest distance moved (quantization error)."""
    from scipy.spatial import cKDTree

    pr = np.asarray(ref.positions, np.float64)
    dist, j = cKDTree(pr).query(np.asarray(mesh.positions, np.float64))
    return canonical_triangles(pr[j[np.asarray(mesh.faces)]], 12), float(dist.max())


@requires_gltfpack()
@pytest.mark.parametrize("flags", [["-cc"], ["-c", "-noq"], ["-cc", "-vp", "16"]])
def test_gltfpack_output_reads_as_the_same_triangles(tmp_path, flags):
    """gltfpack (real tool) writes 16-bit meshopt indices, quantized positions (KHR_mesh_
    quantization, node scale) and octahedral normals; vegbake reads every triangle of it as
    the source OBJ's (the 16-bit indices once gave 'no usable triangles')."""
    from vegbake.examples import write_example

    obj, _ = write_example(tmp_path / "tree.obj", "small", 0)
    out = tmp_path / "packed.glb"
    gltfpack("-i", obj, "-o", out, *flags)
    doc = GltfData.open(out)
    assert "EXT_meshopt_compression" in doc.required_extensions()
    modes = {(bv["extensions"]["EXT_meshopt_compression"]["mode"],
              bv["extensions"]["EXT_meshopt_compression"]["byteStride"])
             for bv in doc.json["bufferViews"] if "extensions" in bv}
    assert ("TRIANGLES", 2) in modes
    ref, got = load_tree(obj), load_tree(out)
    size = np.ptp(ref.trunk.positions, axis=0).max()
    for name in ("trunk", "leaves"):
        a = canonical_triangles(np.asarray(getattr(ref, name).positions, np.float64)[
            np.asarray(getattr(ref, name).faces)], 12)
        b, moved = mapped_triangles(getattr(ref, name), getattr(got, name))
        assert moved <= 1e-4 * size
        assert len(b) == len(a) and (b == a).all(), name
    code, _, err = run_cli(["build", str(out), "-o", str(tmp_path / "out.glb"), "--no-ao", "-q"])
    assert code == 0, err


# ------------------------------------------------------------- 2. meshopt rules before decoding


def attr_doc(stride, filt, count=16, mode="ATTRIBUTES", **bv_extra):
    """A POSITION-less file whose one accessor reads a meshopt view (for the rules)."""
    d = Doc()
    d.require("EXT_meshopt_compression")
    raw = np.arange(count * stride, dtype=np.uint8) if mode == "ATTRIBUTES" else None
    enc = mo.encode_vertex_buffer(raw.reshape(count, stride).view(np.uint8), count, stride) \
        if raw is not None and stride % 4 == 0 and stride <= 256 else b"\xa0" + b"\0" * 64
    bv = d.meshopt_view(enc, count, stride, mode)
    ext = d.json["bufferViews"][bv]["extensions"]["EXT_meshopt_compression"]
    if filt is not None:
        ext["filter"] = filt
    d.json["bufferViews"][bv].update(bv_extra)
    d.json["accessors"].append({"bufferView": bv, "componentType": 5121, "count": count,
                                "type": "VEC4" if mode == "ATTRIBUTES" else "SCALAR",
                                "normalized": True})
    return d


@pytest.mark.parametrize("stride, filt, mode, count, words", [
    (4, "QUATERNION", "ATTRIBUTES", 16, "QUATERNION filter needs byteStride 8"),
    (12, "OCTAHEDRAL", "ATTRIBUTES", 16, "OCTAHEDRAL filter needs byteStride 4 or 8"),
    (16, "OCTAHEDRAL", "ATTRIBUTES", 16, "OCTAHEDRAL filter needs byteStride 4 or 8"),
    (6, "EXPONENTIAL", "ATTRIBUTES", 16, "multiple of 4"),
    (6, None, "ATTRIBUTES", 16, "multiple of 4"),
    (260, None, "ATTRIBUTES", 4, "multiple of 4 up to 256"),
    (3, None, "TRIANGLES", 6, "must be 2 or 4"),
    (8, None, "INDICES", 6, "must be 2 or 4"),
    (2, "OCTAHEDRAL", "TRIANGLES", 6, "cannot have the filter"),
    (2, None, "TRIANGLES", 7, "not divisible by 3"),
    (4, "BOGUS", "ATTRIBUTES", 16, "filter 'BOGUS'"),
    (4, None, "STRIPS", 16, "mode 'STRIPS'"),
])
def test_meshopt_forbidden_combinations_are_refused_before_decoding(tmp_path, stride, filt, mode,
                                                                      count, words):
    """The C decoder asserts (SIGABRT) or writes past its buffer on these; run in a child so a
    crash fails the test instead of killing pytest."""
    d = attr_doc(stride, filt, count, mode)
    d.json["bufferViews"][0].pop("byteStride", None)  # (260 is also past glTF's 252)
    path = write(d, tmp_path)
    code = ("import sys; from vegbake.io.gltf_data import GltfData\n"
            "from vegbake.errors import VegbakeError\n"
            "try:\n"
            f"    GltfData.open({str(path)!r}).accessor(0)\n"
            "except VegbakeError as e:\n"
            "    print(e.one_line()); sys.exit(2)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-500:])
    line = proc.stdout.strip()
    assert "\n" not in line and words in line and "bufferView 0" in line and "t.glb" in line


@pytest.mark.parametrize("change, words", [
    ({"byteLength": 16 * 8 + 4}, "not count x byteStride"),
    ({"byteStride": 8}, "differs from the bufferView's"),
])
def test_meshopt_parent_bufferview_must_match(tmp_path, change, words):
    d = attr_doc(4, None, 16, **change)
    d.json["accessors"][0]["count"] = 8  # within the bufferView whatever its stride
    with pytest.raises(VegbakeError) as ei:
        GltfData.open(write(d, tmp_path)).accessor(0)
    assert words in one_line(ei)


def test_meshopt_quaternion_stride_8_still_decodes(tmp_path):
    """The allowed combination decodes: quaternions encoded by meshoptimizer's own filter."""
    import ctypes

    from meshoptimizer._loader import lib

    rng = np.random.default_rng(3)
    q = rng.normal(size=(16, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    enc = np.zeros(16 * 8, np.uint8)
    fn = lib.meshopt_encodeFilterQuat
    fn.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t, ctypes.c_int,
                   ctypes.c_void_p]
    fn.restype = None
    fn(enc.ctypes.data, 16, 8, 12, q.ctypes.data)
    d = Doc()
    d.require("EXT_meshopt_compression")
    bv = d.meshopt_view(mo.encode_vertex_buffer(enc.reshape(16, 8), 16, 8), 16, 8, "ATTRIBUTES")
    d.json["bufferViews"][bv]["extensions"]["EXT_meshopt_compression"]["filter"] = "QUATERNION"
    d.json["accessors"].append({"bufferView": bv, "componentType": 5122, "count": 16,
                                "type": "VEC4", "normalized": True})
    got = GltfData.open(write(d, tmp_path)).accessor(0, as_float=True)
    sign = np.sign((got * q).sum(axis=1, keepdims=True))
    np.testing.assert_allclose(got * sign, q, atol=2e-3)


# --------------------------------------------------------------------------- 4. malformed objects


def _tree_doc():
    d = Doc()
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    pa, ia = d.accessor(v, minmax=True), d.accessor(f.reshape(-1))
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": pa}, "indices": ia,
                                  "material": d.material("bark")}]))
    tree_with_leaves(d, v, f)
    return d


def _prim(j):
    return j["meshes"][0]["primitives"][0]


MALFORMED = {
    "meshes-is-a-string": (lambda j: j.update(meshes="x"), "meshes is 'x'"),
    "mesh-is-a-string": (lambda j: j["meshes"].__setitem__(0, "x"), "meshes[0] is 'x'"),
    "primitives-is-an-object": (lambda j: j["meshes"][0].update(primitives={}), "primitives"),
    "primitive-is-a-list": (lambda j: j["meshes"][0]["primitives"].__setitem__(0, []),
                            "primitives[0] is []"),
    "attributes-is-a-string": (lambda j: _prim(j).update(attributes="x"), "attributes"),
    "position-is-a-string": (lambda j: _prim(j)["attributes"].update(POSITION="0"),
                             "POSITION is '0'"),
    "position-is-negative": (lambda j: _prim(j)["attributes"].update(POSITION=-1), "POSITION"),
    "indices-is-a-float": (lambda j: _prim(j).update(indices=1.0), "indices is 1.0"),
    "indices-is-a-list": (lambda j: _prim(j).update(indices=[1]), "indices is [1]"),
    "indices-are-float-positions": (lambda j: _prim(j).update(indices=0), "unsigned"),
    "accessor-past-its-bufferview": (lambda j: j["accessors"][0].update(count=100), "needs bytes"),
    "accessor-count-negative": (lambda j: j["accessors"][0].update(count=-3), "count is -3"),
    "accessor-type-is-a-list": (lambda j: j["accessors"][0].update(type=["VEC3"]), "type"),
    "componenttype-is-a-list": (lambda j: j["accessors"][0].update(componentType=[5126]),
                                "componentType"),
    "bufferview-past-its-buffer": (lambda j: j["bufferViews"][0].update(byteLength=10 ** 6),
                                   "bytes 0..1000000"),
    "bufferview-length-negative": (lambda j: j["bufferViews"][0].update(byteLength=-4),
                                   "byteLength is -4"),
    "bufferview-extensions-string": (lambda j: j["bufferViews"][0].update(extensions="x"),
                                     "extensions"),
    "node-is-a-string": (lambda j: j["nodes"].__setitem__(0, "x"), "nodes[0] is 'x'"),
    "children-is-a-string": (lambda j: j["nodes"][0].update(children="1"), "children"),
    "node-mesh-is-a-string": (lambda j: j["nodes"][0].update(mesh="0"), "mesh is '0'"),
    "scenes-is-an-object": (lambda j: j.update(scenes={}), "scenes"),
    "scene-is-a-string": (lambda j: j.update(scene="0"), "scene is '0'"),
    "scene-nodes-is-a-string": (lambda j: j["scenes"][0].update(nodes="x"), "nodes"),
    "asset-is-a-string": (lambda j: j.update(asset="2.0"), "asset"),
    "material-is-a-string": (lambda j: j["materials"].__setitem__(0, "x"), "materials[0]"),
    "primitive-material-string": (lambda j: _prim(j).update(material="0"), "material is '0'"),
    "extensionsrequired-string": (lambda j: j.update(extensionsRequired="KHR_x"),
                                  "extensionsRequired"),
    "sparse-is-a-list": (lambda j: j["accessors"][0].update(sparse=[]), "sparse"),
    "matrix-is-a-string": (lambda j: j["nodes"][0].update(matrix="x"), "matrix"),
    "extensions-is-a-list": (lambda j: j.update(extensions=[]), "extensions"),
    "pbr-is-a-string": (lambda j: j["materials"][0].update(pbrMetallicRoughness="x"),
                        "pbrMetallicRoughness"),
    "mode-is-a-string": (lambda j: _prim(j).update(mode="4"), "mode is '4'"),
}


def malformed_file(tmp_path, case):
    import struct

    d = _tree_doc()
    d.glb()
    MALFORMED[case][0](d.json)
    js = json.dumps(d.json).encode()
    js += b" " * (-len(js) % 4)
    blob = bytes(d.bin)
    data = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(blob)) \
        + struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) \
        + blob
    path = tmp_path / f"{case}.glb"
    path.write_bytes(data)
    return path


def _command(cmd, path, tmp_path):
    return {"build": ["build", str(path), "-o", str(tmp_path / "o.glb"), "--no-ao"],
            "inspect": ["inspect", str(path)],
            "view": ["view", str(path), "--screenshot", str(tmp_path / "s.png")],
            "check": ["check", str(path)]}[cmd]


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_gltf_is_one_line_for_every_command(tmp_path, case):
    """build, inspect, view and check read through vegbake/io (gltf_check.py): one line naming
    the file and the JSON path, exit 2, nothing written; was AttributeError, TypeError,
    KeyError or IndexError tracebacks, or exit 0 with a wrong summary (inspect)."""
    path = malformed_file(tmp_path, case)
    words = MALFORMED[case][1]
    for cmd in ("build", "inspect", "view", "check"):
        code, out, err = run_cli(_command(cmd, path, tmp_path))
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "Traceback" not in err, (cmd, code, err[-600:])
        assert path.name in lines[0] and words in lines[0], (cmd, lines[0])
        assert not (tmp_path / "o.glb").exists() and not (tmp_path / "s.png").exists()


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_deeply_nested_json_is_one_line(tmp_path, suffix):
    """100 000 nested arrays in extras: json.loads raised RecursionError (a traceback)."""
    import struct

    d = _tree_doc()
    d.glb()
    text = json.dumps(d.json)[:-1] + ', "extras": ' + "[" * 100000 + "]" * 100000 + "}"
    if suffix == ".gltf":
        import base64

        text = text.replace('"buffers": [{"byteLength"', '"buffers": [{"uri": "data:application/'
                            'octet-stream;base64,' + base64.b64encode(bytes(d.bin)).decode()
                            + '", "byteLength"', 1)
        path = tmp_path / "deep.gltf"
        path.write_text(text)
    else:
        js = text.encode() + b" " * (-len(text) % 4)
        blob = bytes(d.bin)
        path = tmp_path / "deep.glb"
        path.write_bytes(struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(blob))
                         + struct.pack("<II", len(js), 0x4E4F534A) + js
                         + struct.pack("<II", len(blob), 0x004E4942) + blob)
    for cmd in ("build", "inspect", "view", "check"):
        code, _, err = run_cli(_command(cmd, path, tmp_path))
        assert code == 2 and len(err.strip().splitlines()) == 1, (cmd, err[-600:])
        assert "nested too deeply" in err and path.name in err, (cmd, err)
