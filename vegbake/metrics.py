"""Accuracy metrics of the hierarchy and the wind: against a generator's truth, and without one.

Against the truth (:class:`GroundTruth`, the generator's own bookkeeping, never vegbake's
choices):

* :func:`hierarchy_scores`: the parent and the level of every *logical* branch (a
  continuation chain is one logical branch; a continuation that vegbake welds into its parent
  is fine);
* :func:`leaf_scores`: the logical branch each leaf is bound to;
* :func:`true_tear_gaps`: in the numpy wind oracle, how far each child's base ring leaves the
  point of its *true* parent it grows from, as a fraction of the tree height;
* :func:`true_stretch`: the animated length of each branch's ring-centre polyline against its
  rest length.

Without a truth (``vegbake check``): :func:`own_tear_gaps` measures each child's base ring
against the parent vegbake chose, :func:`skeleton_stretch` the animated skeleton lengths, and
:func:`edge_change` the length change of every trunk edge (the mesh itself: a torn weld, a
vertex left behind by its neighbours).

All displacements come from :func:`vegbake.wind.animate.branch_displacement` (the oracle the
shaders are tested against).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tree import Tree
from .wind import animate
from .wind.curve import curve_offsets, tree_curve_table
from .wind.params import WindParams
from .wind.weights import (branch_point_weights, chains, data_rows, skeleton_segment,
                           vertex_weights)

__all__ = ["GroundTruth", "logical_branches", "match_branches", "hierarchy_scores",
           "leaf_scores", "true_tear_gaps", "true_stretch", "true_chains",
           "true_chain_stretch", "own_tear_gaps", "skeleton_stretch", "surface_displacement", "surface_stretch",
           "oracle_params", "edge_change", "weld_gaps", "trunk_edges", "junction_gaps_by_kind", "CHECK_TIMES"]

#: Times (seconds) at which the wind metrics sample the oracle.
CHECK_TIMES = (0.0, 1.7, 3.3, 6.1, 9.4, 17.9)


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


def oracle_params(tree: Tree, strength: float = 3.0, params: WindParams | None = None):
    """Wind parameters for the oracle at ``strength``.

    Parameters
    ----------
    tree : Tree
        With wind data: its extension parameters (amplitudes, level lengths) are the base.
    strength : float
    params : WindParams, optional
        Artist parameters to use instead of the tree's (resolved for its height and level
        lengths).
    """
    import dataclasses

    ext = tree.wind.params
    if params is None:
        base = WindParams.from_extension(ext)
    else:
        base = params.resolved(tree.height, level_length=ext.get("levelLength"))
    return dataclasses.replace(base, strength=float(strength))


def _displace(tree: Tree, weights, rows, params: WindParams, t: float, curve=None):
    w = tree.wind
    noise = animate.decode_noise(w.noise) if w.noise.dtype == np.uint16 else w.noise
    return animate.branch_displacement(weights, rows, w.packed, noise, params, t, w.levels,
                                       curve)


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
    the parent's point is the displacement of the true parent's rings interpolated at the
    true attachment (the parent's rendered surface there).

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
    for t in times:
        d = _displace(tree, w.weights, w.rows, p, t, w.curve)
        m = _ring_means(d, verts, ring, n_rings)
        target = (1 - a) * m[first[par] + i] + a * m[first[par] + j]
        g = np.linalg.norm(d[verts[base]] - target[base_kid], axis=1) / h
        worst = np.zeros(len(kids))
        np.maximum.at(worst, base_kid, g)
        gaps[kids] = np.maximum(gaps[kids], worst)
    return gaps


def _polyline_length(points):
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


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


def _chain_tables(tree: Tree):
    br = tree.branches
    root, offset, chain_length = chains(br)
    row_of_branch, _ = data_rows(br, root)
    bend = (tree.wind.params or {}).get("bend") if tree.wind is not None else None
    _, _, level_length, att, brow = vertex_weights(br, root, offset, chain_length, row_of_branch,
                                                   bend)
    return offset, att, brow, level_length


def _surface_groups(tree: Tree):
    """Trunk vertices grouped by the skeleton point nearest them along their branch.

    Returns
    -------
    grp : (n_trunk,) int64
        ``branch * k + point``.
    cnt : (b * k,) int64
    fill : (b, k) int64
        For each point, the nearest non-empty point at or before it (else the first one).
    """
    br = tree.branches
    b, k = br.skeleton_s.shape
    vb = br.vertex_branch
    sk = br.skeleton_s
    hi, _, s_lo, s_hi = skeleton_segment(sk, br.vertex_s, vb)  # in blocks: linear memory
    lo = hi - 1
    near = np.where(np.abs(s_hi - br.vertex_s) < np.abs(br.vertex_s - s_lo), hi, lo)
    grp = vb * k + near
    cnt = np.bincount(grp, minlength=b * k)
    idx = np.where(cnt.reshape(b, k) > 0, np.arange(k)[None, :], -1)
    fill = np.maximum.accumulate(idx, axis=1)
    first = np.argmax(cnt.reshape(b, k) > 0, axis=1)
    fill = np.where(fill >= 0, fill, first[:, None])
    return grp, cnt, fill


def _group_means(values, grp, cnt, fill):
    b, k = fill.shape
    mean = np.stack([np.bincount(grp, weights=values[:, i], minlength=b * k) for i in range(3)],
                    axis=-1) / np.maximum(cnt, 1)[:, None]
    return mean.reshape(b, k, 3)[np.arange(b)[:, None], fill]


def surface_displacement(tree: Tree, disp, branch, s):
    """Displacement of each branch's rendered surface at arc lengths ``s`` (no truth needed).

    Trunk vertices are grouped by the skeleton point nearest them along the branch (the
    rings, for generator tubes); the surface between two groups moves as the blend of their
    mean displacements, which is what the GPU draws.

    Parameters
    ----------
    disp : (n_trunk, 3) float
        Displacement of every trunk vertex.
    branch : (m,) int
    s : (m,) float

    Returns
    -------
    (m, 3) float64
    """
    mean = _group_means(disp, *_surface_groups(tree))
    q_hi, f, _, _ = skeleton_segment(tree.branches.skeleton_s, s, np.asarray(branch, np.int64))
    return (1 - f)[:, None] * mean[branch, q_hi - 1] + f[:, None] * mean[branch, q_hi]


def surface_stretch(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                    params: WindParams | None = None):
    """Worst relative length change of each branch's centre line, from its own vertices.

    The centre line joins the mean positions of the vertex groups of
    :func:`surface_displacement` (the ring centres of a generator tube), at rest and
    displaced by the oracle with the vertices' own weights: what a viewer sees, no truth
    needed.

    Returns
    -------
    stretch : (b,) float64
        ``max_t |L(t) / L0 - 1|``.
    time : (b,) float64
    """
    br = tree.branches
    w = tree.wind
    p = oracle_params(tree, strength, params)
    grp, cnt, fill = _surface_groups(tree)
    pos = tree.trunk.positions
    # points without vertices repeat a filled one: zero-length segments
    l0 = _polyline_length(_group_means(pos, grp, cnt, fill))
    out = np.zeros(br.n_branches)
    when = np.zeros(br.n_branches)
    for t in times:
        moved = _group_means(pos + _displace(tree, w.weights, w.rows, p, t, w.curve), grp, cnt, fill)
        st = np.abs(_polyline_length(moved) / np.maximum(l0, 1e-12) - 1.0)
        better = st > out
        out = np.where(better, st, out)
        when = np.where(better, t, when)
    return out, when


def own_tear_gaps(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                  params: WindParams | None = None):
    """Worst gap of each branch's base ring from the parent vegbake chose (no truth needed).

    The base ring is the branch's vertices within 2 % of its length (at least one radius)
    of its base; the parent's point is its rendered surface at ``attach_s``
    (:func:`surface_displacement`).

    Returns
    -------
    gap : (b,) float64
        Fraction of the tree height; 0 for stems.
    where : (b, 3) float64
        Rest position of the worst base vertex of each branch.
    time : (b,) float64
        Time of the worst gap.
    """
    br = tree.branches
    w = tree.wind
    p = oracle_params(tree, strength, params)
    h = max(tree.height, 1e-12)
    kids = np.nonzero(br.parent >= 0)[0]
    gap = np.zeros(br.n_branches)
    where = br.base.copy()
    when = np.zeros(br.n_branches)
    if not len(kids):
        return gap, where, when
    vb = br.vertex_branch
    smin = np.full(br.n_branches, np.inf)
    np.minimum.at(smin, vb, br.vertex_s)
    band = np.maximum(0.02 * br.length, br.radius)
    base_v = np.nonzero(br.vertex_s <= smin[vb] + band[vb])[0]
    base_v = base_v[br.parent[vb[base_v]] >= 0]
    slot = np.full(br.n_branches, -1, np.int64)
    slot[kids] = np.arange(len(kids))
    for t in times:
        d = _displace(tree, w.weights, w.rows, p, t, w.curve)
        dp = surface_displacement(tree, d, br.parent[kids], br.attach_s[kids])
        g = np.linalg.norm(d[base_v] - dp[slot[vb[base_v]]], axis=1) / h
        worst = np.zeros(br.n_branches)
        arg = np.full(br.n_branches, -1, np.int64)
        order = np.lexsort((g, vb[base_v]))
        last = np.r_[np.nonzero(np.diff(vb[base_v][order]))[0], len(order) - 1]
        bsel = vb[base_v][order][last]
        worst[bsel] = g[order][last]
        arg[bsel] = base_v[order][last]
        better = worst > gap
        gap = np.where(better, worst, gap)
        when = np.where(better, t, when)
        upd = better & (arg >= 0)
        where[upd] = tree.trunk.positions[arg[upd]]
    return gap, where, when


def skeleton_stretch(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                     params: WindParams | None = None):
    """Worst relative length change of each branch's skeleton in the oracle (no truth needed).

    Each skeleton point is displaced with the weights a trunk vertex there has.

    Returns
    -------
    stretch : (b,) float64
        ``max_t |L(t) / L0 - 1|``.
    time : (b,) float64
        Time of the worst stretch.
    """
    br = tree.branches
    p = oracle_params(tree, strength, params)
    offset, att, brow, level_length = _chain_tables(tree)
    b, k = br.skeleton_s.shape
    branch = np.repeat(np.arange(b), k)
    s = br.skeleton_s.reshape(-1)
    pw, pr = branch_point_weights(br, branch, s, offset, att, brow, level_length)
    pc = None if tree.wind.curve is None else curve_offsets(tree_curve_table(tree), branch, s)
    pts = br.skeleton.reshape(-1, 3)
    l0 = _polyline_length(br.skeleton)
    out = np.zeros(b)
    when = np.zeros(b)
    for t in times:
        d = _displace(tree, pw, pr, p, t, pc)
        lt = _polyline_length((pts + d).reshape(b, k, 3))
        st = np.abs(lt / np.maximum(l0, 1e-12) - 1.0)
        better = st > out
        out = np.where(better, st, out)
        when = np.where(better, t, when)
    return out, when


def trunk_edges(faces: np.ndarray) -> np.ndarray:
    """Unique edges of a triangle mesh.

    Parameters
    ----------
    faces : (m, 3) int

    Returns
    -------
    (e, 2) int64
        ``(lo, hi)`` vertex pairs, sorted.
    """
    f = np.asarray(faces, np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi
    n = int(hi.max()) + 1 if len(hi) else 1
    key = np.unique(lo[keep] * n + hi[keep])
    return np.stack([key // n, key % n], axis=1)


def edge_change(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                params: WindParams | None = None):
    """Worst relative length change of every trunk edge in the oracle (no truth needed).

    Every vertex moves with its own weights, rows and curve offsets, as the shaders move it;
    an edge whose two ends move differently changes length: a weld torn apart, a ring vertex
    left behind, weights that jump inside one surface.  Edges shorter than 1e-9 of the tree
    height (degenerate) are skipped.

    Returns
    -------
    edges : (e, 2) int64
    change : (e,) float64
        ``max_t |L(t) / L0 - 1|`` per edge.
    time : (e,) float64
        Time of each edge's worst change.
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    pos = tree.trunk.positions
    edges = trunk_edges(tree.trunk.faces)
    l0 = np.linalg.norm(pos[edges[:, 1]] - pos[edges[:, 0]], axis=1)
    edges = edges[l0 > 1e-9 * max(tree.height, 1e-12)]
    l0 = l0[l0 > 1e-9 * max(tree.height, 1e-12)]
    out = np.zeros(len(edges))
    when = np.zeros(len(edges))
    for t in times:
        q = pos + _displace(tree, w.weights, w.rows, p, t, w.curve)
        lt = np.linalg.norm(q[edges[:, 1]] - q[edges[:, 0]], axis=1)
        ch = np.abs(lt / l0 - 1.0)
        better = ch > out
        out = np.where(better, ch, out)
        when = np.where(better, t, when)
    return edges, out, when


def weld_gaps(tree: Tree, weld_id: np.ndarray, *, strength: float = 3.0, times=CHECK_TIMES,
              params: WindParams | None = None):
    """Worst separation of vertices that sit on one point at rest (a weld), in the oracle.

    A mesh written with its vertices split (UV seams, a welded junction whose two sides are
    separate vertices) holds together only if every copy of a point moves alike; a torn weld
    opens a gap that no edge length shows.

    Parameters
    ----------
    weld_id : (n,) int
        Weld id of every trunk vertex (:func:`vegbake.hierarchy.segment.weld`).

    Returns
    -------
    gap : (g,) float64
        Per weld group of two or more vertices: the largest distance of a member from the
        group's first vertex, as a fraction of the tree height.
    vertex : (g,) int64
        The group's first vertex.
    time : (g,) float64
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    h = max(tree.height, 1e-12)
    n_w = int(weld_id.max()) + 1 if len(weld_id) else 0
    cnt = np.bincount(weld_id, minlength=n_w)
    member = np.nonzero(cnt[weld_id] > 1)[0]
    first = np.full(n_w, -1, np.int64)
    first[weld_id[member][::-1]] = member[::-1]
    groups = np.unique(weld_id[member])
    slot = np.full(n_w, -1, np.int64)
    slot[groups] = np.arange(len(groups))
    gap = np.zeros(len(groups))
    when = np.zeros(len(groups))
    for t in times:
        d = _displace(tree, w.weights, w.rows, p, t, w.curve)
        sep = np.linalg.norm(d[member] - d[first[weld_id[member]]], axis=1) / h
        worst = np.zeros(len(groups))
        np.maximum.at(worst, slot[weld_id[member]], sep)
        better = worst > gap
        gap = np.where(better, worst, gap)
        when = np.where(better, t, when)
    return gap, first[groups], when


def junction_gaps_by_kind(gaps: np.ndarray, kinds: np.ndarray) -> dict:
    """The worst of per-junction gaps for each junction kind.

    Parameters
    ----------
    gaps : (t,) float
        Per branch (:func:`true_tear_gaps`, :func:`own_tear_gaps`).
    kinds : (t,) str
        Kind of each branch's junction with its parent (``root`` for stems).

    Returns
    -------
    dict
        ``{kind: {"count": n, "worst": gap, "branch": b}}`` for every kind present but ``root``.
    """
    out = {}
    for k in sorted(set(str(x) for x in kinds) - {"root"}):
        sel = np.nonzero(np.asarray(kinds) == k)[0]
        j = sel[int(np.argmax(gaps[sel]))]
        out[k] = {"count": int(len(sel)), "worst": float(gaps[j]), "branch": int(j)}
    return out
