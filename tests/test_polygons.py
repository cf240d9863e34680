"""Polygons of OBJ and PLY files (issue #18): concave ones are ear clipped, convex ones keep
their fans; face index 0 is refused with its line number.

The fan ``(0, i, i + 1)`` of a concave polygon covers area outside it (a 1000-corner leaf:
17.19 against 0.113); the tests compare the triangles' area with the polygon's shoelace area
and check that no triangle faces backwards (an overlap).
"""

from __future__ import annotations

import numpy as np
import pytest

from clirun import run_cli
from vegbake.errors import VegbakeError
from vegbake.geometry.polygons import triangulate_polygons
from vegbake.io.obj import read_obj
from vegbake.io.ply import read_ply

TRUNK = ("o Trunk\nv 0 0 0\nv 0.1 0 0\nv 0 0 0.1\nv 0 1 0\nv 0.1 1 0\nv 0 1 0.1\n"
         "f 1 2 5\nf 1 5 4\nf 2 3 6\nf 2 6 5\nf 3 1 4\nf 3 4 6\n")


def star(n=1000, r_out=0.2, r_in=0.17, centre=(0.0, 1.1)):
    """(n, 2) corners of a serrated, strongly concave leaf outline (counter-clockwise), and its
    shoelace area.  Corner 0 is an outer tip: its fan crosses the reflex corners."""
    t = np.arange(n) * 2 * np.pi / n
    r = np.where(np.arange(n) % 2 == 0, r_out, r_in)
    xy = np.stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)], axis=1)
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return xy, area


def crescent(n=1000):
    """A leaf-sized crescent (area about 0.1): half its corners on a reflex inner arc."""
    h = n // 2
    a = np.linspace(-0.45 * np.pi, 0.45 * np.pi, h)
    outer = np.stack([0.4 * np.cos(a), 0.4 * np.sin(a)], axis=1)
    inner = np.stack([0.25 + 0.3 * np.cos(a[::-1]) - 0.3, 0.36 * np.sin(a[::-1])], axis=1)
    xy = np.concatenate([outer, inner])
    x, y = xy[:, 0], xy[:, 1]
    return xy, 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def areas(points, tri, normal):
    """(t,) signed areas of triangles (t, 3) of points (n, 3) along unit ``normal``."""
    p = np.asarray(points, np.float64)[tri]
    return 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) @ np.asarray(normal, float)


def leaf_obj(xy, z=0.0, face_extra=""):
    lines = [TRUNK, "o Leaves"]
    lines += [f"v {x:.17g} {y:.17g} {z}" for x, y in xy]
    lines.append("f " + " ".join(str(7 + k) for k in range(len(xy))) + face_extra)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("shape", [star, crescent])
def test_concave_obj_leaf_keeps_its_area(tmp_path, shape):
    xy, area = shape()
    path = tmp_path / "leaf.obj"
    path.write_text(leaf_obj(xy))
    src = read_obj(path)
    leaf = [p for p in src.parts if p.name == "Leaves"][0]
    tri = leaf.corners[..., 0]
    a = areas(src.positions, tri, (0, 0, 1))
    assert len(tri) <= len(xy) - 2
    assert a.min() > -1e-12          # no triangle folded back over another
    np.testing.assert_allclose(a.sum(), area, rtol=1e-9)
    # the fan (what the reader did): several times the polygon's area
    fan = np.stack([np.zeros(len(xy) - 2, int), np.arange(1, len(xy) - 1),
                    np.arange(2, len(xy))], axis=1) + 6
    assert np.abs(areas(src.positions, fan, (0, 0, 1))).sum() > 1.5 * area


def test_concave_polygon_in_a_tilted_plane_with_collinear_and_repeated_corners():
    xy, area = star(200)
    # insert collinear midpoints and repeated corners, then tilt the plane and lift it off
    # the origin (the best-fit plane is not z = const)
    mid = (xy + np.roll(xy, -1, axis=0)) / 2
    ring = np.stack([xy, mid], axis=1).reshape(-1, 2)
    ring = np.insert(ring, [5, 50, 51], ring[[5, 50, 50]], axis=0)
    p = np.c_[ring, np.zeros(len(ring))]
    rot = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    if np.linalg.det(rot) < 0:
        rot[:, 0] *= -1
    p = p @ rot.T + [100.0, -50.0, 20.0]
    normal = rot @ [0, 0, 1.0]
    tri, poly, n_ear = triangulate_polygons(p, np.arange(len(p)), np.array([len(p)]))
    assert n_ear == 1 and (poly == 0).all()
    a = areas(p, tri, normal)
    assert a.min() > -1e-9
    np.testing.assert_allclose(a.sum(), area, rtol=1e-7)
    # reversed corner order: the triangles follow the polygon's own winding
    tri_r, _, _ = triangulate_polygons(p[::-1].copy(), np.arange(len(p)), np.array([len(p)]))
    np.testing.assert_allclose(-areas(p[::-1], tri_r, normal).sum(), area, rtol=1e-7)


def test_convex_polygons_keep_their_fans():
    """Random convex polygons (planar and twisted quads of a tube) triangulate exactly as the
    fan did: same corners, same order."""
    rng = np.random.default_rng(0)
    pts, counts = [], []
    for k in range(200):
        n = int(rng.integers(4, 12))
        t = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(0.5, 2.0)
        q = np.c_[r * np.cos(t), r * np.sin(t), rng.normal(scale=0.01 * (n == 4), size=n)]
        pts.append(q + rng.normal(size=3) * 10)
        counts.append(n)
    p = np.concatenate(pts)
    counts = np.array(counts)
    tri, poly, n_ear = triangulate_polygons(p, np.arange(len(p)), counts)
    first = np.cumsum(counts) - counts
    fan = np.concatenate([np.stack([np.full(c - 2, f), f + np.arange(1, c - 1),
                                    f + np.arange(2, c)], axis=1) for f, c in zip(first, counts)])
    assert n_ear == 0
    np.testing.assert_array_equal(tri, fan)
    np.testing.assert_array_equal(poly, np.repeat(np.arange(len(counts)), counts - 2))


def test_demo_as_quads_reads_like_demo_as_triangles(tmp_path):
    """The demo preset writes each quad as two fan triangles; written as quads (14 642 of
    them, some non-planar), the reader gives the same triangles in the same order."""
    from vegbake.examples import write_example

    obj, _ = write_example(tmp_path / "demo.obj", "demo", 0)
    lines = obj.read_text().split("\n")
    out, i, merged = [], 0, 0
    while i < len(lines):
        a = lines[i]
        if a.startswith("f ") and i + 1 < len(lines) and lines[i + 1].startswith("f "):
            t1, t2 = a.split()[1:], lines[i + 1].split()[1:]
            if len(t1) == 3 and len(t2) == 3 and t1[0] == t2[0] and t2[1] == t1[2]:
                out.append("f " + " ".join(t1 + [t2[2]]))
                i += 2
                merged += 1
                continue
        out.append(a)
        i += 1
    assert merged > 10000
    quads = tmp_path / "quads.obj"
    quads.write_text("\n".join(out))
    a, b = read_obj(obj), read_obj(quads)
    assert [p.name for p in a.parts] == [p.name for p in b.parts]
    for pa, pb in zip(a.parts, b.parts):
        np.testing.assert_array_equal(pa.corners, pb.corners)


def test_concave_ply_polygon_keeps_its_area(tmp_path):
    xy, area = star(300)
    head = ("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n" % len(xy))
    body = "".join(f"{x:.9g} {y:.9g} 0\n" for x, y in xy)
    # uchar lists hold at most 255: use int counts instead
    head = head.replace("list uchar int", "list int int")
    face = f"{len(xy)} " + " ".join(map(str, range(len(xy)))) + "\n"
    path = tmp_path / "leaf.ply"
    path.write_text(head + body + face)
    src = read_ply(path)
    tri = src.parts[0].corners[..., 0]
    a = areas(src.positions, tri, (0, 0, 1))
    assert a.min() > -1e-9
    np.testing.assert_allclose(a.sum(), area, rtol=1e-6)


# --------------------------------------------------------------------------- index 0


@pytest.mark.parametrize("face, words", [
    ("f 7//0 8//1 9//1", "'7//0' has normal index 0"),
    ("f 7/0 8/1 9/1", "'7/0' has texture coordinate index 0"),
    ("f 7/1/1 8/1/1 9/1/-0", "'9/1/-0' has normal index 0"),
    ("f 7 0 9", "face index 0 is out of range (OBJ indices start at 1"),
    ("f 7/1/1 8/1/1 9/1/00 10/1/1", "'9/1/00' has normal index 0"),
])
def test_obj_index_zero_is_refused_with_its_line(tmp_path, face, words):
    text = TRUNK + "o Leaves\nv 0 1 0\nv 0.2 1 0\nv 0.2 1.2 0\nv 0 1.2 0\nvt 0 0\nvn 0 0 1\n" \
        + face + "\n"
    path = tmp_path / "t.obj"
    path.write_text(text)
    with pytest.raises(VegbakeError) as ei:
        read_obj(path)
    line = ei.value.one_line()
    assert words in line and "line 21" in line and "t.obj" in line and "\n" not in line
    code, _, err = run_cli(["build", str(path), "-o", str(tmp_path / "o.glb"), "--no-ao"])
    assert code == 2 and err.count("\n") == 1 and "line 21" in err
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.parametrize("face, words", [
    ("f 7 8 12", "face index 12 is out of range"),
    ("f 7/2 8/1 9/1", "face index 2 is out of range"),
    ("f 7 8 -11", "face index -11 is out of range"),
    ("f 7 8 9.5", "cannot read 'f' values"),
    ("f 7/1/1/1 8 9", "cannot read 'f' values"),
])
def test_obj_other_invalid_indices_name_their_line(tmp_path, face, words):
    text = TRUNK + "o Leaves\nv 0 1 0\nv 0.2 1 0\nv 0.2 1.2 0\nv 0 1.2 0\nvt 0 0\nvn 0 0 1\n" \
        + face + "\n"
    path = tmp_path / "t.obj"
    path.write_text(text)
    with pytest.raises(VegbakeError) as ei:
        read_obj(path)
    line = ei.value.one_line()
    assert words in line and "line 21" in line, line


def test_ear_clipped_corners_keep_their_uvs_and_normals_with_relative_indices(tmp_path):
    """Each corner of an ear-clipped triangle keeps its own v/vt/vn triple (relative indices
    resolved per corner before the triangulation)."""
    xy, area = star(40)
    lines = [TRUNK, "o Leaves"]
    for k, (x, y) in enumerate(xy):
        lines += [f"v {x:.17g} {y:.17g} 0", f"vt {k / 40:.6f} 0.5", "vn 0 0 1"]
    n = len(xy)
    lines.append("f " + " ".join(f"{k - n}/{k - n}/{k - n}" for k in range(n)))
    path = tmp_path / "leaf.obj"
    path.write_text("\n".join(lines) + "\n")
    src = read_obj(path)
    leaf = [p for p in src.parts if p.name == "Leaves"][0]
    c = leaf.corners
    np.testing.assert_array_equal(c[..., 1], c[..., 0] - 6)   # vt k belongs to v 7 + k
    np.testing.assert_array_equal(c[..., 2], c[..., 0] - 6)
    np.testing.assert_allclose(areas(src.positions, c[..., 0], (0, 0, 1)).sum(), area,
                               rtol=1e-9)
    np.testing.assert_allclose(src.uvs[c[..., 1], 0], (c[..., 0] - 6) / 40, atol=1e-6)
