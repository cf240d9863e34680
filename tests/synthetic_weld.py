"""Synthetic welded trees with a known answer: tubes built in code, welded by manifold3d.

:func:`welded_tubes` unions closed tubes (each a list of ring centres and radii) into one
surface; every output triangle keeps the tube it came from (manifold keeps each input triangle's face id), so
the true branch of every triangle, every tube's parent and the attachment are known
exactly.  :func:`y_tree` is a Y: a trunk and one side branch leaving it at 45 degrees,
starting on the trunk's axis as generators do; :func:`bridged_y_tree` the same Y whose branch's
outer part hangs on by degenerate triangles only; :func:`cone_twig_tree` a limb whose tapered
end goes on past a twig thicker than it (ez-tree's oaks).
"""

from __future__ import annotations

import numpy as np

from vegbake.metrics import GroundTruth
from vegbake.tree import Mesh, Tree

__all__ = ["tube", "welded_tubes", "y_tree", "tree_of", "bent_leader_tree", "bridged_y_tree",
           "cone_twig_tree"]


def tube(centres, radii, sides=12):
    """A closed tube (capped) along ``centres`` (r, 3) with ``radii`` (r,).

    Returns
    -------
    verts (r * sides + 2, 3), tris (t, 3), rings (r, sides) vertex ids
    """
    c = np.asarray(centres, float)
    r = np.asarray(radii, float)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    ref = np.where(np.abs(t[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(t, ref)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(t, u)
    a = 2 * np.pi * np.arange(sides) / sides
    ring = c[:, None] + r[:, None, None] * (np.cos(a)[None, :, None] * u[:, None] +
                                            np.sin(a)[None, :, None] * v[:, None])
    n = len(c)
    verts = np.concatenate([ring.reshape(-1, 3), c[[0, -1]]])
    ids = np.arange(n * sides).reshape(n, sides)
    j, j1 = np.arange(sides), (np.arange(sides) + 1) % sides
    tris = []
    for i in range(n - 1):
        tris.append(np.stack([ids[i, j], ids[i, j1], ids[i + 1, j]], 1))
        tris.append(np.stack([ids[i, j1], ids[i + 1, j1], ids[i + 1, j]], 1))
    b0, b1 = n * sides, n * sides + 1
    tris.append(np.stack([np.full(sides, b0), ids[0, j1], ids[0, j]], 1))
    tris.append(np.stack([np.full(sides, b1), ids[-1, j], ids[-1, j1]], 1))
    tris = np.concatenate(tris)
    tri = verts[tris]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        tris = tris[:, ::-1]
    return verts, tris, ids


def welded_tubes(tubes):
    """Boolean union of closed tubes: ``(positions, faces, face_tube, rings, alive)``.

    ``rings`` lists each tube's ring vertex ids in the welded mesh (-1 where the union
    removed the vertex), ``alive`` says which survived.
    """
    import manifold3d as m3

    mans, off = [], [0]
    for v, t, _ in tubes:
        # a face id per input triangle: the union keeps them (and, unlike as_original(),
        # does not merge coplanar triangles, which would drop the rings of a straight tube)
        mans.append(m3.Manifold(m3.Mesh(vert_properties=v.astype(np.float32),
                                        tri_verts=t.astype(np.uint32),
                                        face_id=(off[-1] + np.arange(len(t))).astype(np.uint32))))
        off.append(off[-1] + len(t))
    mesh = m3.Manifold.batch_boolean(mans, m3.OpType.Add).to_mesh()
    pos = np.asarray(mesh.vert_properties, np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, np.int64)
    face_tube = np.searchsorted(np.asarray(off), np.asarray(mesh.face_id, np.int64),
                                side="right") - 1
    return (pos, faces, face_tube) + ring_ids(pos, tubes)


def ring_ids(pos, tubes):
    """Each tube's ring vertex ids in the welded mesh ``pos`` (-1 where the union removed the
    vertex) and which survived: ``(rings, alive)``."""
    from scipy.spatial import cKDTree

    kd = cKDTree(pos)
    rings, alive = [], []
    for v, _, r in tubes:
        d, hit = kd.query(v[r].reshape(-1, 3).astype(np.float32).astype(np.float64))
        a = (d < 1e-6).reshape(r.shape)
        rings.append(np.where(a, hit.reshape(r.shape), -1))
        alive.append(a)
    return rings, alive


def tree_of(pos, faces, face_tube, rings, alive, parent, attach, name="synthetic weld"):
    """A trunk-only Tree and its GroundTruth from :func:`welded_tubes` output."""
    from vegbake.io.mesh import _area_weighted_normals

    trunk = Mesh(positions=pos, normals=_area_weighted_normals(pos, faces), uvs=np.zeros((len(pos), 2)),
                 faces=faces, name="trunk")
    tree = Tree(trunk=trunk, leaves=None, source="synthetic")
    # a removed ring vertex: the nearest welded vertex of the same tube (as the corpus does)
    vb = np.full(len(pos), -1, np.int64)
    vb[faces.ravel()] = np.repeat(face_tube, 3)
    fixed = []
    for k, (r, a) in enumerate(zip(rings, alive)):
        own = np.nonzero(vb == k)[0]
        r = r.copy()
        if (~a).any():
            from scipy.spatial import cKDTree
            miss_pos = np.zeros(((~a).sum(), 3))
            # rest position unknown once removed: use the nearest own vertex to the ring's
            # surviving centroid
            ctr = pos[r[a]].mean(axis=0) if a.any() else pos[own].mean(axis=0)
            _, j = cKDTree(pos[own]).query(miss_pos + ctr)
            r[~a] = own[j]
        fixed.append(r)
    gt = GroundTruth(face_branch=face_tube, parent=np.asarray(parent, np.int64),
                     continuation=np.zeros(len(parent), bool), rings=fixed,
                     attach=np.asarray(attach, float), name=name)
    object.__setattr__(gt, "rings_alive", alive)
    return tree, gt


def y_tree(angle=45.0, sides=12, r_trunk=0.1, r_branch=0.05, at=1.0, length=1.2):
    """A welded Y: trunk (2 m, 21 rings) and a side branch from its axis at ``at``.

    Returns
    -------
    tree : Tree
    truth : GroundTruth
        Tube 0 the trunk (a stem), tube 1 the branch (parent 0, attached at ring ``at / 0.1``).
    """
    y = np.linspace(0.0, 2.0, 21)
    trunk = tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1),
                 np.linspace(r_trunk, 0.5 * r_trunk, 21), sides)
    d = np.array([np.sin(np.radians(angle)), np.cos(np.radians(angle)), 0.0])
    s = np.linspace(0.0, length, 13)
    branch = tube(np.array([0.0, at, 0.0]) + s[:, None] * d,
                  np.linspace(r_branch, 0.4 * r_branch, 13), sides)
    out = welded_tubes([trunk, branch])
    return tree_of(*out, parent=[-1, 0], attach=[np.nan, at / 0.1])


def bent_leader_tree(bend=35.0, side=10.0, sides=12, r_trunk=0.1, r_side=0.085, at=1.0,
                     leader=2.0, length=1.0):
    """A welded leader that bends at a junction, and a side branch that carries straight on.

    The trunk (tube 0) rises ``at`` m, then bends ``bend`` degrees off the vertical and goes on
    ``leader`` m, keeping its diameter (tapering to half at its tip); the side branch (tube 1,
    parent 0) leaves the trunk's axis at the bend only ``side`` degrees off the vertical,
    thinner (``r_side``) and shorter (``length``).  Direction alone names the side branch as the
    way on; reach and diameter name the leader.

    Returns
    -------
    tree : Tree
    truth : GroundTruth
    """
    y = np.linspace(0.0, at, 11)
    d = np.array([np.sin(np.radians(bend)), np.cos(np.radians(bend)), 0.0])
    s = np.linspace(0.0, leader, 21)[1:]
    centres = np.concatenate([np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1),
                              np.array([0.0, at, 0.0]) + s[:, None] * d])
    n = len(centres)
    radii = np.r_[np.full(len(y), r_trunk), np.linspace(r_trunk, 0.5 * r_trunk, n - len(y))]
    trunk = tube(centres, radii, sides)
    e = np.array([-np.sin(np.radians(side)), np.cos(np.radians(side)), 0.0])
    s2 = np.linspace(0.0, length, 11)
    branch = tube(np.array([0.0, at, 0.0]) + s2[:, None] * e,
                  np.linspace(r_side, 0.5 * r_side, 11), sides)
    out = welded_tubes([trunk, branch])
    return tree_of(*out, parent=[-1, 0], attach=[np.nan, at / 0.1])


def cone_twig_tree(r_twig=0.11, r_end=0.055, r_below=0.07, angle=30.0, at=1.0, limb=3.0,
                   twig=1.2, sides=12):
    """A welded limb that tapers at a junction, and a twig as thick as the limb below it.

    The limb (tube 0, 3 m, rings every 0.1 m) narrows from 0.1 at its base to ``r_below`` at
    ``at`` and to ``r_end`` 0.2 m further, then goes on straight to 0.4 ``r_end`` at its tip;
    the twig (tube 1, parent 0) is a cone of one section from the limb's axis at ``at``,
    ``angle`` degrees off it, ``r_twig`` at its base, 1.2 m long: thicker than the limb's
    end, as ez-tree's oak twigs are thicker than the limb end they leave.  Welded, the twig's
    arm is the thickest and the limb's end is under ``MAIN_RATIO`` of it; direction and
    reach name the limb, diameter the twig.

    Returns
    -------
    tree : Tree
    truth : GroundTruth
    """
    y = np.linspace(0.0, limb, int(round(limb / 0.1)) + 1)
    radii = np.interp(y, [0.0, at, at + 0.2, limb], [0.1, r_below, r_end, 0.4 * r_end])
    trunk = tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1), radii, sides)
    d = np.array([np.sin(np.radians(angle)), np.cos(np.radians(angle)), 0.0])
    s = np.array([0.0, twig])
    branch = tube(np.array([0.0, at, 0.0]) + s[:, None] * d, np.array([r_twig, 0.01]), sides)
    out = welded_tubes([trunk, branch])
    return tree_of(*out, parent=[-1, 0], attach=[np.nan, at / 0.1])


def bridged_y_tree(gap=0.03, ring=8):
    """The welded Y of :func:`y_tree` whose branch's outer part hangs on by slivers only.

    The branch is cut at its ring ``ring``: the part beyond it gets its own copy of that ring
    and moves ``gap`` m further out along the branch, and one degenerate triangle per ring
    vertex ``(k_j, k'_j, k'_j)`` joins each vertex to its copy, so that the two parts are one
    surface only through edges that no proper triangle holds (as the collapsed sliver
    triangles at a welded twig's tip do, ez-tree Bush 3).

    Returns
    -------
    tree : Tree
        Trunk only (no truth: the true answer is the Y's, two pieces).
    outer : (u,) int64
        Vertex ids of the branch's outer part (the ring copy included).
    """
    tree, truth = y_tree()
    pos, faces = tree.trunk.positions.copy(), tree.trunk.faces.copy()
    d = np.array([np.sin(np.radians(45)), np.cos(np.radians(45)), 0.0])
    k = truth.rings[1][ring]
    along = (pos - [0.0, 1.0, 0.0]) @ d
    outer_f = (truth.face_branch == 1) & (along[faces] >= along[k].min() - 1e-6).all(axis=1)
    n = len(pos)
    copy = np.arange(n)
    copy[k] = n + np.arange(len(k))
    pos = np.vstack([pos, pos[k]])
    faces[outer_f] = copy[faces[outer_f]]
    outer = np.unique(faces[outer_f])
    pos[outer] += gap * d
    faces = np.vstack([faces, np.stack([k, copy[k], copy[k]], axis=1)])
    from vegbake.io.mesh import _area_weighted_normals

    trunk = Mesh(positions=pos, normals=_area_weighted_normals(pos, faces),
                 uvs=np.zeros((len(pos), 2)), faces=faces, name="trunk")
    return Tree(trunk=trunk, leaves=None, source="synthetic"), outer
