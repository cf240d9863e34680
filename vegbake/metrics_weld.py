"""Accuracy metrics for welded trunks (one connected surface cut into branch pieces).

On a welded tree the cut between a parent and a child runs near, not exactly on, the line
where the generator's tubes meet, so a piece holds a few triangles of its neighbour; the
separate-tree metrics (:mod:`vegbake.metrics`) would call every such piece impure.  Here a
piece stands for the logical branch that holds most of its **area**, and:

* :func:`weld_hierarchy_scores`: a logical branch is right when it has pieces, its first
  piece hangs from a piece of its true parent's logical branch (a stem from nothing) and its
  other pieces hang from its own; the share of the trunk's area on pieces of the right
  logical branch is reported too;
* :func:`weld_leaf_scores`: the logical branch of the piece each leaf is bound to;
* :func:`weld_junction_gaps`: every welded vertex where a child's triangles meet its true
  parent's, displaced by the oracle, against the true parent's animated surface there (its
  surviving ring vertices' mean displacement, blended between rings at the vertex's place
  along the parent), as a fraction of the tree height;
* :func:`weld_stretch`: each true segment's ring-centre polyline over its rings that survived
  the union (a ring inside the parent is gone);
* :func:`edge_stretch`: the relative length change of every trunk edge (any tree).
"""

from __future__ import annotations

import numpy as np

from .metrics import CHECK_TIMES, _displace, leaf_scores, logical_branches, oracle_params
from .metrics_oracle import blend_motion, group_motion
from .tree import Tree
from .wind.params import WindParams

__all__ = ["crossing_edges", "crossing_branches", "piece_logical", "weld_hierarchy_scores", "weld_leaf_scores", "weld_junction_gaps",
           "weld_stretch", "edge_stretch", "trunk_edges"]


def _face_area(tree):
    p = tree.trunk.positions[tree.trunk.faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def piece_logical(tree: Tree, truth):
    """The logical branch of each piece (most area) and its purity.

    Returns
    -------
    logical_of_piece : (b,) int64
        True chain head.
    purity : (b,) float64
        Share of the piece's area in that logical branch.
    area : (b, t) float64
        Area of each piece in each logical branch (indexed by chain head).
    """
    br = tree.branches
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    fb = br.vertex_branch[tree.trunk.faces[:, 0]]
    b, t = br.n_branches, truth.n_segments
    area = np.bincount(fb * t + logical[truth.face_branch], weights=_face_area(tree),
                       minlength=b * t).reshape(b, t)
    lp = np.argmax(area, axis=1)
    tot = np.maximum(area.sum(axis=1), 1e-300)
    return lp, area[np.arange(b), lp] / tot, area


def weld_hierarchy_scores(tree: Tree, truth) -> dict:
    """Parents per logical branch on a welded tree (module docstring).

    Returns
    -------
    dict
        ``n_logical``, ``parent_right``, ``parent_frac``, ``missing`` (logical branches with
        no piece), ``area_right`` (share of the trunk's area on the right logical branch),
        ``min_purity``, ``n_found``, ``wrong_parent`` (chain heads), ``n_crossing`` (logical
        branches welded to an unrelated branch, :func:`crossing_branches`) and
        ``parent_frac_clear`` (the share right among the others).
    """
    br = tree.branches
    logical, lparent, _ = logical_branches(truth.parent, truth.continuation)
    heads = np.unique(logical)
    lp, purity, area = piece_logical(tree, truth)
    par = br.parent
    par_l = np.where(par >= 0, lp[np.maximum(par, 0)], -1)
    own = par_l == lp                                    # a further piece of the same branch
    # the chain head's parent logical branch
    head_parent = np.where(truth.parent >= 0, logical[np.maximum(truth.parent, 0)], -1)
    tp = head_parent[lp]
    ok_piece = own | (par_l == tp)
    n_first = np.bincount(lp[~own], minlength=truth.n_segments)
    bad = np.ones(truth.n_segments, bool)
    bad[heads] = False
    np.logical_or.at(bad, lp, ~ok_piece)
    bad |= n_first != 1
    has = np.zeros(truth.n_segments, bool)
    has[lp] = True
    wrong = heads[bad[heads]]
    missing = heads[~has[heads]]
    total = area.sum()
    right_area = area[np.arange(br.n_branches), lp].sum()
    n = len(heads)
    cross = crossing_branches(tree, truth)
    clear = heads[~cross[heads]]
    n_clear_right = int((~bad[clear]).sum())
    return {"n_logical": int(n), "n_found": int(br.n_branches),
            "n_crossing": int(cross[heads].sum()),
            "parent_frac_clear": float(n_clear_right / max(len(clear), 1)),
            "parent_right": int(n - len(wrong)), "parent_frac": float((n - len(wrong)) / max(n, 1)),
            "missing": int(len(missing)), "area_right": float(right_area / max(total, 1e-300)),
            "min_purity": float(purity.min()) if len(purity) else 1.0,
            "wrong_parent": [int(x) for x in wrong]}


def weld_leaf_scores(tree: Tree, truth) -> dict:
    """Leaves on the right logical branch, through the pieces' logical branches."""
    if tree.wind is None:
        return leaf_scores(tree, truth)
    return leaf_scores(tree, truth, branch_logical=piece_logical(tree, truth)[0])


def _ring_centres(values, truth, alive):
    """Mean of each ring's surviving vertices (NaN rows where none survived)."""
    out = []
    for r, a in zip(truth.rings, alive):
        v = values[np.maximum(r, 0)] * a[..., None]
        n = a.sum(axis=1)
        out.append(np.where(n[:, None] > 0, v.sum(axis=1) / np.maximum(n, 1)[:, None], np.nan))
    return out


def weld_junction_gaps(tree: Tree, truth, *, strength: float = 3.0, times=CHECK_TIMES,
                       params: WindParams | None = None) -> np.ndarray:
    """Worst gap, per true segment, of its junction vertices from its true parent's surface.

    The junction vertices of a child are the welded vertices that belong both to one of its
    triangles and to one of its true parent's (the line where the tubes meet).  The
    parent's animated surface at a vertex: the motion of the parent's surviving ring vertices
    at the vertex, per ring (mean displacement plus the ring's turn,
    :func:`vegbake.metrics_oracle.group_motion`), blended linearly between the two rings
    around the vertex's projection on the parent's rest ring-centre polyline.

    Returns
    -------
    (t,) float64
        Fraction of the tree height; 0 for stems and segments without junction vertices
        (a continuation welded onto its parent's last ring shares it).
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    h = max(tree.height, 1e-12)
    faces = tree.trunk.faces
    pos = tree.trunk.positions
    t = truth.n_segments
    alive = getattr(truth, "rings_alive", None) or [np.ones(r.shape, bool) for r in truth.rings]
    # vertices shared by a child's and its parent's triangles
    fv = faces.ravel()
    fs = np.repeat(truth.face_branch, 3)
    pair = np.unique(fv * t + fs)
    pv, ps = pair // t, pair % t
    # per vertex: the segments touching it (pairs sorted by vertex)
    kids, parv = [], []
    starts = np.r_[0, np.nonzero(np.diff(pv))[0] + 1]
    n_per = np.diff(np.r_[starts, len(pv)])
    multi = np.nonzero(n_per >= 2)[0]
    for m in multi:
        segs = ps[starts[m]:starts[m] + n_per[m]]
        v = pv[starts[m]]
        for c in segs:
            pc = truth.parent[c]
            if pc >= 0 and pc in segs and not truth.continuation[c]:
                kids.append(c)
                parv.append(v)
    gaps = np.zeros(t)
    if not kids:
        return gaps
    kids = np.array(kids, np.int64)
    verts = np.array(parv, np.int64)
    par = truth.parent[kids]
    rest_c = _ring_centres(pos, truth, alive)
    # ring coordinate of each junction vertex on its parent's rest ring-centre polyline
    coord = np.zeros(len(kids))
    for q in np.unique(par):
        sel = np.nonzero(par == q)[0]
        c = rest_c[q]
        good = np.nonzero(np.isfinite(c[:, 0]))[0]
        if len(good) < 2:
            coord[sel] = good[0] if len(good) else 0
            continue
        a, b = c[good[:-1]], c[good[1:]]
        x = pos[verts[sel]][:, None, :]
        d = b - a
        tt = np.clip(np.einsum("nkj,kj->nk", x - a, d) / np.maximum((d * d).sum(1), 1e-30), 0, 1)
        dist = np.linalg.norm(x - (a + tt[..., None] * d), axis=2)
        best = np.argmin(dist, axis=1)
        i0, i1 = good[:-1][best], good[1:][best]
        coord[sel] = i0 + tt[np.arange(len(sel)), best] * (i1 - i0)
    i = np.floor(coord).astype(np.int64)
    frac = (coord - i)[:, None]
    # the surviving members of every ring, one group per ring (the parent's rings turn with
    # its tangent: their motion at each junction vertex, metrics_oracle.group_motion)
    n_r = np.array([len(r) for r in truth.rings], np.int64)
    first = np.cumsum(n_r) - n_r
    mem_v = np.concatenate([r[a] for r, a in zip(truth.rings, alive)]).astype(np.int64)
    mem_g = np.concatenate([(first[q] + np.nonzero(a)[0]) for q, a in enumerate(alive)])
    n_g = int(n_r.sum())
    has = np.bincount(mem_g, minlength=n_g) > 0
    lo_g = first[par] + np.minimum(i, n_r[par] - 1)
    hi_g = first[par] + np.minimum(i + 1, n_r[par] - 1)
    lo_g, hi_g = np.where(has[lo_g], lo_g, hi_g), np.where(has[hi_g], hi_g, lo_g)
    ok = has[lo_g] & has[hi_g]
    x = pos[verts]
    for time in times:
        dsp = _displace(tree, w.weights, w.rows, p, time, w.curve)
        c, a, m = group_motion(pos[mem_v], dsp[mem_v], mem_g, n_g)
        target = blend_motion(c, a, m, lo_g, hi_g, frac, x)
        g = np.where(ok, np.linalg.norm(dsp[verts] - target, axis=1) / h, 0.0)
        np.maximum.at(gaps, kids, g)
    return gaps


def weld_stretch(tree: Tree, truth, *, strength: float = 3.0, times=CHECK_TIMES,
                 params: WindParams | None = None) -> np.ndarray:
    """Worst relative length change of each true segment's surviving ring-centre polyline.

    Only rings of which every vertex survived the union are used (a ring partly inside
    another tube would mix in the other tube's surface).

    Returns
    -------
    (t,) float64
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    pos = tree.trunk.positions
    alive = getattr(truth, "rings_alive", None) or [np.ones(r.shape, bool) for r in truth.rings]
    full = [a.all(axis=1) for a in alive]

    def lengths(x):
        out = np.zeros(truth.n_segments)
        for k, (r, f) in enumerate(zip(truth.rings, full)):
            if f.sum() >= 2:
                c = x[r[f]].mean(axis=1)
                out[k] = np.linalg.norm(np.diff(c, axis=0), axis=1).sum()
        return out

    l0 = lengths(pos)
    out = np.zeros(truth.n_segments)
    for t in times:
        lt = lengths(pos + _displace(tree, w.weights, w.rows, p, t, w.curve))
        out = np.maximum(out, np.where(l0 > 0, np.abs(lt / np.maximum(l0, 1e-300) - 1.0), 0.0))
    return out


def trunk_edges(tree: Tree) -> np.ndarray:
    """Unique edges of the trunk mesh, (e, 2) int64 (vertex pairs, smaller id first)."""
    f = tree.trunk.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n = max(tree.trunk.n_vertices, 1)
    key = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def edge_stretch(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                 params: WindParams | None = None) -> np.ndarray:
    """Worst relative length change of every trunk edge in the oracle.

    Returns
    -------
    (e,) float64
        ``max_t |L(t) / L0 - 1|`` per edge of :func:`trunk_edges`.
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    pos = tree.trunk.positions
    e = trunk_edges(tree)
    l0 = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
    ok = l0 > 1e-9 * max(tree.height, 1e-12)
    out = np.zeros(len(e))
    for t in times:
        x = pos + _displace(tree, w.weights, w.rows, p, t, w.curve)
        lt = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
        out = np.maximum(out, np.where(ok, np.abs(lt / np.where(ok, l0, 1.0) - 1.0), 0.0))
    return out


def crossing_edges(tree: Tree, truth) -> np.ndarray:
    """Trunk edges (of :func:`trunk_edges`) where two unrelated true branches were welded.

    An edge whose triangles come from two logical branches of which neither is the other's
    parent lies where two branches cross or touch (the union glued them; separate, they
    pass through each other).  No segmentation can keep such an edge rigid while the two
    branches sway independently.

    Returns
    -------
    (e,) bool
    """
    f = tree.trunk.faces
    n = max(tree.trunk.n_vertices, 1)
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    head_parent = np.where(truth.parent >= 0, logical[np.maximum(truth.parent, 0)], -1)
    lt = np.tile(logical[truth.face_branch], 3)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    key = e[:, 0] * n + e[:, 1]
    uk, inv = np.unique(key, return_inverse=True)
    lo = np.full(len(uk), np.iinfo(np.int64).max)
    hi = np.full(len(uk), -1)
    np.minimum.at(lo, inv, lt)
    np.maximum.at(hi, inv, lt)
    related = (lo == hi) | (head_parent[lo] == hi) | (head_parent[hi] == lo)
    return ~related


def crossing_branches(tree: Tree, truth) -> np.ndarray:
    """Logical branches welded to an unrelated branch somewhere (:func:`crossing_edges`).

    Returns
    -------
    (t,) bool
        Indexed by segment; True on the chain heads of such branches.
    """
    f = tree.trunk.faces
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    e = trunk_edges(tree)
    cross = crossing_edges(tree, truth)
    out = np.zeros(truth.n_segments, bool)
    if not cross.any():
        return out
    # logical branches of the triangles on those edges' vertices
    bad_v = np.zeros(tree.trunk.n_vertices, bool)
    bad_v[e[cross].ravel()] = True
    touch = bad_v[f].any(axis=1)
    out[logical[truth.face_branch[touch]]] = True
    return out
