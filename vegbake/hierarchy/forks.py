"""Forks: cut a weld that fused the arms of a split into one V-shaped tube.

A generator that forks a branch (a dichotomous split: Weber-Penn generators, Blender's Sapling)
starts two or more arms at one ring of the parent, each arm a tube of its own.  Where two arms
start with coincident first rings, the weld by position (:func:`segment.weld`, there for UV
seams) joins them into one tube with two open ends, both at twig tips: a V whose skeleton would
run from tip to tip and that touches its parent nowhere but in the middle.

Such a tube **folds** at the shared ring: the rings on both sides of it lie on the same side of
its plane, which a tube of one branch does only where it zig-zags back on itself (ez-tree's
trellis twigs), and the fold ring lies inside another branch (the parent the arms leave),
which a zig-zag does not.  Each
fold ring is cut: the vertices of the input that only faces on one side of the fold use get a
weld id of their own, so the arms become separate components again.  Input vertices that faces
on both sides share (a mesh written welded) stay as they are: those arms stay one branch.

The cut runs before the skeletons, so every later stage sees ordinary tubes; without a fold the
weld ids are returned unchanged (outputs stay byte-identical).
"""

from __future__ import annotations

import numpy as np

from .segment import components
from .skeleton import ring_polylines

__all__ = ["split_pinches", "fold_rings", "cut_folds"]

#: A neighbour ring counts as on one side of a ring's plane when its centre is at least this
#: fraction of the step between the centres off the plane (rings of a tube: about 1).
FOLD_SIDE = 0.2


def split_pinches(weld_id: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Undo the weld where it joins surfaces at single vertices only (a pinch).

    Two arms whose first rings are rotated copies of each other (Sapling's trunk splits) share
    only the vertices that happen to coincide: welded, they touch at isolated vertices and
    become one component.  Around a welded vertex, the faces that share an edge at it form a
    fan; a vertex with two or more fans is a pinch, and each fan gets a vertex of its own (input
    vertices are never split: fans that share one stay together), where that parts the mesh
    into more components; a pinch inside one surface (a twig's tip ring collapsed below the
    weld tolerance, ez-tree's evergreens) stays.  A UV seam or a mesh written face by face is
    joined along welded edges, so it keeps one fan per vertex.

    Parameters
    ----------
    weld_id : (n,) int64
        Weld id of every input vertex.
    faces : (m, 3) int

    Returns
    -------
    (n,) int64
        ``weld_id`` itself when no vertex is a pinch, else new ids (first-occurrence order).
    """
    m = len(faces)
    if m == 0:
        return weld_id
    w = int(weld_id.max()) + 1
    f = weld_id[faces]
    centre = f.ravel()                                    # (3m,) corner -> welded vertex
    other1 = f[:, [1, 2, 0]].ravel()
    other2 = f[:, [2, 0, 1]].ravel()
    corners = np.arange(3 * m)
    # corners at one vertex sharing a manifold edge (centre, x) are in one fan; so are the
    # corners of one input vertex.  An edge of three or more faces (tubes that share a ring:
    # a parent's last ring and the first rings of the arms of its fork) joins nothing.
    lo = np.minimum(f, np.roll(f, -1, axis=1)).ravel()
    hi = np.maximum(f, np.roll(f, -1, axis=1)).ravel()
    _, einv, ecount = np.unique(lo * w + hi, return_inverse=True, return_counts=True)
    # corner c of face i lies on its edges (c, c+1) and (c-1, c)
    e_next = einv.reshape(-1, 3)
    e_prev = np.roll(e_next, 1, axis=1)
    manifold_next = ecount[e_next.ravel()] <= 2
    manifold_prev = ecount[e_prev.ravel()] <= 2
    # a triangle written twice on one welded triple (two tubes that overlap exactly for a few
    # rings: Sapling's weeping_willow twigs) joins nothing either, or the overlap's rim edges
    # (one face of each tube) would fuse the two tubes into one fan
    srt = np.sort(f, axis=1)
    if w < 2 ** 20:
        _, tinv, tcount = np.unique((srt[:, 0] * w + srt[:, 1]) * w + srt[:, 2],
                                    return_inverse=True, return_counts=True)
    else:  # the key would overflow int64
        _, tinv, tcount = np.unique(srt, axis=0, return_inverse=True, return_counts=True)
    dup = np.repeat(tcount[tinv.ravel()] > 1, 3)
    if dup.any():
        manifold_next &= ~dup
        manifold_prev &= ~dup
    key_e = np.concatenate([centre * w + other1, centre * w + other2])
    ok = np.concatenate([manifold_next, manifold_prev])
    _, ke = np.unique(key_e, return_inverse=True)
    ke = ke.ravel()
    n_e = int(ke.max()) + 1
    node_v = n_e + faces.ravel()
    from scipy import sparse
    from scipy.sparse import csgraph

    n_nodes = 3 * m + n_e + len(weld_id)
    rows = np.concatenate([np.tile(corners, 2)[ok], corners])
    cols = np.concatenate([(3 * m + ke)[ok], 3 * m + node_v])
    g = sparse.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n_nodes, n_nodes))
    _, fan = csgraph.connected_components(g, directed=False)
    fan_c = fan[:3 * m]
    # fans per welded vertex
    pair = np.unique(centre.astype(np.int64) * n_nodes + fan_c)
    n_fans = np.bincount(pair // n_nodes, minlength=w)
    if (n_fans <= 1).all():
        return weld_id
    new = weld_id.copy()
    inp = faces.ravel()
    pinch = n_fans[centre] > 1
    # an input vertex at a pinch takes the id of its fan
    new[inp[pinch]] = w + fan_c[pinch]
    # ... where that parts surfaces: a pinch inside one surface (a twig's tip ring collapsed
    # below the weld tolerance, whose slivers were dropped) stays welded
    _, comp = components(new, faces)
    cmin = np.full(w, np.iinfo(np.int64).max)
    cmax = np.full(w, -1)
    np.minimum.at(cmin, weld_id[inp[pinch]], comp[inp[pinch]])
    np.maximum.at(cmax, weld_id[inp[pinch]], comp[inp[pinch]])
    parts = cmax > cmin
    if not parts.any():
        return weld_id
    stay = ~parts[weld_id] & (new != weld_id)
    new[stay] = weld_id[stay]
    _, first, inv = np.unique(new, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return rank[inv.ravel()]


def _ring_normals(positions_w, comp_w, level, tube, k, n_comp):
    """Normal of each ring's best-fit plane (smallest principal axis), (c, k, 3)."""
    vt = np.nonzero(tube[comp_w])[0]
    grp = comp_w[vt] * k + level[vt]
    n = n_comp * k
    cnt = np.maximum(np.bincount(grp, minlength=n), 1)
    p = positions_w[vt]
    mean = np.stack([np.bincount(grp, weights=p[:, i], minlength=n) for i in range(3)], -1)
    mean /= cnt[:, None]
    d = p - mean[grp]
    cov = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            c = np.bincount(grp, weights=d[:, i] * d[:, j], minlength=n)
            cov[:, i, j] = c
            cov[:, j, i] = c
    _, vec = np.linalg.eigh(cov)
    return vec[:, :, 0].reshape(n_comp, k, 3)


def fold_rings(positions_w, comp_w, graph, faces_w, n_comp, ring=False):
    """Interior rings of tube components at which the tube folds back (a fused fork).

    Parameters
    ----------
    positions_w : (w, 3) float
    comp_w : (w,) int
    graph, faces_w, n_comp
        As :func:`skeleton.skeletonize` takes them.
    ring : optional
        :func:`skeleton.ring_polylines` of these arguments if already computed (False:
        computed here).

    Returns
    -------
    comp : (f,) int64
        Component of each fold.
    index : (f,) int64
        The fold ring (ring number from the component's source loop).
    level : (w,) int64 or None
        Ring number of every welded vertex (None when there is no tube).
    """
    if ring is False:
        ring = ring_polylines(positions_w, comp_w, graph, faces_w, n_comp)
    empty = np.zeros(0, np.int64)
    if ring is None:
        return empty, empty, None
    tube, points, count, _, level = ring
    k = points.shape[1]
    if k < 3 or not (tube & (count >= 3)).any():
        return empty, empty, level
    normal = _ring_normals(positions_w, comp_w, level, tube, k, n_comp)
    prev = points[:, :-2] - points[:, 1:-1]
    nxt = points[:, 2:] - points[:, 1:-1]
    nm = normal[:, 1:-1]
    a = np.einsum("cki,cki->ck", prev, nm)
    b = np.einsum("cki,cki->ck", nxt, nm)
    la = np.linalg.norm(prev, axis=-1)
    lb = np.linalg.norm(nxt, axis=-1)
    valid = (np.arange(1, k - 1)[None, :] < (count - 1)[:, None]) & tube[:, None]
    fold = valid & (a * b > 0) & (np.abs(a) >= FOLD_SIDE * la) & (np.abs(b) >= FOLD_SIDE * lb) \
        & (la > 0) & (lb > 0)
    c, i = np.nonzero(fold)
    i = i + 1
    if len(c):
        # the arms of a fork start inside their parent: a fold elsewhere is one tube bent
        # back on itself (ez-tree's trellis twigs zig-zag so, their segments welded into one)
        from ..geometry.capsules import Capsules

        _, _, _, radius, _ = ring
        seglen = np.linalg.norm(np.diff(points, axis=1), axis=-1)
        cum = np.concatenate([np.zeros((n_comp, 1)), np.cumsum(seglen, axis=1)], axis=1)
        caps = Capsules.from_polylines(points, cum, np.where(tube, count, 1), radius)
        if len(caps):
            seg, dist, _, rad = caps.candidates(points[c, i], k=16)
            inside = ((dist <= rad) & (caps.owner[seg] != c[:, None])).any(axis=1)
        else:
            inside = np.zeros(len(c), bool)
        c, i = c[inside], i[inside]
    return c.astype(np.int64), i.astype(np.int64), level


def cut_folds(weld_id, faces, comp_w, fold_comp, fold_index, level):
    """New weld ids with every fold ring cut between its two sides.

    Parameters
    ----------
    weld_id : (n,) int64
        Weld id of every input vertex (:func:`segment.weld`).
    faces : (m, 3) int
        Input faces.
    comp_w : (w,) int
        Component of every welded vertex.
    fold_comp, fold_index : (f,) int
        From :func:`fold_rings`.
    level : (w,) int
        Ring number of every welded vertex.

    Returns
    -------
    (n,) int64
        Weld ids: an input vertex of a fold ring that only faces beyond the fold use (larger
        ring numbers) gets a new id, one per welded vertex; the others keep theirs.
    """
    w = int(weld_id.max()) + 1 if len(weld_id) else 0
    fold_at = np.full(int(comp_w.max()) + 1 if len(comp_w) else 0, -1, np.int64)
    # one fold per component per pass (the next pass finds the others)
    o = np.lexsort((fold_index, fold_comp))
    first = np.r_[True, fold_comp[o][1:] != fold_comp[o][:-1]] if len(o) else np.zeros(0, bool)
    fold_at[fold_comp[o][first]] = fold_index[o][first]
    fw = faces.ravel()
    lw = level[weld_id[fw]]
    cw = comp_w[weld_id[fw]]
    at = fold_at[cw]
    on_ring = (at >= 0) & (lw == at)
    # the side of each face at a fold ring: beyond when one of its corners is past the ring
    fl = lw.reshape(-1, 3)
    fat = at.reshape(-1, 3)[:, 0]
    beyond_face = (fat >= 0) & (fl.max(axis=1) > fat) & (fl.min(axis=1) >= fat)
    before_face = (fat >= 0) & (fl.min(axis=1) < fat)
    beyond = np.repeat(beyond_face, 3)
    before = np.repeat(before_face, 3)
    n = len(weld_id)
    uses_beyond = np.zeros(n, bool)
    uses_before = np.zeros(n, bool)
    uses_beyond[fw[on_ring & beyond]] = True
    uses_before[fw[on_ring & before]] = True
    move = uses_beyond & ~uses_before
    if not move.any():
        return weld_id
    # a fold ring's welded vertex whose input vertices on both sides all stayed apart is cut
    new = weld_id.copy()
    mw = np.unique(weld_id[move])
    remap = np.full(w, -1, np.int64)
    remap[mw] = w + np.arange(len(mw))
    new[move] = remap[weld_id[move]]
    # ids in order of first occurrence (as segment.weld numbers them), none left unused
    _, first, inv = np.unique(new, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return rank[inv.ravel()]
