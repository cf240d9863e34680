"""Tests for vegbake.io.load (OBJ, glTF/GLB, PLY -> Tree)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from vegbake.errors import InputError, InvalidMeshError, OptionsError, VegbakeError
from vegbake.io import load as load_mod
from vegbake.io.load import LoadOptions, load_tree
from vegbake.pipeline import Context

# two tris (a quad) of trunk with uv + normals, one leaf quad with other uv/normals
TWO_OBJECTS = """\
# two objects, each with its own uvs and normals
mtllib tree.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 2 0
v 1 2 0
v 1 3 0
vt 0.1 0.2
vt 0.3 0.4
vt 0.5 0.6
vt 0.7 0.8
vt 0.25 0.75
vt 0.125 0.5
vt 0.875 0.0625
vn 0 0 1
vn 0 0 -1
vn 0.6 0 -0.8
o Trunk
usemtl Bark
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
o Leaves
usemtl Leaf
f 5/5/2 6/6/3 7/7/2
"""


def write(tmp_path, text, name="tree.obj"):
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def load(path, ctx=None, **options):
    return load_tree(path, LoadOptions(**options), ctx if ctx is not None else Context())


def assert_one_line_error(excinfo, cls, path, *words):
    err = excinfo.value
    assert isinstance(err, cls)
    assert isinstance(err, VegbakeError)
    text = str(err)
    assert "\n" not in text
    assert text.startswith("load: ")
    assert str(path) in text
    for w in words:
        assert w.lower() in text.lower(), (w, text)
    assert err.fix


def warned(ctx, word):
    return sum(n for (stage, msg), n in ctx.warnings.items() if word in msg and stage == "load")


# --------------------------------------------------------------------------- OBJ attributes


def test_two_objects_keep_their_uvs_and_normals(tmp_path):
    path = write(tmp_path, TWO_OBJECTS)
    (tmp_path / "tree.mtl").write_text("newmtl Bark\nnewmtl Leaf\n")  # a missing .mtl warns
    ctx = Context()
    tree = load(path, ctx)
    assert tree.source == str(path)
    t, lv = tree.trunk, tree.leaves
    assert (t.name, t.material, lv.name, lv.material) == ("Trunk", "Bark", "Leaves", "Leaf")
    vt = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8],
                   [0.25, 0.75], [0.125, 0.5], [0.875, 0.0625]])
    vt[:, 1] = 1.0 - vt[:, 1]  # glTF convention
    np.testing.assert_array_equal(t.positions, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_array_equal(t.uvs, vt[:4])
    np.testing.assert_array_equal(t.normals, np.tile([0.0, 0, 1], (4, 1)))
    np.testing.assert_array_equal(t.faces, [[0, 1, 2], [0, 2, 3]])
    np.testing.assert_array_equal(lv.positions, [[0, 2, 0], [1, 2, 0], [1, 3, 0]])
    np.testing.assert_array_equal(lv.uvs, vt[4:])
    # the middle normal is 37 deg off its face: kept as the file gives it (test_cards.py)
    np.testing.assert_array_equal(lv.normals, [[0, 0, -1], [0.6, 0, -0.8], [0, 0, -1]])
    np.testing.assert_array_equal(lv.faces, [[0, 1, 2]])
    assert t.faces.dtype == np.int64 and t.positions.dtype == np.float64
    assert ctx.warnings == {}
    assert tree.meta["objects"] == ["Trunk", "Leaves"]
    assert tree.meta["trunk_objects"] == ["Trunk"] and tree.meta["leaf_objects"] == ["Leaves"]
    assert tree.meta["trunk_triangles"] == 2 and tree.meta["leaf_triangles"] == 1


def test_uv_seam_splits_vertices(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvt 0.5 0.5\n" \
           "o Trunk\nf 1/1 2/2 3/3\nf 2/5 4/4 3/3\n"
    tree = load(write(tmp_path, text))
    assert tree.trunk.n_vertices == 5  # position 2 has two uvs
    assert tree.trunk.n_faces == 2


def test_negative_indices(tmp_path):
    text = ("o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n"
            "f -3/-3/-1 -2/-2/-1 -1/-1/-1\n"
            "v 5 0 0\nv 6 0 0\nv 5 1 0\nf -3 -2 -1\n")
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    m = tree.trunk
    np.testing.assert_array_equal(m.positions[m.faces[0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(m.positions[m.faces[1]], [[5, 0, 0], [6, 0, 0], [5, 1, 0]])
    np.testing.assert_array_equal(m.uvs[m.faces[0]], [[0, 1], [1, 1], [0, 0]])


def test_quads_and_polygons_are_fan_triangulated(tmp_path):
    text = ("o Trunk\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 1.5 2 0\n"
            "f 1 2 3 4\nf 2 5 6 7 3\n")
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    np.testing.assert_array_equal(
        tree.trunk.positions[tree.trunk.faces],
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0], [0, 1, 0],
                  [1, 0, 0], [2, 0, 0], [2, 1, 0], [1, 0, 0], [2, 1, 0], [1.5, 2, 0],
                  [1, 0, 0], [1.5, 2, 0], [1, 1, 0]], float).reshape(5, 3, 3))
    assert warned(ctx, "triangulated") == 2
    assert tree.meta["triangulated_polygons"] == 2


def test_v_double_slash_vn_form(tmp_path):
    text = "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nf 1//1 2//1 3//1\n"
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    np.testing.assert_array_equal(tree.trunk.normals, np.tile([0.0, 0, 1], (3, 1)))  # unit
    np.testing.assert_array_equal(tree.trunk.uvs, np.zeros((3, 2)))
    assert warned(ctx, "without UVs") == 3
    assert warned(ctx, "without normals") == 0


def test_v_vt_form_and_computed_normals(tmp_path):
    text = "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 2/1 4/1 3/1\n"
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    np.testing.assert_allclose(tree.trunk.normals, np.tile([0.0, 0, 1], (4, 1)))
    assert warned(ctx, "without normals") == 4
    assert tree.meta["computed_normals"] == 4


def test_mixed_forms_comments_crlf_tabs(tmp_path):
    text = ("# header\r\no\tTrunk # inline\r\n  v 0 0 0\r\nv 1 0 0 1.0\r\nv 0 1 0 0.5 0.5 0.5\r\n"
            "vt 0.5\r\nvn 0 0 1\r\nf 1 2/1 3//1\r\n")
    tree = load(write(tmp_path, text.encode()))
    m = tree.trunk
    assert m.name == "Trunk" and m.n_faces == 1
    np.testing.assert_array_equal(m.positions[m.faces[0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(m.uvs[m.faces[0]][1], [0.5, 1.0])


def test_z_up_and_scale(tmp_path):
    text = "o Trunk\nv 1 2 3\nv 2 2 3\nv 1 3 3\nvn 0 0 1\nf 1//1 2//1 3//1\n"
    tree = load(write(tmp_path, text), up_axis="Z", scale=2.0)
    np.testing.assert_array_equal(tree.trunk.positions, [[2, 6, -4], [4, 6, -4], [2, 6, -6]])
    np.testing.assert_array_equal(tree.trunk.normals, np.tile([0.0, 1, 0], (3, 1)))
    assert tree.meta["up_axis"] == "Z" and tree.meta["scale"] == 2.0
    # winding still agrees with the normal after the (proper) rotation
    p = tree.trunk.positions[tree.trunk.faces[0]]
    assert np.dot(np.cross(p[1] - p[0], p[2] - p[0]), [0, 1, 0]) > 0
    plain = load(write(tmp_path, text, "b.obj"), up_axis="y")
    np.testing.assert_array_equal(plain.trunk.positions[0], [1, 2, 3])


def test_deterministic(tmp_path):
    path = write(tmp_path, TWO_OBJECTS)
    a, b = load(path), load(path)
    for m, n in ((a.trunk, b.trunk), (a.leaves, b.leaves)):
        for attr in ("positions", "normals", "uvs", "faces"):
            np.testing.assert_array_equal(getattr(m, attr), getattr(n, attr))
    assert a.meta == b.meta


# --------------------------------------------------------------------------- object selection


def test_keyword_by_material_and_merging(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
            "o Tree\nusemtl BarkMat\nf 1 2 3\nusemtl leaf_green\nf 1 2 4\n"
            "o Branch_02\nusemtl Wood\nf 1 3 4\no Cube\nusemtl Grey\nf 2 3 4\n")
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    assert tree.trunk.n_faces == 2 and tree.trunk.name == "Tree+Branch_02"
    assert tree.leaves.n_faces == 1 and tree.leaves.material == "leaf_green"
    assert tree.meta["ignored_objects"] == ["Cube"]
    assert warned(ctx, "neither trunk nor leaves") == 1


def test_single_unnamed_object_is_trunk(tmp_path):
    tree = load(write(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"))
    assert tree.trunk.n_faces == 1 and tree.leaves is None


def test_trunk_and_leaves_override(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\no Cube\nf 1 2 3\no Plane\nf 1 2 4\n"
    tree = load(write(tmp_path, text), trunk="cube", leaves="PLANE")
    assert tree.trunk.name == "Cube" and tree.leaves.name == "Plane"


def test_unknown_override_name_lists_objects(tmp_path):
    path = write(tmp_path, TWO_OBJECTS)
    with pytest.raises(InvalidMeshError) as ei:
        load(path, trunk="Stump")
    assert_one_line_error(ei, InvalidMeshError, path, "Stump", "Trunk", "Leaves", "--trunk")


def test_no_trunk_object(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\no Leaves\nf 1 2 3\no Cube\nf 1 3 2\n"
    path = write(tmp_path, text)
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "no trunk object", "Leaves, Cube",
                          "--trunk")


def test_leaves_object_without_faces(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\no Trunk\nf 1 2 3\no Leaves\n"
    path = write(tmp_path, text)
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "Leaves", "no faces", "--leaves")


# --------------------------------------------------------------------------- bad input


def test_missing_file(tmp_path):
    path = tmp_path / "nope.obj"
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "not found")


def test_directory(tmp_path):
    path = tmp_path / "dir.obj"
    path.mkdir()
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "directory")


def test_permission_denied(tmp_path, monkeypatch):
    path = write(tmp_path, TWO_OBJECTS)
    monkeypatch.setattr(load_mod.os, "access", lambda p, mode: False)
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "permission")


def test_permission_denied_on_open(tmp_path, monkeypatch):
    path = write(tmp_path, TWO_OBJECTS)

    def deny(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    from vegbake.io import source as source_mod

    monkeypatch.setattr(source_mod.os, "open", deny)
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "permission")


def test_unknown_extension(tmp_path):
    path = write(tmp_path, "solid x\n", "tree.3ds")
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, ".3ds", "OBJ")


def test_binary_garbage_obj(tmp_path):
    rng = np.random.default_rng(0)
    path = write(tmp_path, rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "not an OBJ file")


def test_text_that_is_not_obj(tmp_path):
    path = write(tmp_path, "hello\nworld\n")
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "not an OBJ file")


def test_empty_file(tmp_path):
    path = write(tmp_path, "")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "empty")


def test_no_faces(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "no faces")


def test_non_finite_coordinates(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 nan\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "2 vertex positions", "not finite")


def test_unparsable_number_names_line(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 0\nv 1 0,5 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "line 3")


def test_bad_face_token(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/3/4/5 3\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "line 5")


def test_face_index_out_of_range(tmp_path):
    text = "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\nf 0 1 2\n"
    path = write(tmp_path, text)
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "line 6", "out of range",
                          "2 bad vertex indices on 2 face lines")


def test_uv_index_out_of_range(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "line 6", "texture coordinate")


def test_degenerate_and_duplicate_triangles_dropped(tmp_path):
    text = ("o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 0 0 1\n"
            "f 1 2 3\n"      # kept
            "f 1 1 3\n"      # repeated index
            "f 1 2 4\n"      # collinear: zero area
            "f 3 2 1\n"      # same vertices as the first
            "f 1 2 3\n"      # exact duplicate
            "f 1 3 5\n")     # kept
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    assert tree.trunk.n_faces == 2
    assert warned(ctx, "degenerate") == 2 and warned(ctx, "duplicate") == 2
    assert tree.meta["dropped_degenerate"] == 2 and tree.meta["dropped_duplicate"] == 2
    assert tree.trunk.n_vertices == 4  # vertex 4 (only in the dropped face) is gone


def test_only_degenerate_triangles(tmp_path):
    path = write(tmp_path, "o Trunk\nv 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "no usable triangles")


@pytest.mark.parametrize("options, word", [
    (dict(up_axis="W"), "up axis"),
    (dict(scale=0.0), "scale"),
    (dict(scale=float("nan")), "scale"),
    (dict(trunk=" "), "--trunk"),
])
def test_invalid_options(tmp_path, options, word):
    path = write(tmp_path, TWO_OBJECTS)
    with pytest.raises(OptionsError) as ei:
        load(path, **options)
    assert_one_line_error(ei, OptionsError, path, word)


# --------------------------------------------------------------------------- glTF / PLY


def _textured(mesh, material, seed):
    import trimesh

    rng = np.random.default_rng(seed)
    uv = rng.random((len(mesh.vertices), 2))
    mesh.visual = trimesh.visual.TextureVisuals(
        uv=uv, material=trimesh.visual.material.PBRMaterial(name=material))
    _ = mesh.vertex_normals  # export normals
    return mesh, uv


def test_glb_round_trip(tmp_path):
    import trimesh

    trunk, trunk_uv = _textured(trimesh.creation.cylinder(radius=0.1, height=2.0, sections=8),
                                "Bark", 1)
    leaves, _ = _textured(trimesh.creation.box(extents=(0.2, 0.01, 0.1)), "LeafMat", 2)
    scene = trimesh.Scene()
    scene.add_geometry(trunk, geom_name="TrunkMesh", node_name="Trunk",
                       transform=trimesh.transformations.translation_matrix([0, 1, 0]))
    scene.add_geometry(leaves, geom_name="LeafMesh", node_name="Leaves")
    path = tmp_path / "tree.glb"
    path.write_bytes(scene.export(file_type="glb"))

    ctx = Context()
    tree = load(path, ctx)
    assert tree.meta["format"] == "gltf"
    assert tree.trunk.name == "Trunk" and tree.leaves.name == "Leaves"
    assert tree.trunk.material == "Bark"
    assert tree.trunk.n_faces == len(trunk.faces) and tree.leaves.n_faces == len(leaves.faces)
    assert tree.trunk.n_vertices == len(trunk.vertices)
    assert sorted(tree.meta["objects"]) == ["Leaves", "Trunk"]
    # node transform applied; uvs back in glTF convention (as stored in the file)
    order = np.lexsort(tree.trunk.positions.T)
    ref = np.lexsort((trunk.vertices + [0, 1, 0]).T)
    np.testing.assert_allclose(tree.trunk.positions[order], trunk.vertices[ref] + [0, 1, 0],
                               atol=1e-6)
    np.testing.assert_allclose(tree.trunk.uvs[order][:, 0], trunk_uv[ref][:, 0], atol=1e-6)
    np.testing.assert_allclose(tree.trunk.uvs[order][:, 1], 1 - trunk_uv[ref][:, 1], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tree.trunk.normals, axis=1), 1.0, atol=1e-6)
    assert warned(ctx, "without normals") == 0 and warned(ctx, "without UVs") == 0


def test_glb_garbage(tmp_path):
    path = write(tmp_path, b"glTF" + bytes(range(256)) * 4, "tree.glb")
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "GLTF")


def test_ply_loads_as_trunk(tmp_path):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=1)
    path = tmp_path / "bush.ply"
    path.write_bytes(mesh.export(file_type="ply"))
    tree = load(path)
    assert tree.meta["format"] == "ply"
    assert tree.leaves is None
    assert tree.trunk.name == "bush"
    assert tree.trunk.n_faces == len(mesh.faces)
    assert tree.trunk.n_vertices == len(mesh.vertices)


def test_ply_garbage(tmp_path):
    path = write(tmp_path, b"\x01\x02garbage" * 20, "tree.ply")
    with pytest.raises(InputError) as ei:
        load(path)
    assert_one_line_error(ei, InputError, path, "PLY")


def test_leaves_override_leaves_one_object_for_the_trunk(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\no Cube\nf 1 2 3\no Plane\nf 1 2 4\n"
    tree = load(write(tmp_path, text), leaves="plane")
    assert tree.trunk.name == "Cube" and tree.leaves.name == "Plane"


def test_ply_named_like_leaves_is_still_the_trunk(tmp_path):
    import trimesh

    path = tmp_path / "leaves.ply"
    path.write_bytes(trimesh.creation.box().export(file_type="ply"))
    tree = load(path)
    assert tree.trunk.n_faces == 12 and tree.leaves is None


def test_glb_mirrored_node_keeps_winding(tmp_path):
    import trimesh

    mesh = trimesh.creation.box()
    scene = trimesh.Scene()
    scene.add_geometry(mesh, geom_name="TrunkMesh", node_name="Trunk",
                       transform=np.diag([-1.0, 1.0, 1.0, 1.0]))
    path = tmp_path / "mirror.glb"
    path.write_bytes(scene.export(file_type="glb"))
    m = load(path).trunk
    p = m.positions[m.faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    centre = p.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, centre) > 0)  # still facing outwards


def test_matches_trimesh_on_a_random_single_object(tmp_path):
    import trimesh

    rng = np.random.default_rng(7)
    v = rng.normal(size=(60, 3))
    vt = rng.random((30, 2))
    vn = rng.normal(size=(20, 3))
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    f = np.stack([rng.choice(60, 3, replace=False) for _ in range(80)])
    ft, fn = rng.integers(0, 30, (80, 3)), rng.integers(0, 20, (80, 3))
    lines = ["o Trunk"]
    lines += ["v %.6f %.6f %.6f" % tuple(p) for p in v]
    lines += ["vt %.6f %.6f" % tuple(p) for p in vt]
    lines += ["vn %.6f %.6f %.6f" % tuple(p) for p in vn]
    lines += ["f " + " ".join(f"{a + 1}/{b + 1}/{c + 1}" for a, b, c in zip(*row))
              for row in zip(f, ft, fn)]
    path = write(tmp_path, "\n".join(lines) + "\n")
    ours = load(path).trunk
    ref = trimesh.load(str(path), process=False, force="mesh")
    assert ours.n_faces == len(ref.faces) == 80
    np.testing.assert_array_equal(ours.positions[ours.faces], ref.vertices[ref.faces])
    uv = ref.visual.uv[ref.faces]
    np.testing.assert_array_equal(ours.uvs[ours.faces][..., 0], uv[..., 0])
    np.testing.assert_allclose(ours.uvs[ours.faces][..., 1], 1 - uv[..., 1], atol=1e-12)
    # normals straight from the file (trimesh may recompute them)
    given = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("vn ")])
    np.testing.assert_allclose(ours.normals[ours.faces],
                               given[fn] / np.linalg.norm(given[fn], axis=-1, keepdims=True),
                               atol=1e-15)


@pytest.mark.parametrize("corner", ["2/", "2/1/", "/2", "2///1", "2/1/1/1", "x"])
def test_bad_face_corners_name_the_line(tmp_path, corner):
    text = f"o Trunk\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1 2 3\nf 1 {corner} 3\n"
    path = write(tmp_path, text)
    with pytest.raises(InvalidMeshError) as ei:
        load(path)
    assert_one_line_error(ei, InvalidMeshError, path, "line 8", "'f'")


def test_many_branch_objects_merge_into_one_trunk(tmp_path):
    rng = np.random.default_rng(3)
    lines = []
    n = 300
    for b in range(n):
        lines += ["g branch_%03d" % b, "usemtl bark"]
        lines += ["v %.4f %.4f %.4f" % tuple(p) for p in rng.normal(size=(3, 3))]
        lines += ["f -3 -2 -1"]
    lines += ["o Leaves", "usemtl leaf", "v 0 0 0", "v 1 0 0", "v 0 1 0", "v 1 1 0",
              "f -4 -3 -1 -2"]
    path = write(tmp_path, "\n".join(lines) + "\n")
    ctx = Context()
    tree = load(path, ctx)
    assert tree.trunk.n_faces == n and tree.trunk.n_vertices == 3 * n
    assert tree.leaves.n_faces == 2
    assert len(tree.meta["trunk_objects"]) == n
    # each branch's triangle is the three vertices written right before it
    np.testing.assert_array_equal(tree.trunk.faces, np.arange(3 * n).reshape(n, 3))
    with pytest.raises(InvalidMeshError) as ei:
        load(path, trunk="nope")
    assert "and 289 more" in str(ei.value)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root can read any file")
def test_permission_denied_real_file(tmp_path):
    path = write(tmp_path, TWO_OBJECTS)
    path.chmod(0)
    try:
        with pytest.raises(InputError) as ei:
            load(path)
        assert_one_line_error(ei, InputError, path, "permission")
    finally:
        path.chmod(0o644)


def test_back_faces_with_their_own_normals_are_kept(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvn 0 0 -1\n"
            "o Trunk\nf 1 2 4\n"
            "o Leaves\nf 1//1 2//1 3//1\nf 3//2 2//2 1//2\n")
    ctx = Context()
    tree = load(write(tmp_path, text), ctx)
    assert tree.leaves.n_faces == 2 and tree.leaves.n_vertices == 6
    assert warned(ctx, "duplicate") == 0
