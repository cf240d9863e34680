"""Accuracy without a truth (``vegbake check``): each child's base ring against the parent
vegbake chose, the animated skeleton and surface lengths, every trunk edge's length change,
the gaps between welded copies, junction gaps by kind (see :mod:`vegbake.metrics`)."""

from __future__ import annotations

import numpy as np

from .tree import Tree
from .wind.curve import curve_offsets, tree_curve_table
from .wind.params import WindParams
from .wind.weights import (branch_point_weights, chains, data_rows, skeleton_segment,
                           vertex_weights)
from .metrics_oracle import (CHECK_TIMES, _displace, _displace_at, _polyline_length,
                             blend_motion, group_motion, oracle_params)

__all__ = ["own_tear_gaps", "skeleton_stretch", "surface_displacement", "surface_stretch",
           "edge_change", "weld_gaps", "trunk_edges", "junction_gaps_by_kind"]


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


def surface_displacement(tree: Tree, disp, branch, s, at=None):
    """Displacement of each branch's rendered surface at arc lengths ``s`` (no truth needed).

    Trunk vertices are grouped by the skeleton point nearest them along the branch (the
    rings, for generator tubes); the surface between two groups moves as the blend of their
    motions, which is what the GPU draws.  A group's motion is its mean displacement, or,
    at points ``at``, its mean displacement plus its turn there
    (:func:`vegbake.metrics_oracle.group_motion`: cross-sections turn with the tangent).

    Parameters
    ----------
    disp : (n_trunk, 3) float
        Displacement of every trunk vertex.
    branch : (m,) int
    s : (m,) float
    at : (m, 3) float, optional
        Rest points where the surface's motion is wanted (a child's base vertices).

    Returns
    -------
    (m, 3) float64
    """
    grp, cnt, fill = _surface_groups(tree)
    branch = np.asarray(branch, np.int64)
    q_hi, f, _, _ = skeleton_segment(tree.branches.skeleton_s, s, branch)
    if at is None:
        mean = _group_means(disp, grp, cnt, fill)
        return (1 - f)[:, None] * mean[branch, q_hi - 1] + f[:, None] * mean[branch, q_hi]
    b, k = fill.shape
    c, a, m = group_motion(tree.trunk.positions, disp, grp, b * k)
    lo = branch * k + fill[branch, q_hi - 1]
    hi = branch * k + fill[branch, q_hi]
    return blend_motion(c, a, m, lo, hi, f, at)


def surface_stretch(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                    params: WindParams | None = None, displaced=None):
    """Worst relative length change of each branch's centre line, from its own vertices.

    The centre line joins the mean positions of the vertex groups of
    :func:`surface_displacement` (the ring centres of a generator tube), at rest and
    displaced by the oracle with the vertices' own weights: what a viewer sees, no truth
    needed.

    ``displaced``: :func:`vegbake.metrics_oracle.sampled_displacements` of the same strength,
    times and parameters (computed here when None).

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
        moved = _group_means(pos + _displace_at(tree, p, t, displaced), grp, cnt, fill)
        st = np.abs(_polyline_length(moved) / np.maximum(l0, 1e-12) - 1.0)
        better = st > out
        out = np.where(better, st, out)
        when = np.where(better, t, when)
    return out, when


def own_tear_gaps(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                  params: WindParams | None = None, displaced=None):
    """Worst gap of each branch's base ring from the parent vegbake chose (no truth needed).

    The base ring is the branch's vertices within 2 % of its length (at least one radius)
    of its base; the parent's point is its rendered surface at ``attach_s``, at each base
    vertex (:func:`surface_displacement` with ``at``: the parent's rings turn).

    ``displaced``: :func:`vegbake.metrics_oracle.sampled_displacements` of the same strength,
    times and parameters (computed here when None).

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
    base_b = vb[base_v]
    for t in times:
        d = _displace_at(tree, p, t, displaced)
        dp = surface_displacement(tree, d, br.parent[base_b], br.attach_s[base_b],
                                  at=tree.trunk.positions[base_v])
        g = np.linalg.norm(d[base_v] - dp, axis=1) / h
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
                params: WindParams | None = None, displaced=None):
    """Worst relative length change of every trunk edge in the oracle (no truth needed).

    Every vertex moves with its own weights, rows and curve offsets, as the shaders move it;
    an edge whose two ends move differently changes length: a weld torn apart, a ring vertex
    left behind, weights that jump inside one surface.  Edges shorter than 1e-9 of the tree
    height (degenerate) are skipped.

    ``displaced``: :func:`vegbake.metrics_oracle.sampled_displacements` of the same strength,
    times and parameters (computed here when None).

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
        q = pos + _displace_at(tree, p, t, displaced)
        lt = np.linalg.norm(q[edges[:, 1]] - q[edges[:, 0]], axis=1)
        ch = np.abs(lt / l0 - 1.0)
        better = ch > out
        out = np.where(better, ch, out)
        when = np.where(better, t, when)
    return edges, out, when


def weld_gaps(tree: Tree, weld_id: np.ndarray, *, strength: float = 3.0, times=CHECK_TIMES,
              params: WindParams | None = None, displaced=None):
    """Worst separation of vertices that sit on one point at rest (a weld), in the oracle.

    A mesh written with its vertices split (UV seams, a welded junction whose two sides are
    separate vertices) holds together only if every copy of a point moves alike; a torn weld
    opens a gap that no edge length shows.

    ``displaced``: :func:`vegbake.metrics_oracle.sampled_displacements` of the same strength,
    times and parameters (computed here when None).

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
        d = _displace_at(tree, p, t, displaced)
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
