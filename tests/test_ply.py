"""The PLY reader: ascii and binary, header counts checked against the data."""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.errors import InvalidMeshError
from vegbake.io.load import load_tree

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
F = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


def ascii_ply(nv=4, nf=4, faces=F, extra=""):
    head = (f"ply\nformat ascii 1.0\ncomment test\nelement vertex {nv}\nproperty float x\n"
            f"property float y\nproperty float z\nproperty float s\nproperty float t\n"
            f"element face {nf}\nproperty list uchar int vertex_indices\nend_header\n")
    body = "".join(f"{x} {y} {z} {x} {y}\n" for x, y, z in V)
    body += "".join(f"{len(f)} " + " ".join(map(str, f)) + "\n" for f in faces)
    return (head + body + extra).encode()


def binary_ply(nv=4, nf=4, faces=F, order="<"):
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {nf}\nproperty list uchar int vertex_indices\n"
            "end_header\n").encode()
    body = V.astype(order + "f4").tobytes()
    for f in faces:
        body += np.uint8(len(f)).tobytes() + np.asarray(f, order + "i4").tobytes()
    return head + body


def load(tmp_path, data):
    p = tmp_path / "t.ply"
    p.write_bytes(data)
    return load_tree(p)


@pytest.mark.parametrize("make", [ascii_ply, binary_ply, lambda **k: binary_ply(order=">", **k)])
def test_good_ply(tmp_path, make):
    tree = load(tmp_path, make())
    assert tree.trunk.n_faces == 4 and tree.trunk.n_vertices == 4


def test_ascii_uvs_flip_to_gltf(tmp_path):
    m = load(tmp_path, ascii_ply()).trunk
    for p, t in zip(m.positions, m.uvs):
        np.testing.assert_allclose(t, [p[0], 1 - p[1]])


def test_mixed_polygons_triangulate(tmp_path):
    faces = [[0, 1, 2, 3], [0, 1, 3]]
    tree = load(tmp_path, binary_ply(nf=2, faces=faces))
    assert tree.trunk.n_faces == 3


@pytest.mark.parametrize("make", [ascii_ply, binary_ply])
@pytest.mark.parametrize("counts,word", [((6, 4), "declares"), ((3, 4), "declare"),
                                         ((4, 5), "declares"), ((4, 3), "follow")])
def test_header_counts_that_lie_are_refused(tmp_path, make, counts, word):
    with pytest.raises(InvalidMeshError) as ei:
        load(tmp_path, make(nv=counts[0], nf=counts[1]))
    text = str(ei.value)
    assert (word in text or "do not match" in text) and "t.ply" in text and "\n" not in text


def test_unused_vertices_are_counted(tmp_path):
    from vegbake.pipeline import Context

    p = tmp_path / "t.ply"
    p.write_bytes(binary_ply(nf=1, faces=[[0, 1, 2]]))
    ctx = Context()
    load_tree(p, ctx=ctx)
    assert sum(n for (s, m), n in ctx.warnings.items() if "no face uses" in m) == 1


def test_face_index_out_of_range(tmp_path):
    with pytest.raises(InvalidMeshError) as ei:
        load(tmp_path, binary_ply(faces=[[0, 1, 9], [0, 1, 2], [0, 2, 3], [1, 2, 3]]))
    assert "out of range" in str(ei.value)


def test_bad_header_line(tmp_path):
    with pytest.raises(InvalidMeshError) as ei:
        load(tmp_path, ascii_ply().replace(b"property float s", b"property flot s"))
    assert "header line" in str(ei.value)
