"""Accuracy against a generator's truth (:class:`GroundTruth`, never vegbake's choices):
parents and levels of logical branches, leaf binding, tear gaps from the true parent and
stretch of the true branches, in the wind oracle (see :mod:`vegbake.metrics`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tree import Tree
from .wind.params import WindParams
from .metrics_oracle import (CHECK_TIMES, _displace, _polyline_length, blend_motion, group_motion,
                             oracle_params)

__all__ = ["GroundTruth", "logical_branches", "match_branches", "hierarchy_scores",
           "leaf_scores", "true_tear_gaps", "true_stretch", "true_chains",
           "true_chain_stretch"]


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """A generator's own record of a tree, in the numbering of the loaded meshes.

    Attributes
    ----------
    face_branch : (m,) int64
        True branch (generator segment) of each trunk triangle.
    parent : (t,) int64
        Parent segment of each segment, -1 for a stem.
    continuation : (t,) bool
        The segment grows on from its parent's tip as the same logical branch.
    leaf_face_branch : (ml,) int64 or None
        Segment that carries each leaf triangle.
    rings : list of (r, k) int64 arrays or None
        Trunk vertex indices of each segment's cross-section rings, base ring first.
    attach : (t,) float64 or None
        Where each segment grows from its parent: ring coordinate ``i + alpha`` on the
        parent's rings (NaN for stems).
    name : str
    """

    face_branch: np.ndarray
    parent: np.ndarray
    continuation: np.ndarray
    leaf_face_branch: np.ndarray | None = None
    rings: list | None = None
    attach: np.ndarray | None = None
    name: str = ""

    @property
    def n_segments(self) -> int:
        return int(len(self.parent))


def logical_branches(parent: np.ndarray, continuation: np.ndarray):
    """Continuation chains as logical branches.

    Parameters
    ----------
    parent : (t,) int
    continuation : (t,) bool

    Returns
    -------
    logical : (t,) int64
        Chain head (first segment) of each segment's chain.
    logical_parent : (t,) int64
        Chain head of the chain each chain head grows from (-1 for stems); for a
        continuation, its own chain head.
    level : (t,) int64
        Depth of the segment's logical branch (stems 0).
    """
    t = len(parent)
    logical = np.arange(t)
    par = np.maximum(parent, 0)
    for _ in range(t + 1):
        nxt = np.where(continuation & (parent >= 0), logical[par], np.arange(t))
        if np.array_equal(nxt, logical):
            break
        logical = nxt
    head_parent = np.where(parent >= 0, logical[par], -1)
    logical_parent = np.where(continuation, logical, head_parent)
    level = np.zeros(t, np.int64)
    for _ in range(t + 1):
        hp = head_parent[logical]
        nxt = np.where(hp >= 0, level[np.maximum(hp, 0)] + 1, 0)
        if np.array_equal(nxt, level):
            break
        level = nxt
    return logical, logical_parent, level


def match_branches(tree: Tree, truth: GroundTruth):
    """Map vegbake's branches to true segments by their triangles.

    Returns
    -------
    found_seg : (b,) int64
        The true segment holding most of the branch's triangles (ties: the lowest).
    found_first : (b,) int64
        The true segment nearest the chain head among the branch's triangles.
    impure : (b,) bool
        The branch holds triangles of more than one logical branch.
    """
    br = tree.branches
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    face_found = br.vertex_branch[tree.trunk.faces[:, 0]]
    b = br.n_branches
    t = truth.n_segments
    pair = face_found * t + truth.face_branch
    counts = np.bincount(pair, minlength=b * t).reshape(b, t)
    found_seg = np.argmax(counts, axis=1)
    present = counts > 0
    log_present = np.zeros((b, t), bool)
    rows, segs = np.nonzero(present)
    log_present[rows, logical[segs]] = True
    impure = log_present.sum(axis=1) > 1
    # the segment of a chain nearest its head: chain position by following parents
    depth = np.zeros(t, np.int64)
    par = np.maximum(truth.parent, 0)
    for _ in range(t + 1):
        nxt = np.where(truth.continuation & (truth.parent >= 0), depth[par] + 1, 0)
        if np.array_equal(nxt, depth):
            break
        depth = nxt
    key = np.where(present, depth[None, :], np.iinfo(np.int64).max)
    found_first = np.argmin(key, axis=1)
    return found_seg, found_first, impure


def hierarchy_scores(tree: Tree, truth: GroundTruth) -> dict:
    """Parent and level of every logical branch against the truth.

    A logical branch counts as right when every vegbake branch that holds its triangles has
    the right parent: the one holding the chain head must hang from the true parent's
    logical branch, the others (continuation pieces) from the same logical branch.

    Returns
    -------
    dict
        ``n_logical``, ``parent_right``, ``level_right`` (counts of logical branches),
        ``parent_frac``, ``level_frac``, ``impure`` (vegbake branches mixing logical
        branches), ``missing`` (logical branches vegbake has no branch for), and
        ``wrong_parent`` / ``wrong_level``: lists of true chain heads.
    """
    br = tree.branches
    logical, logical_parent, tlevel = logical_branches(truth.parent, truth.continuation)
    found_seg, found_first, impure = match_branches(tree, truth)
    flog = logical[found_first]
    is_head = ~truth.continuation[found_first] | (truth.parent[found_first] < 0)
    expected = np.where(is_head, logical_parent[found_first], flog)
    fpar = br.parent
    actual = np.where(fpar >= 0, flog[np.maximum(fpar, 0)], -1)
    ok_parent = (actual == expected) & ~impure
    ok_level = (br.level == tlevel[found_first]) & ~impure
    heads = np.unique(logical)
    bad_p = np.zeros(truth.n_segments, bool)
    bad_l = np.zeros(truth.n_segments, bool)
    np.logical_or.at(bad_p, flog, ~ok_parent)
    np.logical_or.at(bad_l, flog, ~ok_level)
    covered = np.zeros(truth.n_segments, bool)
    covered[flog] = True
    missing = heads[~covered[heads]]
    bad_p[missing] = True
    bad_l[missing] = True
    n = len(heads)
    wp = heads[bad_p[heads]]
    wl = heads[bad_l[heads]]
    return {
        "n_logical": int(n), "n_found": int(br.n_branches),
        "parent_right": int(n - len(wp)), "level_right": int(n - len(wl)),
        "parent_frac": float((n - len(wp)) / max(n, 1)),
        "level_frac": float((n - len(wl)) / max(n, 1)),
        "impure": int(impure.sum()), "missing": int(len(missing)),
        "wrong_parent": [int(x) for x in wp], "wrong_level": [int(x) for x in wl],
    }


def leaf_scores(tree: Tree, truth: GroundTruth, branch_logical=None) -> dict:
    """The logical branch each leaf is bound to, against the truth.

    A leaf is a connected component of the leaves mesh (vegbake's leaf); its true branch is
    the one that carries its first triangle.

    Parameters
    ----------
    tree : Tree
    truth : GroundTruth
    branch_logical : (b,) int, optional
        The true logical branch of each of vegbake's branches (default: through
        :func:`match_branches`; a welded tree's pieces pass their own,
        :func:`vegbake.metrics_weld.piece_logical`).

    Returns
    -------
    dict
        ``n_leaves``, ``leaf_right`` and ``leaf_frac``.
    """
    w = tree.wind
    if tree.leaves is None or w is None or truth.leaf_face_branch is None \
            or not len(w.leaf_branch):
        return {"n_leaves": 0, "leaf_right": 0, "leaf_frac": 1.0}
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    if branch_logical is None:
        _, found_first, _ = match_branches(tree, truth)
        branch_logical = logical[found_first]
    leaf_of_face = w.leaf_of_vertex[tree.leaves.faces[:, 0]]
    n_leaf = len(w.leaf_branch)
    first_face = np.full(n_leaf, -1, np.int64)
    first_face[leaf_of_face[::-1]] = np.arange(len(leaf_of_face))[::-1]
    have = first_face >= 0
    true_b = logical[truth.leaf_face_branch[first_face[have]]]
    got = np.asarray(branch_logical)[w.leaf_branch[have]]
    right = int((true_b == got).sum())
    n = int(have.sum())
    return {"n_leaves": n, "leaf_right": right, "leaf_frac": float(right / max(n, 1))}


def _ring_table(truth: GroundTruth):
    """Flattened rings: ``verts`` (m,) trunk vertices, ``ring`` (m,) global ring id of each,
    ``first`` (t,) global id of each segment's ring 0, ``seg_of_ring`` (r,), ``n_rings``."""
    n_r = np.array([len(r) for r in truth.rings], np.int64)
    first = np.cumsum(n_r) - n_r
    verts = np.concatenate([r.ravel() for r in truth.rings])
    ring = np.concatenate([np.repeat(first[k] + np.arange(len(r)), r.shape[1])
                           for k, r in enumerate(truth.rings)])
    seg_of_ring = np.repeat(np.arange(len(n_r)), n_r)
    return verts, ring, first, seg_of_ring, int(n_r.sum())


def _ring_means(values, verts, ring, n_rings):
    cnt = np.maximum(np.bincount(ring, minlength=n_rings), 1)
    return np.stack([np.bincount(ring, weights=values[verts, i], minlength=n_rings)
                     for i in range(3)], axis=-1) / cnt[:, None]


def true_tear_gaps(tree: Tree, truth: GroundTruth, *, strength: float = 3.0,
                   times=CHECK_TIMES, params: WindParams | None = None) -> np.ndarray:
    """Worst gap of each segment's base ring from its true parent, over ``times``.

    The base ring's vertices are displaced by the oracle with the weights vegbake gave them;
    the parent's point is the motion of the true parent's two rings around the true
    attachment at the vertex (each ring's mean displacement plus its turn,
    :func:`vegbake.metrics_oracle.group_motion`), interpolated: the parent's rendered surface
    there.

    Returns
    -------
    (t,) float64
        Gap as a fraction of the tree height; 0 for stems.
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    h = max(tree.height, 1e-12)
    verts, ring, first, seg_of_ring, n_rings = _ring_table(truth)
    n_r = np.bincount(seg_of_ring, minlength=truth.n_segments)
    kids = np.nonzero(truth.parent >= 0)[0]
    par = truth.parent[kids]
    i = np.clip(np.floor(truth.attach[kids]).astype(np.int64), 0, n_r[par] - 1)
    j = np.minimum(i + 1, n_r[par] - 1)
    a = np.clip(truth.attach[kids] - i, 0.0, 1.0)[:, None]
    slot = np.full(truth.n_segments, -1, np.int64)
    slot[kids] = np.arange(len(kids))
    base = np.nonzero(np.isin(ring, first[kids]))[0]        # base-ring entries of the kids
    base_kid = slot[seg_of_ring[ring[base]]]
    gaps = np.zeros(truth.n_segments)
    pos = tree.trunk.positions
    bv = verts[base]
    ri, rj = (first[par] + i)[base_kid], (first[par] + j)[base_kid]
    ab = a[base_kid]
    for t in times:
        d = _displace(tree, w.weights, w.rows, p, t, w.curve)
        # the parent's rings' motion at each base vertex (they turn with the tangent)
        c, mean, lin = group_motion(pos[verts], d[verts], ring, n_rings)
        target = blend_motion(c, mean, lin, ri, rj, ab, pos[bv])
        g = np.linalg.norm(d[bv] - target, axis=1) / h
        worst = np.zeros(len(kids))
        np.maximum.at(worst, base_kid, g)
        gaps[kids] = np.maximum(gaps[kids], worst)
    return gaps


def true_stretch(tree: Tree, truth: GroundTruth, *, strength: float = 3.0,
                 times=CHECK_TIMES, params: WindParams | None = None) -> np.ndarray:
    """Worst relative length change of each segment's ring-centre polyline.

    Returns
    -------
    (t,) float64
        ``max_t |L(t) / L0 - 1|`` per segment.
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    pos = tree.trunk.positions
    verts, ring, _, seg_of_ring, n_rings = _ring_table(truth)
    same = seg_of_ring[1:] == seg_of_ring[:-1]                # consecutive rings of a segment

    def lengths(points):
        c = _ring_means(points, verts, ring, n_rings)
        step = np.linalg.norm(c[1:] - c[:-1], axis=1)
        return np.bincount(seg_of_ring[:-1][same], weights=step[same],
                           minlength=truth.n_segments)

    l0 = lengths(pos)
    out = np.zeros(truth.n_segments)
    for t in times:
        lt = lengths(pos + _displace(tree, w.weights, w.rows, p, t, w.curve))
        out = np.maximum(out, np.abs(lt / np.maximum(l0, 1e-12) - 1.0))
    return out


def true_chains(truth: GroundTruth) -> list:
    """Ring table of each logical branch: its segments' rings in order along the chain.

    Returns
    -------
    list of (r, m) int64
        Trunk vertex ids of each ring (a continuation's first ring, its parent's last, once).
    """
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    out = []
    for head in np.unique(logical):
        order = [head]
        members = np.nonzero(logical == head)[0]
        while True:
            nxt = [s for s in members if truth.continuation[s] and truth.parent[s] == order[-1]]
            if not nxt:
                break
            order.append(nxt[0])
        out.append(np.concatenate([truth.rings[s] if i == 0 else truth.rings[s][1:]
                                   for i, s in enumerate(order)]))
    return out


def true_chain_stretch(tree: Tree, truth: GroundTruth, *, strength: float = 3.0,
                       times=CHECK_TIMES, params: WindParams | None = None) -> np.ndarray:
    """Worst relative length change of each logical branch's ring-centre polyline.

    Returns
    -------
    (c,) float64
        ``max_t |L(t) / L0 - 1|`` per logical branch (order of :func:`true_chains`).
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    pos = tree.trunk.positions
    chains = true_chains(truth)

    def lengths(points):
        return np.array([_polyline_length(points[r].mean(axis=1)[None])[0] for r in chains])

    l0 = np.maximum(lengths(pos), 1e-12)
    out = np.zeros(len(chains))
    for t in times:
        out = np.maximum(out, np.abs(lengths(pos + _displace(tree, w.weights, w.rows, p, t, w.curve))
                                     / l0 - 1.0))
    return out
