"""Per-branch skeletons: a polyline along each component, its ends and end radii.

Method (vectorised over all branches at once):

1. Geodesic double sweep (Dijkstra on the welded edge graph): the vertex farthest
   from an arbitrary start is on one end ring, the vertex farthest from that one is
   on the other.  Their geodesic distance ``L_geo`` is the branch's surface length.
2. Bin vertices by that geodesic distance into ``K`` bins (``K ~ L / 2r`` with the
   mean radius ``r = area / (2 pi L)``), take bin centroids as a first polyline,
   project every vertex on it (arc-length parameter), and re-bin by the projected
   parameter: whole rings now share a bin, so the centroids sit on the axis.
3. The final polyline runs from the extrapolated end at the smallest parameter to the
   one at the largest; curvature is followed, so the weights run along the branch and
   not along the straight line from its base.

A component that is a tube of rings (``ring_polylines``: generator output) takes its ring
centres instead; when every component is one (ez-tree, vegbake's own presets), steps 2 and 3
are skipped, since their polylines would all be replaced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csgraph

__all__ = ["Skeletons", "skeletonize", "project_on_polylines", "MAX_BINS"]

#: Upper bound of skeleton bins per branch.
MAX_BINS = 16


@dataclass(frozen=True, eq=False)
class Skeletons:
    """Skeletons of ``c`` components.

    Attributes
    ----------
    points : (c, k, 3) float64
        Polyline from end 0 to end 1, padded by repeating the last point.
    count : (c,) int64
        Valid points per polyline (>= 2).
    cum : (c, k) float64
        Arc length at each point.
    length : (c,) float64
    s : (w,) float64
        Arc-length parameter of each welded vertex from end 0.
    dist : (w,) float64
        Distance of each welded vertex from the polyline.
    radius0, radius1 : (c,) float64
        Cross-section radius at end 0 and end 1 (``point_radius`` at the end points).
    point_radius : (c, k) float64
        Cross-section radius at each polyline point: the median distance from the polyline
        of the vertices nearest that point along the branch (robust to taper, bends and
        partial rings), filled from the neighbours where no vertex is nearest.
    area : (c,) float64
        Surface area per component.
    """

    points: np.ndarray
    count: np.ndarray
    cum: np.ndarray
    length: np.ndarray
    s: np.ndarray
    dist: np.ndarray
    radius0: np.ndarray
    radius1: np.ndarray
    area: np.ndarray
    point_radius: np.ndarray


def _group_argmax(values, groups, n_groups):
    order = np.lexsort((values, groups))
    last = np.r_[np.nonzero(np.diff(groups[order]))[0], len(order) - 1]
    out = np.zeros(n_groups, np.int64)
    out[groups[order][last]] = order[last]
    return out


def _centroid_polylines(points, comp, bins, kc, n_comp, kmax):
    """Centroids of non-empty bins, compacted per component and padded."""
    key = comp * kmax + bins
    cnt = np.bincount(key, minlength=n_comp * kmax).reshape(n_comp, kmax)
    sums = np.stack([np.bincount(key, weights=points[:, i], minlength=n_comp * kmax)
                     for i in range(3)], axis=-1).reshape(n_comp, kmax, 3)
    nonempty = cnt > 0
    cent = sums / np.maximum(cnt, 1)[..., None]
    # compact: stable sort so that non-empty bins come first, in order
    order = np.argsort(~nonempty, axis=1, kind="stable")
    cent = np.take_along_axis(cent, order[..., None], axis=1)
    count = nonempty.sum(axis=1)
    idx = np.minimum(np.arange(kmax)[None, :], np.maximum(count, 1)[:, None] - 1)
    cent = np.take_along_axis(cent, idx[..., None], axis=1)
    return cent, count


def _pad(arr, count, k):
    """Pad (c, k0, ...) polyline data to width ``k`` by repeating each row's last valid entry."""
    idx = np.minimum(np.arange(k)[None, :], (np.asarray(count) - 1)[:, None])
    idx = np.minimum(idx, arr.shape[1] - 1)
    if arr.ndim == 3:
        return np.take_along_axis(arr, idx[..., None], axis=1)
    return np.take_along_axis(arr, idx, axis=1)


def _group_median(values, group, n_groups):
    """Median of ``values`` per group (NaN for empty groups)."""
    order = np.lexsort((values, group))
    cnt = np.bincount(group, minlength=n_groups)
    start = np.cumsum(cnt) - cnt
    has = cnt > 0
    out = np.full(n_groups, np.nan)
    v = values[order]
    out[has] = 0.5 * (v[start[has] + (cnt[has] - 1) // 2] + v[start[has] + cnt[has] // 2])
    return out


def ring_polylines(positions_w, comp_w, graph, faces_w, n_comp):
    """Skeletons of tube components from their rings of vertices.

    A generator's branch is a tube of rings: seen from an open end (a loop of boundary
    edges), the hop distance along mesh edges numbers the rings exactly.  A component is
    used as a tube when it has one or two boundary loops, no ring is empty, and a second loop
    lies entirely on the last ring (a ring of fewer vertices than the others was collapsed by
    the weld: ez-tree's thinnest twigs).  Its polyline is the ring centres and its radius per point the median distance of a ring's vertices from
    its centre (exact for generator tubes, however coarse or bent).

    Returns
    -------
    None, or (tube, points, count, radius, level)
        ``tube`` (c,) bool; for tube components ``points`` (c, k, 3), ``count`` (c,) and
        ``radius`` (c, k), padded (other rows are placeholders), and ``level`` (w,) the ring
        of each vertex.
    """
    w = len(positions_w)
    f = np.sort(faces_w, axis=1)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2])]
    if not len(f):
        return None
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [0, 2]]])
    key, cnt = np.unique(e[:, 0] * w + e[:, 1], return_counts=True)
    bnd = key[cnt == 1]
    ba, bb = bnd // w, bnd % w
    if not len(ba):
        return None
    from scipy import sparse
    bg = sparse.coo_matrix((np.ones(len(ba)), (ba, bb)), shape=(w, w))
    _, loop = csgraph.connected_components(bg, directed=False)
    on_loop = np.zeros(w, bool)
    on_loop[ba] = True
    on_loop[bb] = True
    lv = np.nonzero(on_loop)[0]
    loop_ids, first_v = np.unique(loop[lv], return_index=True)
    loop_comp = comp_w[lv[first_v]]
    n_loops = np.bincount(loop_comp, minlength=n_comp)
    cand = (n_loops == 1) | (n_loops == 2)
    # source loop per component: the loop holding its lowest-numbered boundary vertex
    src_loop = np.full(n_comp, -1, np.int64)
    src_loop[loop_comp[::-1]] = loop_ids[::-1]
    src = lv[cand[comp_w[lv]] & (loop[lv] == src_loop[comp_w[lv]])]
    if not len(src):
        return None
    hop = csgraph.dijkstra(graph, directed=False, unweighted=True, indices=src, min_only=True)
    ok_v = np.isfinite(hop) & cand[comp_w]
    level = np.where(ok_v, hop, 0).astype(np.int64)
    nring = np.zeros(n_comp, np.int64)
    np.maximum.at(nring, comp_w[ok_v], level[ok_v] + 1)
    tube = cand & (nring >= 2)
    # the other loop (if any) lies on the last ring
    other = on_loop & (loop != src_loop[comp_w]) & tube[comp_w]
    bad = np.zeros(n_comp, bool)
    bad[comp_w[other & (level != nring[comp_w] - 1)]] = True
    tube &= ~bad
    tube &= _rings_are_loops(level, comp_w, f, tube, n_comp)
    k = int(nring[tube].max()) if tube.any() else 0
    if k < 2:
        return None
    vt = np.nonzero(tube[comp_w])[0]
    grp = comp_w[vt] * k + level[vt]
    n_per = np.bincount(grp, minlength=n_comp * k).reshape(n_comp, k)
    valid = np.arange(k)[None, :] < nring[:, None]
    # a ring of one or two welded vertices is a cross-section (partly) collapsed below the
    # weld tolerance (ez-tree's thinnest twigs, whose centre lines zigzag): its welded
    # vertices are its centre to within that tolerance
    tube &= ~((n_per < 1) & valid).any(axis=1)
    if not tube.any():
        return None
    vt = np.nonzero(tube[comp_w])[0]
    grp = comp_w[vt] * k + level[vt]
    n_per = np.maximum(np.bincount(grp, minlength=n_comp * k), 1)
    cent = np.stack([np.bincount(grp, weights=positions_w[vt, i], minlength=n_comp * k)
                     for i in range(3)], axis=-1) / n_per[:, None]
    rad = _group_median(np.linalg.norm(positions_w[vt] - cent[grp], axis=1), grp, n_comp * k)
    count = np.where(tube, nring, 2)
    points = _pad(cent.reshape(n_comp, k, 3), count, k)
    radius = _pad(np.nan_to_num(rad.reshape(n_comp, k)), count, k)
    return tube, points, count, radius, level


#: Vertices of a ring's piece that make a loop of its own (:func:`_rings_are_loops`).
_LOOP_MIN = 3


def _rings_are_loops(level, comp_w, faces, tube, n_comp):
    """Components whose every hop ring is one connected loop of its own edges.

    A generator tube's ring is joined by its ring edges; on a branching surface (a welded
    trunk with a hole somewhere, whose one boundary loop made it look like a tube) the hop
    levels past a junction fall apart into one loop per arm.

    Parameters
    ----------
    level : (w,) int
        Hop ring of each vertex.
    comp_w : (w,) int
    faces : (m, 3) int
        Non-degenerate faces, welded ids.
    tube : (c,) bool
        Candidates.

    Returns
    -------
    (c,) bool
        False for the candidates with a ring in two or more pieces of at least
        :data:`_LOOP_MIN` vertices.
    """
    from scipy import sparse

    w = len(level)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]])
    e = e[(level[e[:, 0]] == level[e[:, 1]]) & tube[comp_w[e[:, 0]]]]
    g = sparse.coo_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(w, w))
    _, part = csgraph.connected_components(g, directed=False)
    vt = np.nonzero(tube[comp_w])[0]
    ring = comp_w[vt].astype(np.int64) * (int(level.max()) + 1) + level[vt]
    pairs, size = np.unique(np.stack([ring, part[vt]], axis=1), axis=0, return_counts=True)
    # pieces of at least 3 vertices: a ring partly collapsed by the weld (ez-tree's thinnest
    # twigs) may leave single vertices that no face joins
    big = pairs[size >= _LOOP_MIN, 0]
    ring_ids, n_parts = np.unique(big, return_counts=True)
    ok = np.ones(n_comp, bool)
    ok[ring_ids[n_parts >= 2] // (int(level.max()) + 1)] = False
    return ok


def _point_radii(s, dist, comp, cum, count):
    """Median distance from the polyline of the vertices nearest each polyline point."""
    n_comp, k = cum.shape
    span = float(cum.max()) + 1.0 if cum.size else 1.0
    flat = (cum + np.arange(n_comp)[:, None] * span).ravel()
    key = s + comp * span
    hi = np.clip(np.searchsorted(flat, key), 1, flat.size - 1)
    lo = hi - 1
    pick = np.where(np.abs(flat[hi] - key) < np.abs(key - flat[lo]), hi, lo)
    # stay inside the component's valid points
    row = np.clip(pick - comp * k, 0, count[comp] - 1)
    group = comp * k + row
    order = np.lexsort((dist, group))
    g = group[order]
    cnt = np.bincount(g, minlength=n_comp * k)
    start = np.cumsum(cnt) - cnt
    has = cnt > 0
    med = np.full(n_comp * k, np.nan)
    mid_lo = start[has] + (cnt[has] - 1) // 2
    mid_hi = start[has] + cnt[has] // 2
    med[has] = 0.5 * (dist[order][mid_lo] + dist[order][mid_hi])
    med = med.reshape(n_comp, k)
    # fill points without vertices from the nearest filled one before (then after) them
    idx = np.where(np.isfinite(med), np.arange(k)[None, :], -1)
    fwd = np.maximum.accumulate(idx, axis=1)
    idx_b = np.where(np.isfinite(med), np.arange(k)[None, :], k)
    bwd = np.minimum.accumulate(idx_b[:, ::-1], axis=1)[:, ::-1]
    src = np.where(fwd >= 0, fwd, np.minimum(bwd, k - 1))
    out = np.take_along_axis(med, src, axis=1)
    out = np.where(np.isfinite(out), out, 0.0)
    # padding repeats the last valid point
    pad = np.minimum(np.arange(k)[None, :], (count - 1)[:, None])
    return np.take_along_axis(out, pad, axis=1)


def project_on_polylines(points, comp, poly, count, *, extend=True, chunk=8192):
    """Project points on their component's polyline.

    Parameters
    ----------
    points : (n, 3) float
    comp : (n,) int
        Polyline of each point.
    poly : (c, k, 3) float
        Padded polylines.
    count : (c,) int
        Valid points per polyline.
    extend : bool
        Extrapolate past the first and last segment (parameter may be < 0 or > length).

    Returns
    -------
    s : (n,) float64
        Arc-length parameter.
    dist : (n,) float64
        Distance to the polyline (to its extension when ``extend``).
    cum : (c, k) float64
        Arc length at each polyline point.
    """
    seg = poly[:, 1:] - poly[:, :-1]
    seglen = np.linalg.norm(seg, axis=-1)
    cum = np.concatenate([np.zeros((len(poly), 1)), np.cumsum(seglen, axis=1)], axis=1)
    nseg = np.maximum(count - 1, 1)
    k1 = poly.shape[1] - 1
    valid = np.arange(k1)[None, :] < nseg[:, None]
    s_out = np.empty(len(points))
    d_out = np.empty(len(points))
    for lo in range(0, len(points), chunk):
        hi = min(lo + chunk, len(points))
        c = comp[lo:hi]
        p = points[lo:hi, None, :]
        a = poly[c, :-1]
        dvec = seg[c]
        l2 = np.maximum(seglen[c] ** 2, 1e-30)
        t = np.einsum("nkj,nkj->nk", p - a, dvec) / l2
        tmin = np.zeros_like(t)
        tmax = np.ones_like(t)
        if extend:
            tmin[:, 0] = -np.inf
            last = nseg[c] - 1
            tmax[np.arange(len(c)), last] = np.inf
        t = np.clip(t, tmin, tmax)
        foot = a + t[..., None] * dvec
        d2 = np.einsum("nkj,nkj->nk", p - foot, p - foot)
        d2 = np.where(valid[c], d2, np.inf)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(c))
        s_out[lo:hi] = cum[c, best] + t[rows, best] * seglen[c, best]
        d_out[lo:hi] = np.sqrt(d2[rows, best])
    return s_out, d_out, cum


def skeletonize(positions_w, comp_w, graph, faces_w, n_comp, ring=False) -> Skeletons:
    """Skeletons of all components at once.

    Parameters
    ----------
    positions_w : (w, 3) float
        Welded vertex positions.
    comp_w : (w,) int
        Component of each welded vertex.
    graph : (w, w) sparse
        Welded edge graph weighted by length (:func:`segment.edge_graph`).
    faces_w : (m, 3) int
        Faces in welded ids.
    n_comp : int
    ring : optional
        :func:`ring_polylines` of these arguments if the caller has it (False: computed here).

    Returns
    -------
    Skeletons
    """
    w = len(positions_w)
    # 1. geodesic double sweep
    first = np.full(n_comp, -1, np.int64)
    first[comp_w[::-1]] = np.arange(w)[::-1]
    d0 = csgraph.dijkstra(graph, directed=False, indices=first, min_only=True)
    d0[~np.isfinite(d0)] = 0
    a = _group_argmax(d0, comp_w, n_comp)
    da = csgraph.dijkstra(graph, directed=False, indices=a, min_only=True)
    da[~np.isfinite(da)] = 0
    lgeo = np.zeros(n_comp)
    np.maximum.at(lgeo, comp_w, da)
    lgeo = np.maximum(lgeo, 1e-9)
    # mean radius from surface area
    fc = comp_w[faces_w[:, 0]]
    tri = positions_w[faces_w]
    fa = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    area = np.bincount(fc, weights=fa, minlength=n_comp)
    r_mean = np.maximum(area / (2 * np.pi * lgeo), 1e-9)
    # bins at least two mean radii and two mean edge lengths wide, so that each bin
    # holds whole rings even on coarse twigs (a partial ring pulls a centroid off-axis)
    gc = graph.tocoo()
    ecomp = comp_w[gc.row]
    ecount = np.maximum(np.bincount(ecomp, minlength=n_comp), 1)
    edge_mean = np.bincount(ecomp, weights=gc.data, minlength=n_comp) / ecount
    width = np.maximum(2 * r_mean, 2 * edge_mean)
    kc = np.clip(np.round(lgeo / width), 2, MAX_BINS).astype(np.int64)
    kmax = int(kc.max()) if n_comp else 2
    # tubes made of rings (generator output): the ring centres are the skeleton; the other
    # components take the binned polylines of steps 2 and 3
    if ring is False:
        ring = ring_polylines(positions_w, comp_w, graph, faces_w, n_comp)
    rows = np.arange(n_comp)
    if ring is not None and ring[0].all():
        # every component is a tube (generator output): the binned polylines of steps 2-3 would
        # all be replaced below, so only their shapes are kept (width kmax + 2, as step 3 gives)
        full = np.zeros((n_comp, kmax + 2, 3))
        point_radius = np.zeros((n_comp, kmax + 2))
        fcount = np.full(n_comp, 2, np.int64)
        s = dist = np.zeros(w)
    else:
        full, fcount, s, dist, cum, length, point_radius = _binned_polylines(
            positions_w, comp_w, da, lgeo, kc, n_comp, kmax)
    if ring is not None:
        tube, rpoints, rcount, rradius, level = ring
        k = max(full.shape[1], rpoints.shape[1])
        full = _pad(full, fcount, k)
        point_radius = _pad(point_radius, fcount, k)
        rpoints = _pad(rpoints, rcount, k)
        rradius = _pad(rradius, rcount, k)
        full = np.where(tube[:, None, None], rpoints, full)
        point_radius = np.where(tube[:, None], rradius, point_radius)
        fcount = np.where(tube, rcount, fcount)
        seglen = np.linalg.norm(np.diff(full, axis=1), axis=-1)
        cum = np.concatenate([np.zeros((n_comp, 1)), np.cumsum(seglen, axis=1)], axis=1)
        length = cum[rows, fcount - 1]
        # a tube's vertex sits on its ring: arc length of the ring centre, distance from it
        # (the other components keep their projection on the binned polyline)
        tv = tube[comp_w]
        s = np.where(tv, cum[comp_w, np.minimum(level, k - 1)], s)
        dist = np.where(tv, np.linalg.norm(positions_w - full[comp_w, np.minimum(level, k - 1)],
                                           axis=1), dist)
    r0 = point_radius[rows, 0]
    r1 = point_radius[rows, fcount - 1]
    return Skeletons(points=full, count=fcount, cum=cum, length=length, s=s, dist=dist,
                     radius0=r0, radius1=r1, area=area, point_radius=point_radius)


def _binned_polylines(positions_w, comp_w, da, lgeo, kc, n_comp, kmax):
    """Steps 2 and 3 of :func:`skeletonize`: polylines of geodesic bins, refined and extended.

    Returns
    -------
    full : (c, kmax + 2, 3) float64
    fcount : (c,) int64
    s, dist : (w,) float64
    cum : (c, kmax + 2) float64
    length : (c,) float64
    point_radius : (c, kmax + 2) float64
    """
    # 2. first polyline from geodesic bins
    bins = np.minimum((da / lgeo[comp_w] * kc[comp_w]).astype(np.int64), kc[comp_w] - 1)
    poly, count = _centroid_polylines(positions_w, comp_w, bins, kc, n_comp, kmax)
    # refine twice by re-binning on the projected parameter
    for _ in range(2):
        s, _, cum = project_on_polylines(positions_w, comp_w, poly, count)
        smin = np.full(n_comp, np.inf)
        smax = np.full(n_comp, -np.inf)
        np.minimum.at(smin, comp_w, s)
        np.maximum.at(smax, comp_w, s)
        span = np.maximum(smax - smin, 1e-12)
        u = (s - smin[comp_w]) / span[comp_w]
        bins = np.minimum((u * kc[comp_w]).astype(np.int64), kc[comp_w] - 1)
        poly, count = _centroid_polylines(positions_w, comp_w, bins, kc, n_comp, kmax)
    # 3. extend to the extreme projections
    s, _, cum = project_on_polylines(positions_w, comp_w, poly, count)
    smin = np.full(n_comp, np.inf)
    smax = np.full(n_comp, -np.inf)
    np.minimum.at(smin, comp_w, s)
    np.maximum.at(smax, comp_w, s)
    rows = np.arange(n_comp)
    last = np.maximum(count - 1, 1)
    d_first = poly[:, 1] - poly[:, 0]
    l_first = np.maximum(np.linalg.norm(d_first, axis=1), 1e-12)
    end0 = poly[:, 0] + d_first / l_first[:, None] * smin[:, None]
    d_last = poly[rows, last] - poly[rows, last - 1]
    l_last = np.maximum(np.linalg.norm(d_last, axis=1), 1e-12)
    end1 = poly[rows, last] + d_last / l_last[:, None] * (smax - cum[rows, last])[:, None]
    full = np.concatenate([end0[:, None], poly, poly[:, -1:]], axis=1)
    full[rows, last + 2] = end1
    # pad after end1
    k = full.shape[1]
    idx = np.minimum(np.arange(k)[None, :], (last + 2)[:, None])
    full = np.take_along_axis(full, idx[..., None], axis=1)
    fcount = count + 2
    s, dist, cum = project_on_polylines(positions_w, comp_w, full, fcount, extend=False)
    length = cum[rows, fcount - 1]
    point_radius = _point_radii(s, dist, comp_w, cum, fcount)
    return full, fcount, s, dist, cum, length, point_radius
