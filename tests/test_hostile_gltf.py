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
@pytest.mark.parametrize("flags", [["-cc"], ["-c", "-noq"], ["-cc", "-vp", "16"],
                                   ["-cc", "-vpf"]])
def test_gltfpack_output_reads_as_the_same_triangles(tmp_path, flags):
    """gltfpack (real tool) writes 16-bit meshopt indices, quantized positions (KHR_mesh_
    quantization, node scale), octahedral normals, and with -vpf float positions through the
    EXPONENTIAL filter; vegbake reads every triangle of it as the source OBJ's (the 16-bit
    indices once gave 'no usable triangles')."""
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


# ------------------------------------------------------ 3. content vegbake applies or refuses

QUAD = np.array([[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0], [0, 0.3, 0]], np.float32)
QUAD_IDX = np.array([0, 1, 2, 0, 2, 3], np.uint16)


def trunk_doc():
    d = Doc()
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": d.accessor(v, minmax=True)},
                                  "indices": d.accessor(f.reshape(-1)),
                                  "material": d.material("bark")}]))
    return d, v, f


def leaf_prim(d, **extra):
    return {"attributes": {"POSITION": d.accessor(QUAD, minmax=True)},
            "indices": d.accessor(QUAD_IDX), "material": d.material("leaf"), **extra}


def instances(k=12, seed=0):
    rng = np.random.default_rng(seed)
    t = np.c_[rng.uniform(-1, 1, k), rng.uniform(1.5, 2.5, k), rng.uniform(-1, 1, k)]
    q = rng.normal(size=(k, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    s = rng.uniform(0.5, 1.5, (k, 3))
    return t.astype(np.float32), q.astype(np.float32), s.astype(np.float32)


def expected_instances(t, q, s, node_m=np.eye(4)):
    from vegbake.io.gltf_scene import quaternion_matrices

    r = quaternion_matrices(q.astype(np.float64))
    out = []
    for k in range(len(t)):
        p = (QUAD.astype(np.float64) * s[k]) @ r[k].T + t[k]
        out.append(p @ node_m[:3, :3].T + node_m[:3, 3])
    return np.concatenate(out), np.concatenate([QUAD_IDX.reshape(-1, 3) + 4 * k
                                                for k in range(len(t))])


@pytest.mark.parametrize("quantized_rotation", [False, True])
@pytest.mark.parametrize("required", [False, True])
def test_gpu_instancing_is_applied(tmp_path, quantized_rotation, required):
    """12 instances of a leaf quad: 24 triangles where each instance's T * R * S (inside the
    node's transform) put them; the reader drew the mesh once (2 triangles) and dropped the
    rest, or refused the file when the extension was required."""
    d, *_ = trunk_doc()
    t, q, s = instances()
    rot = d.accessor(np.round(q * 32767).astype(np.int16), normalized=True) \
        if quantized_rotation else d.accessor(q)
    leaves = d.node("Leaves", d.mesh("L", [leaf_prim(d)]), translation=[0.0, 0.5, 0.0],
                    scale=[2.0, 2.0, 2.0])
    d.json["nodes"][leaves]["extensions"] = {"EXT_mesh_gpu_instancing": {"attributes": {
        "TRANSLATION": d.accessor(t), "ROTATION": rot, "SCALE": d.accessor(s)}}}
    d.json.setdefault("extensionsUsed", []).append("EXT_mesh_gpu_instancing")
    if required:
        d.require("EXT_mesh_gpu_instancing")
    if quantized_rotation:
        d.require("KHR_mesh_quantization")
    tree = load_tree(write(d, tmp_path))
    node_m = np.diag([2.0, 2.0, 2.0, 1.0])
    node_m[1, 3] = 0.5
    qq = np.round(q * 32767) / 32767 if quantized_rotation else q
    p, f = expected_instances(t, qq, s, node_m)
    assert tree.leaves.n_faces == 24
    np.testing.assert_array_equal(triangles_of(tree.leaves), canonical_triangles(p[f]))


@requires_gltfpack()
def test_gpu_instancing_made_by_gltfpack_reads_like_the_copies(tmp_path):
    """gltfpack -mi turns 12 nodes sharing one leaf mesh into one node with
    EXT_mesh_gpu_instancing (real tool); vegbake reads the same 24 triangles from both."""
    d, *_ = trunk_doc()
    t, q, s = instances()
    mesh = d.mesh("L", [leaf_prim(d)])
    for k in range(len(t)):
        d.node(f"Leaves{k}", mesh, translation=t[k].tolist(), rotation=q[k].tolist(),
               scale=s[k].tolist())
    for mat, colour in zip(d.json["materials"], ([0.4, 0.3, 0.2, 1], [0.2, 0.5, 0.1, 1])):
        mat["pbrMetallicRoughness"] = {"baseColorFactor": colour}  # (else gltfpack merges them)
    copies = write(d, tmp_path, "copies.glb")
    packed = tmp_path / "packed.glb"
    gltfpack("-i", copies, "-o", packed, "-mi", "-noq")
    doc = GltfData.open(packed)
    assert any("EXT_mesh_gpu_instancing" in (n.get("extensions") or {})
               for n in doc.json["nodes"])
    from vegbake.io.gltf_read import read_gltf

    from scipy.spatial import cKDTree

    def leaves(path):
        src = read_gltf(path)
        tri = np.concatenate([p.corners[..., 0] for p in src.parts if p.material == "leaf"])
        return np.asarray(src.positions, np.float64), tri

    pa, ta = leaves(copies)
    pb, tb = leaves(packed)
    dist, j = cKDTree(pa).query(pb)
    assert len(tb) == 24 and dist.max() < 1e-4  # gltfpack stores the rotations in 16 bits
    np.testing.assert_array_equal(canonical_triangles(pa[j[tb]], 12),
                                  canonical_triangles(pa[ta], 12))


@pytest.mark.parametrize("where", ["mesh", "node", "sparse"])
def test_morph_target_default_weights_are_applied(tmp_path, where):
    """A leaf quad with two morph targets and default weights: the positions (and normals)
    the weights give; the reader read the base shape."""
    d, *_ = trunk_doc()
    lift = np.tile(np.float32([0, 0, 0.2]), (4, 1))
    bend = np.array([[0, 0, 0], [0, 0.1, 0], [0, 0.1, 0], [0, 0, 0]], np.float32)
    nrm = d.accessor(np.tile(np.float32([0, 0, 1]), (4, 1)))
    dn = d.accessor(np.tile(np.float32([1, 0, 0]), (4, 1)))
    if where == "sparse":  # glTF-Transform writes sparse targets: only the moved vertices
        t1 = d.sparse((4, 3), [1, 2], bend[[1, 2]])
    else:
        t1 = d.accessor(bend)
    prim = leaf_prim(d, targets=[{"POSITION": d.accessor(lift), "NORMAL": dn},
                                 {"POSITION": t1}])
    prim["attributes"]["NORMAL"] = nrm
    m = d.mesh("L", [prim])
    weights = [0.5, 1.0]
    if where == "node":
        d.json["meshes"][m]["weights"] = [0.0, 0.0]  # overridden by the node's
        d.node("Leaves", m, translation=[0, 2, 0], weights=weights)
    else:
        d.json["meshes"][m]["weights"] = weights
        d.node("Leaves", m, translation=[0, 2, 0])
    tree = load_tree(write(d, tmp_path))
    want = QUAD + 0.5 * lift + 1.0 * bend + [0, 2, 0]
    np.testing.assert_allclose(np.sort(tree.leaves.positions, 0), np.sort(want, 0), atol=1e-6)
    n = np.array([0.5, 0, 1.0]) / np.linalg.norm([0.5, 0, 1.0])
    got_n = tree.leaves.normals if tree.leaves.normals is not None else None
    if got_n is not None:
        np.testing.assert_allclose(np.abs(got_n @ n), 1.0, atol=1e-5)


def test_morph_weights_count_mismatch_is_one_line(tmp_path):
    d, *_ = trunk_doc()
    prim = leaf_prim(d, targets=[{"POSITION": d.accessor(QUAD)}])
    m = d.mesh("L", [prim])
    d.json["meshes"][m]["weights"] = [0.5, 0.5]
    d.node("Leaves", m)
    with pytest.raises(VegbakeError) as ei:
        load_tree(write(d, tmp_path))
    assert "1 morph targets and 2 weights" in one_line(ei)


def _skinned(d, v, f, joint_nodes, ibm, joints, weights, mesh_node_trs):
    attrs = {"POSITION": d.accessor(v, minmax=True), "JOINTS_0": d.accessor(joints),
             "WEIGHTS_0": d.accessor(weights)}
    mesh = d.mesh("Skinned", [{"attributes": attrs, "indices": d.accessor(f.reshape(-1)),
                               "material": d.material("bark")}])
    skin = {"joints": joint_nodes}
    if ibm is not None:
        skin["inverseBindMatrices"] = d.accessor(
            np.ascontiguousarray(np.asarray(ibm, np.float32).transpose(0, 2, 1)).reshape(-1, 16))
    d.json.setdefault("skins", []).append(skin)
    return d.node("Trunk", mesh, **mesh_node_trs)


def test_skinned_mesh_is_posed_by_its_joints_not_its_node(tmp_path):
    """Spec 3.7.3: the skinned mesh node's transform is ignored; the vertices are where the
    joints put them.  The reader moved the trunk by its node (100 m off) and ignored the
    joints."""
    d = Doc()
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    j0 = d.node("Root", translation=[0.0, 0.0, 0.0])
    j1 = d.node("Top", translation=[0.0, 1.0, 0.0], root=False)
    d.json["nodes"][j0]["children"] = [j1]
    # bind pose: joint 1 at y = 1; the file's pose turns it 90 degrees about z
    d.json["nodes"][j1]["rotation"] = [0.0, 0.0, float(np.sin(np.pi / 4)), float(np.cos(np.pi / 4))]
    ibm = np.stack([np.eye(4), np.eye(4)])
    ibm[1, 1, 3] = -1.0  # inverse of the bind world matrix of joint 1 (translation y = 1)
    upper = v[:, 1] > 1.0
    joints = np.zeros((8, 4), np.uint8)
    joints[upper, 0] = 1
    weights = np.zeros((8, 4), np.float32)
    weights[:, 0] = 1.0
    node = _skinned(d, v, f, [j0, j1], ibm, joints, weights,
                    {"translation": [100.0, 0.0, 0.0], "root": True})
    d.json["nodes"][node]["skin"] = 0
    tree = load_tree(write(d, tmp_path))
    want = v.astype(np.float64).copy()
    rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    want[upper] = (want[upper] - [0, 1, 0]) @ rz.T + [0, 1, 0]
    np.testing.assert_allclose(np.sort(tree.trunk.positions, 0), np.sort(want, 0), atol=1e-6)


def test_skinned_mesh_at_its_bind_pose_is_the_mesh(tmp_path):
    """Joints at their bind pose (IBM = inverse of the joint world matrix): the mesh as
    stored, whatever the mesh node's own transform."""
    d = Doc()
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    j0 = d.node("J", translation=[3.0, 4.0, 5.0])
    ibm = np.eye(4)[None].copy()
    ibm[0, :3, 3] = [-3.0, -4.0, -5.0]
    node = _skinned(d, v, f, [j0], ibm, np.zeros((8, 4), np.uint16),
                    np.tile(np.float32([1, 0, 0, 0]), (8, 1)),
                    {"scale": [10.0, 10.0, 10.0]})
    d.json["nodes"][node]["skin"] = 0
    tree = load_tree(write(d, tmp_path))
    np.testing.assert_allclose(np.sort(tree.trunk.positions, 0), np.sort(v, 0), atol=1e-6)


@pytest.mark.parametrize("codec, words", [
    ("KHR_draco_mesh_compression", "Draco bufferView 0 cannot be decoded"),  # decoded (DracoPy)
    ("EXT_draco_mesh_compression", "EXT_draco_mesh_compression"),             # refused by name
])
def test_draco_primitive_without_decodable_data_is_one_line(tmp_path, codec, words):
    """A Draco primitive (extension used, not required, as some exporters write): its
    accessors have no data of their own, which read as zeros ('no usable triangles'); now the
    Draco data is decoded, or an unknown codec is refused by name."""
    d, *_ = trunk_doc()
    prim = leaf_prim(d)
    a = prim["attributes"]["POSITION"]
    del d.json["accessors"][a]["bufferView"]
    prim["extensions"] = {codec: {"bufferView": 0, "attributes": {"POSITION": 0}}}
    d.json["extensionsUsed"] = [codec]
    d.node("Leaves", d.mesh("L", [prim]))
    with pytest.raises(VegbakeError) as ei:
        load_tree(write(d, tmp_path))
    assert words in one_line(ei)


def test_view_refuses_what_it_does_not_draw_and_build_applies_it(tmp_path):
    """The viewer draws each mesh once at rest: on instancing, skins or weighted morph targets
    it says so in one line (it drew one instance, the unposed skin, the base shape); `vegbake
    build` applies them, and the viewer draws the result."""
    d, *_ = trunk_doc()
    t, q, s = instances(4)
    leaves = d.node("Leaves", d.mesh("L", [leaf_prim(d)]))
    d.json["nodes"][leaves]["extensions"] = {"EXT_mesh_gpu_instancing": {"attributes": {
        "TRANSLATION": d.accessor(t), "ROTATION": d.accessor(q), "SCALE": d.accessor(s)}}}
    src = write(d, tmp_path)
    code, _, err = run_cli(["view", str(src), "--screenshot", str(tmp_path / "s.png")])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "EXT_mesh_gpu_instancing" in err and "vegbake build" in err
    out = tmp_path / "out.glb"
    code, _, err = run_cli(["build", str(src), "-o", str(out), "--no-ao", "-q"])
    assert code == 0, err
    from vegbake.viewer.gltf import load_scene

    scene = load_scene(out)
    leaf = [p for p in scene.primitives if p.is_leaves]
    assert sum(len(p.indices) // 3 for p in leaf) == 8
