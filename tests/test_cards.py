"""Leaf cards get their own normals (vegbake/geometry/cards.py): ez-tree's crossed quads share
one normal, so on the second quad it lies in the card's plane; the viewer lit such cards as if
they faced 90 degrees away (the backlit lift of ez-tree's Oak Small was 1.35x with them, 1.78x
with the cards' own normals, docs/translucency.md §10)."""

from __future__ import annotations

import dataclasses

import numpy as np

from synthetic import merge, quad, simple_tree
from vegbake.geometry.cards import card_normals
from vegbake.io.load import load_tree


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _crossed(bend_second=90.0):
    """Two crossed quads at the origin; both carry the first quad's normal (+X) tilted by
    ``bend_second`` degrees on the second quad, whose plane normal is +Z."""
    a = quad([0, 0, 0], [0, 1, 0], 0.05, 0.1, [1, 0, 0])
    b = quad([0, 0, 0], [0, 1, 0], 0.05, 0.1, [0, 0, 1])
    t = np.radians(bend_second)
    bent = np.cos(t) * np.array([0, 0, 1.0]) + np.sin(t) * np.array([1.0, 0, 0])
    b = (b[0], np.repeat(bent[None], 4, 0), b[2], b[3])
    return merge([a, b])


def _face_normals(p, f):
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_a_normal_in_the_cards_plane_becomes_the_cards_own():
    p, n, _, f = _crossed(90.0)
    out, replaced = card_normals(p, n, f)
    assert replaced == 4
    np.testing.assert_array_equal(out[:4], n[:4])            # the first quad was right
    plane = _face_normals(p, f)[2]
    # no side to follow (every normal in the plane): the winding's
    np.testing.assert_allclose(out[4:], np.repeat(plane[None], 4, 0), atol=1e-12)


def test_gently_bent_normals_are_kept_and_the_side_is_the_normals():
    p, n, _, f = _crossed(30.0)                # 30 deg off the second card: a soft bend
    out, replaced = card_normals(p, n, f)
    assert replaced == 0 and np.array_equal(out, n)
    p, n, _, f = _crossed(-120.0)              # 120 deg: more than 45 off, on the back side
    out, replaced = card_normals(p, n, f)
    assert replaced == 4
    plane = _face_normals(p, f)[2]
    # the normals point behind the winding's side on average: the card's normal follows them
    assert np.allclose(out[4:], -plane, atol=1e-12) and (n[4:] @ -plane).min() > 0


def _write_obj(path, tree):
    """An OBJ with the meshes' own normals (``vn``)."""
    lines, base = [], 1
    for label, mesh in (("trunk", tree.trunk), ("leaves", tree.leaves)):
        lines.append(f"o {label}")
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.positions.tolist()]
        lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in mesh.normals.tolist()]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in (mesh.faces + base).tolist()]
        base += len(mesh.positions)
    path.write_text("\n".join(lines) + "\n")


def test_load_gives_leaf_cards_their_own_normals(tmp_path):
    tree, _ = simple_tree()
    lv = tree.leaves
    p, f = lv.positions, lv.faces
    # the second leaf quad takes the first's normal, as ez-tree's crossed quads do
    n = lv.normals.copy()
    n[4:] = n[0]
    assert abs(float(n[4] @ _face_normals(p, f)[2])) < 0.5
    tree = dataclasses.replace(tree, leaves=dataclasses.replace(lv, normals=n))
    obj = tmp_path / "tree.obj"
    _write_obj(obj, tree)
    loaded = load_tree(obj)
    assert loaded.meta["leaf_normals_replaced"] == 4
    lp, ln, lf = loaded.leaves.positions, loaded.leaves.normals, loaded.leaves.faces
    fn = _face_normals(lp, lf)
    for k in range(3):
        cos = np.abs((ln[lf[:, k]] * fn).sum(axis=1))
        assert cos.min() > 1 - 1e-9, cos
    # a file with the cards' own normals is read as it is
    _write_obj(obj, dataclasses.replace(tree, leaves=lv))
    again = load_tree(obj)
    assert again.meta["leaf_normals_replaced"] == 0
