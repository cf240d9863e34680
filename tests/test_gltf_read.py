"""The glTF reader against files built from the specification's rules (tests/gltf_make.py).

Scene graph transforms, sparse accessors, normalized integers, KHR_mesh_quantization,
strips and fans, EXT_meshopt_compression, required extensions, hostile indices, and
vegbake's own output fed back in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gltf_make import Doc, box
from vegbake.errors import InputError, InvalidMeshError, VegbakeError
from vegbake.io.gltf_data import GltfData, node_local_matrix, normalized_to_float, \
    triangles_from_mode
from vegbake.io.load import load_tree
from vegbake.pipeline import Context


def tree_doc(trunk_pos=None, **trunk_attrs):
    """A trunk box (node 'Trunk') and a leaf quad (node 'Leaves')."""
    d = Doc()
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0)) if trunk_pos is None else trunk_pos
    attrs = {"POSITION": d.accessor(v, minmax=True), **trunk_attrs}
    bark = d.material("bark")
    d.node("Trunk", d.mesh("TrunkMesh", [{"attributes": attrs, "indices": d.accessor(f.reshape(-1)),
                                         "material": bark}]))
    return d


def add_leaves(d, mode=4, **extra):
    quad = np.array([[0, 2, 0], [0.3, 2, 0], [0.3, 2.3, 0], [0, 2.3, 0]], np.float32)
    if mode == 4:
        idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    elif mode == 5:
        idx = np.array([0, 1, 3, 2], np.uint16)  # strip: (0 1 3), (3 1 2) -> same quad
    else:
        idx = np.array([0, 1, 2, 3], np.uint16)  # fan: (0 1 2), (0 2 3)
    prim = {"attributes": {"POSITION": d.accessor(quad, minmax=True), **extra},
            "indices": d.accessor(idx), "mode": mode, "material": d.material("leaf")}
    d.node("Leaves", d.mesh("LeafMesh", [prim]))
    return quad


def load(d, tmp_path, name="t.glb", **kw):
    path = tmp_path / name
    path.write_bytes(d.glb())
    return load_tree(path, **kw)


def one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and len(text) < 400
    return text


def test_node_graph_transforms_compose(tmp_path):
    d = Doc()
    v, f = box()
    mesh = d.mesh("TrunkMesh", [{"attributes": {"POSITION": d.accessor(v, minmax=True)},
                                 "indices": d.accessor(f.reshape(-1))}])
    child = d.node("Trunk", mesh, root=False, translation=[0, 1, 0], scale=[1, 2, 1])
    half = math.sqrt(0.5)
    d.node("Root", children=[child], rotation=[0, half, 0, half], translation=[5, 0, 0])
    tree = load(d, tmp_path)
    r = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)  # 90 degrees about +Y
    expect = (v.astype(float) * [1, 2, 1] + [0, 1, 0]) @ r.T + [5, 0, 0]
    got = tree.trunk.positions
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expect, axis=0), atol=1e-6)
    # matrix form equals TRS form
    m = node_local_matrix({"matrix": list(node_local_matrix(
        {"translation": [1, 2, 3], "rotation": [0, half, 0, half], "scale": [2, 2, 2]}).T.reshape(-1))})
    np.testing.assert_allclose(m[:3, 3], [1, 2, 3])


def test_sparse_accessor_values_are_applied(tmp_path):
    d = Doc()
    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    top = np.flatnonzero(v[:, 1] > 1)
    moved = v[top].copy()
    moved[:, 1] = 4.02
    pos = d.sparse(v, top, moved)
    d.json["accessors"][pos]["min"] = [float(x) for x in v.min(0)]
    d.json["accessors"][pos]["max"] = [0.1, 4.02, 0.1]
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": pos},
                                  "indices": d.accessor(f.reshape(-1))}]))
    tree = load(d, tmp_path)
    assert tree.trunk.positions[:, 1].max() == pytest.approx(4.02, abs=1e-6)


def test_sparse_without_buffer_view_starts_from_zeros(tmp_path):
    d = Doc()
    v, f = box()
    pos = d.sparse((8, 3), np.arange(8), v)
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": pos},
                                  "indices": d.accessor(f.reshape(-1))}]))
    tree = load(d, tmp_path)
    np.testing.assert_allclose(np.sort(tree.trunk.positions, 0), np.sort(v, 0), atol=1e-7)


@pytest.mark.parametrize("dtype,scale", [(np.uint16, 65535), (np.uint8, 255)])
def test_normalized_uvs(tmp_path, dtype, scale):
    v, f = box()
    uv = np.random.default_rng(1).random((8, 2))
    codes = np.round(uv * scale).astype(dtype)
    d = Doc()
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": d.accessor(v, minmax=True),
                                                 "TEXCOORD_0": d.accessor(codes, normalized=True)},
                                  "indices": d.accessor(f.reshape(-1))}]))
    tree = load(d, tmp_path)
    m = tree.trunk
    # every output vertex's uv is the decoded code of the source vertex at that position
    for p, t in zip(m.positions, m.uvs):
        k = int(np.flatnonzero(np.all(np.abs(v - p) < 1e-6, axis=1))[0])
        np.testing.assert_allclose(t, codes[k] / scale, atol=1e-12)
    assert m.uvs.max() <= 1.0


def test_normalized_signed_decoding_clamps_at_minus_one():
    a = np.array([[-128, -127, 0, 127]], np.int8)
    np.testing.assert_allclose(normalized_to_float(a), [[-1, -1, 0, 1]])


def test_khr_mesh_quantization_dequantized_by_node_transform(tmp_path):
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    lo, hi = v.min(0), v.max(0)
    step = (hi - lo) / 65535.0
    q = np.round((v - lo) / step - 32768).astype(np.int16)
    normals = np.tile(np.array([0, 127, 0], np.int8), (8, 1))
    d = Doc()
    d.require("KHR_mesh_quantization")
    mesh = d.mesh("T", [{"attributes": {"POSITION": d.accessor(q, minmax=True, stride=8),
                                        "NORMAL": d.accessor(normals, normalized=True, stride=4)},
                         "indices": d.accessor(f.reshape(-1))}])
    d.node("Trunk", mesh, translation=[float(x) for x in lo + 32768 * step],
           scale=[float(x) for x in step])
    tree = load(d, tmp_path)
    assert np.abs(tree.trunk.positions).max() < 2.01  # not tens of thousands
    np.testing.assert_allclose(np.sort(tree.trunk.positions, 0), np.sort(v, 0), atol=1e-4)


@pytest.mark.parametrize("mode", [5, 6])
def test_strip_and_fan_leaves_are_kept(tmp_path, mode):
    d = tree_doc()
    quad = add_leaves(d, mode)
    tree = load(d, tmp_path)
    assert tree.leaves is not None and tree.leaves.n_faces == 2
    p = tree.leaves.positions[tree.leaves.faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(n[:, 2] > 0)  # strip parity keeps both triangles facing +Z
    np.testing.assert_allclose(np.sort(tree.leaves.positions, 0), np.sort(quad, 0))


def test_triangles_from_mode_counts():
    assert triangles_from_mode(np.arange(7), 5).shape == (5, 3)
    assert triangles_from_mode(np.arange(7), 6).tolist()[-1] == [0, 5, 6]
    assert triangles_from_mode(np.arange(7), 4).shape == (2, 3)
    assert triangles_from_mode(np.arange(7), 1) is None


def test_meshopt_compressed_buffers_decode(tmp_path):
    mo = pytest.importorskip("meshoptimizer")
    v, f = box((0.2, 2.0, 0.2), (0, 1, 0))
    d = Doc()
    d.require("EXT_meshopt_compression")
    enc_v = mo.encode_vertex_buffer(np.ascontiguousarray(v), len(v), 12)
    enc_i = mo.encode_index_buffer(f.reshape(-1).astype(np.uint32), f.size, len(v))

    bv_v = d.meshopt_view(enc_v, len(v), 12, "ATTRIBUTES")
    bv_i = d.meshopt_view(enc_i, f.size, 4, "TRIANGLES")
    d.json["accessors"] += [
        {"bufferView": bv_v, "componentType": 5126, "count": 8, "type": "VEC3",
         "min": v.min(0).tolist(), "max": v.max(0).tolist()},
        {"bufferView": bv_i, "componentType": 5125, "count": f.size, "type": "SCALAR"}]
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": 0}, "indices": 1}]))
    tree = load(d, tmp_path)
    assert tree.trunk.n_faces == 12
    np.testing.assert_allclose(np.sort(tree.trunk.positions, 0), np.sort(v, 0), atol=1e-7)
    # corrupt the compressed bytes: a one-line error, not garbage
    d.bin[4:8] = b"\xff\xff\xff\xff"
    d.bin[0] = 0x00
    with pytest.raises(VegbakeError) as ei:
        load(d, tmp_path, "bad.glb")
    assert "meshopt" in one_line(ei)


@pytest.mark.parametrize("ext", ["KHR_unknown_geometry", "EXT_unknown_thing"])
def test_unknown_required_extension_is_refused(tmp_path, ext):
    d = tree_doc()
    d.require(ext)
    with pytest.raises(InputError) as ei:
        load(d, tmp_path)
    text = one_line(ei)
    assert ext in text and "t.glb" in text


def test_material_only_required_extension_is_fine(tmp_path):
    d = tree_doc()
    d.require("KHR_materials_transmission")
    assert load(d, tmp_path).trunk.n_faces == 12


@pytest.mark.parametrize("hack,word", [
    (lambda j: j["nodes"][0].update(children=[0]), "own child"),
    (lambda j: j["accessors"][0].update(count=10 ** 6), "needs"),
    (lambda j: j["accessors"][1].update(componentType=5127), "componentType"),
    (lambda j: j["meshes"][0]["primitives"][0].update(indices=99), "out of range"),
    (lambda j: j["bufferViews"][0].update(byteOffset=10 ** 9), "bytes"),
    (lambda j: j["nodes"][0].update(matrix=[1, 2]), "matrix"),
    (lambda j: j["asset"].update(version="1.0"), "version"),
])
def test_hostile_json_is_one_line(tmp_path, hack, word):
    d = tree_doc()
    d.glb()
    hack(d.json)
    with pytest.raises(VegbakeError) as ei:
        load(d, tmp_path)
    assert word in one_line(ei)


def test_index_past_vertices_is_refused(tmp_path):
    d = Doc()
    v, f = box()
    f = f.copy()
    f[0, 0] = 50
    d.node("Trunk", d.mesh("T", [{"attributes": {"POSITION": d.accessor(v)},
                                  "indices": d.accessor(f.reshape(-1))}]))
    with pytest.raises(InvalidMeshError) as ei:
        load(d, tmp_path)
    assert "out of range" in one_line(ei)


def test_vegbakes_own_glb_round_trips(tmp_path):
    from vegbake.cli.build import build_tree
    from vegbake.bake.stages import BakeOptions
    from vegbake.examples import write_example
    from vegbake.io.gltf_write import write_glb_bytes

    obj, _ = write_example(tmp_path / "t.obj", "small", 0)
    ctx = Context(progress=False, verbosity=0)
    tree = build_tree(obj, bake=BakeOptions(ao=False, hl2=False), ctx=ctx)
    glb = tmp_path / "t.glb"
    glb.write_bytes(write_glb_bytes(tree))
    back = load_tree(glb)
    for label in ("trunk", "leaves"):
        a, b = getattr(tree, label), getattr(back, label)
        assert a.n_vertices == b.n_vertices and a.n_faces == b.n_faces
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_allclose(b.positions, a.positions, atol=2e-6 * np.abs(a.positions).max())
        np.testing.assert_allclose(b.uvs, a.uvs, atol=1.0 / 65535)  # 16-bit normalized UVs
        np.testing.assert_allclose(b.normals, a.normals, atol=1e-6)
    leaf_uv = back.leaves.uvs  # stored as normalized 16-bit codes: decoded to [0, 1]
    assert 0.0 <= leaf_uv.min() and leaf_uv.max() <= 1.0 and leaf_uv.max() > 0.5


def test_gltf_data_reads_external_and_data_uri_buffers(tmp_path):
    import base64
    import json

    v, f = box()
    blob = v.tobytes() + f.reshape(-1).tobytes()
    doc = {"asset": {"version": "2.0"},
           "buffers": [{"byteLength": len(blob), "uri": "b.bin"},
                       {"byteLength": len(blob),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteLength": 96}, {"buffer": 1, "byteOffset": 96, "byteLength": 72}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "nodes": [{"name": "Trunk", "mesh": 0}]}
    (tmp_path / "b.bin").write_bytes(blob)
    (tmp_path / "t.gltf").write_text(json.dumps(doc))
    g = GltfData.open(tmp_path / "t.gltf")
    np.testing.assert_array_equal(g.accessor(0), v)
    assert load_tree(tmp_path / "t.gltf").trunk.n_faces == 12
