"""Skeletons of welded pieces (``hierarchy/welded.py``): ring tracking along the surface.

A welded piece has no generator rings; its level sets (``f = k h`` of the geodesic distance
from the tree's base) are its rings.  :func:`loop_skeletons` makes the polyline from their
centres, :func:`orient_cut_pieces` and :func:`start_past_cut` start it where the piece
leaves its parent, and :func:`parent_arc_lengths` places the vertices near a cut on the
parent's skeleton for the wind stage's blend (``wind/weld_blend.py``).
"""

from __future__ import annotations

import numpy as np

from .welded import WeldSplit

__all__ = ["piece_skeletons", "loop_skeletons", "orient_cut_pieces", "start_past_cut", "parent_arc_lengths",
           "MAX_POINTS"]

#: Levels either side over which a welded piece's centres are averaged.
_SMOOTH = 3

#: Points of a welded piece's skeleton (its level-set centres, subsampled).
MAX_POINTS = 16

#: Samples along a cut piece's direction back from its base to its parent's axis.
_BACK_STEPS = 24
#: Projection window around a vertex's level, in its piece's largest radii.
_WINDOW_RADII = 3.0

def orient_cut_pieces(sk, split: WeldSplit):
    """Orient every cut piece's skeleton from its cut (end 0, its base) to its tip.

    The piece then hangs from the piece it was cut from by end 0 (``forced`` parents in
    :func:`vegbake.hierarchy.parents.order_and_link`); its arc length, and so its own wind
    weight, starts at 0 on the cut, where it leaves the parent's surface, and the weights it
    inherits are the parent's at the cut's projection on the parent's skeleton.

    Parameters
    ----------
    sk : Skeletons
        Of the pieces (:func:`vegbake.hierarchy.skeleton.skeletonize`).
    split : WeldSplit

    Returns
    -------
    Skeletons
    """
    import dataclasses

    n, k = sk.cum.shape
    rows = np.arange(n)
    last = sk.count - 1
    kid = (split.cut_parent >= 0) & np.isfinite(split.cut_centre).all(axis=1)
    end0, end1 = sk.points[:, 0], sk.points[rows, last]
    flip = kid & (np.linalg.norm(end1 - split.cut_centre, axis=1)
                  < np.linalg.norm(end0 - split.cut_centre, axis=1))
    idx = np.where(flip[:, None], last[:, None] - np.arange(k)[None, :], np.arange(k)[None, :])
    idx = np.clip(idx, 0, last[:, None])
    pts = np.take_along_axis(sk.points, idx[..., None], axis=1)
    prad = np.take_along_axis(sk.point_radius, idx, axis=1)
    seglen = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    s = np.where(flip[split.comp_w], sk.length[split.comp_w] - sk.s, sk.s)
    return dataclasses.replace(sk, points=pts, cum=cum, s=s,
                               radius0=np.where(flip, sk.radius1, sk.radius0),
                               radius1=np.where(flip, sk.radius0, sk.radius1),
                               point_radius=prad)


def loop_skeletons(sk, split: WeldSplit, positions_w):
    """Skeletons of the welded pieces from their level sets (ring tracking).

    The centre of a piece at level ``k`` is the mean of the level set's crossing points on
    the piece's own edges (both ends in the piece), its radius their mean distance from it:
    the level sets are the rings of a welded tube, whatever its triangles (a coarse twig
    whose only vertices are its tip and where it meets its parent still has a level set
    every ``h``).  The centres in order of level, subsampled to at most
    :data:`MAX_POINTS`, are the piece's polyline from its base; a vertex's arc length is
    that of its own level (between two levels, interpolated by its distance), so a ring of
    vertices on one level moves as one, as a generator tube's rings do.

    Parameters
    ----------
    sk : Skeletons
        Of all pieces (:func:`vegbake.hierarchy.skeleton.skeletonize`); the rows of welded
        pieces are replaced.

    Returns
    -------
    Skeletons
    """
    import dataclasses

    lv = split.levels
    comp = split.comp_w
    a, b = lv["node_ends"][:, 0], lv["node_ends"][:, 1]
    same = (comp[a] == comp[b]) & split.welded[comp[a]]
    pc, lvl, x = comp[a][same], lv["node_level"][same], lv["node_x"][same]
    if not len(pc):
        return sk
    nl = int(lvl.max()) + 2
    key = pc * nl + lvl
    uniq, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    cen = np.stack([np.bincount(inv, weights=x[:, i]) for i in range(3)], axis=-1) / cnt[:, None]
    rad = np.bincount(inv, weights=np.linalg.norm(x - cen[inv], axis=1)) / cnt
    piece = uniq // nl
    n, k0 = sk.cum.shape
    m = np.bincount(piece, minlength=n)
    start = np.cumsum(m) - m
    # smooth the centres along each piece (a moving mean of _SMOOTH levels either side): a
    # level set with a child's hole in it is pulled off the axis, and a kinked polyline
    # would make the projections of points off the axis jump
    cs = np.concatenate([np.zeros((1, 3)), np.cumsum(cen, axis=0)])
    e = np.arange(len(uniq))
    lo_i = np.maximum(e - _SMOOTH, start[piece])
    hi_i = np.minimum(e + _SMOOTH, start[piece] + m[piece] - 1)
    cen = (cs[hi_i + 1] - cs[lo_i]) / (hi_i - lo_i + 1)[:, None]
    kk = max(k0, MAX_POINTS)
    has = m >= 2
    kp = np.where(has, np.minimum(m, MAX_POINTS), 0)
    j = np.arange(kk)[None, :]
    jj = np.minimum(j, np.maximum(kp - 1, 0)[:, None])
    sub = np.round(jj * (np.maximum(m - 1, 0) / np.maximum(kp - 1, 1))[:, None]).astype(np.int64)
    gidx = np.clip(start[:, None] + sub, 0, len(uniq) - 1)               # (n, kk) entries
    pts = cen[gidx]
    prad = rad[gidx]
    # the first level sets past a cut are the crotch's partial loops: the base radius is the
    # median of the first four
    prad[:, 0] = np.median(prad[:, :4], axis=1)
    seglen = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    # vertices: fractional entry index of their level, then along the subsampled polyline
    f, h = lv["f"], lv["h"]
    vw = np.nonzero(has[comp] & split.welded[comp])[0]
    pv = comp[vw]
    q = f[vw] / h
    kv = np.floor(q).astype(np.int64)
    pos_ = np.searchsorted(uniq, pv * nl + kv, side="right") - 1         # last level <= kv
    lo_e, hi_e = start[pv], start[pv] + m[pv] - 1
    pos_ = np.clip(pos_, lo_e, hi_e)
    lev = uniq[pos_] % nl
    u = (pos_ - lo_e) + np.clip(q - lev, 0.0, 1.0) * (pos_ < hi_e)       # entries from base
    u = np.clip(u, 0, m[pv] - 1)
    # subsample segment holding u
    step = np.maximum(m[pv] - 1, 0) / np.maximum(kp[pv] - 1, 1)
    js = np.clip(np.floor(u / np.maximum(step, 1e-30)).astype(np.int64), 0,
                 np.maximum(kp[pv] - 2, 0))
    e0 = sub[pv, js]
    e1 = sub[pv, np.minimum(js + 1, kk - 1)]
    t = np.where(e1 > e0, np.clip((u - e0) / np.maximum(e1 - e0, 1e-30), 0.0, 1.0), 0.0)
    s_lev = cum[pv, js] + t * (cum[pv, np.minimum(js + 1, kk - 1)] - cum[pv, js])
    # the arc length is the vertex's projection on the polyline (a cross-section of the tube
    # shares one, so its vertices move as one: geodesic levels run slanted near junctions),
    # among the segments within a few radii of its level (a branch curving back near
    # itself is not projected on)
    s_v, foot = _project_near(positions_w[vw], pv, pts, cum, count_w=kp, s_ref=s_lev,
                              window=_WINDOW_RADII * prad[pv].max(axis=1) + 2.0 * h)
    # merge with the other components' skeletons (padded to the common width)
    from .skeleton import _pad

    old_pts = _pad(sk.points, sk.count, kk)
    old_rad = _pad(sk.point_radius, sk.count, kk)
    old_cum = _pad(sk.cum, sk.count, kk)
    count = np.where(has, kp, sk.count)
    pts = np.where(has[:, None, None], pts, old_pts)
    prad = np.where(has[:, None], prad, old_rad)
    cum = np.where(has[:, None], cum, old_cum)
    rows = np.arange(n)
    s_all = sk.s.copy()
    d_all = sk.dist.copy()
    s_all[vw] = s_v
    d_all[vw] = np.linalg.norm(positions_w[vw] - foot, axis=1)
    return dataclasses.replace(sk, points=pts, count=count, cum=cum,
                               length=cum[rows, count - 1], s=s_all, dist=d_all,
                               radius0=prad[rows, 0], radius1=prad[rows, count - 1],
                               point_radius=prad)


def _project_near(x, comp, pts, cum, count_w, s_ref, window, chunk=8192):
    """Projection of points on their polyline, among segments near ``s_ref``.

    Returns
    -------
    s : (n,) float64
    foot : (n, 3) float64
    """
    k1 = pts.shape[1] - 1
    s_out = np.empty(len(x))
    f_out = np.empty((len(x), 3))
    for lo in range(0, len(x), chunk):
        hi = min(lo + chunk, len(x))
        c = comp[lo:hi]
        a = pts[c, :-1]
        d = pts[c, 1:] - a
        l2 = np.maximum(np.einsum("nkj,nkj->nk", d, d), 1e-30)
        p = x[lo:hi, None, :]
        t = np.clip(np.einsum("nkj,nkj->nk", p - a, d) / l2, 0.0, 1.0)
        foot = a + t[..., None] * d
        d2 = np.einsum("nkj,nkj->nk", p - foot, p - foot)
        s_seg = cum[c, :-1] + t * np.sqrt(l2)
        valid = np.arange(k1)[None, :] < np.maximum(count_w[c] - 1, 1)[:, None]
        near = np.abs(s_seg - s_ref[lo:hi, None]) <= window[lo:hi, None]
        d2 = np.where(valid & near, d2, np.inf)
        # no segment near: the nearest valid one
        d2 = np.where(np.isfinite(d2).any(axis=1, keepdims=True), d2,
                      np.where(valid, np.einsum("nkj,nkj->nk", p - foot, p - foot), np.inf))
        best = np.argmin(d2, axis=1)
        r = np.arange(len(c))
        s_out[lo:hi] = s_seg[r, best]
        f_out[lo:hi] = foot[r, best]
    return s_out, f_out


def start_past_cut(sk, split: WeldSplit):
    """Start each cut piece's skeleton where its cut ends.

    A cut runs slanted round the child (it follows the parent's surface), so its vertices
    have arc lengths from 0 to ``s0``.  The skeleton is trimmed to begin at ``s0`` and every
    vertex before it gets arc length 0: the child's own wind weight is then 0 on the whole
    cut, and a cross-section past it keeps one arc length (a ring moves as one).

    Returns
    -------
    Skeletons
    """
    import dataclasses

    comp = split.comp_w
    on_cut = np.nonzero((split.cut_dist == 0) & (split.cut_parent[comp] >= 0))[0]
    n, k = sk.cum.shape
    s0 = np.zeros(n)
    np.maximum.at(s0, comp[on_cut], sk.s[on_cut])
    s0 = np.minimum(s0, np.minimum(2.0 * sk.radius0, 0.5 * sk.length))
    if not (s0 > 0).any():
        return sk
    rows = np.arange(n)
    # points with arc length past s0, the first replaced by the point at s0
    first = np.clip((sk.cum <= s0[:, None]).sum(axis=1) - 1, 0, np.maximum(sk.count - 2, 0))
    c0, c1 = sk.cum[rows, first], sk.cum[rows, first + 1]
    a = np.where(c1 > c0, (s0 - c0) / np.maximum(c1 - c0, 1e-30), 0.0)
    p0 = (1 - a)[:, None] * sk.points[rows, first] + a[:, None] * sk.points[rows, first + 1]
    r0 = (1 - a) * sk.point_radius[rows, first] + a * sk.point_radius[rows, first + 1]
    idx = np.minimum(first[:, None] + np.arange(k)[None, :], (sk.count - 1)[:, None])
    pts = np.take_along_axis(sk.points, idx[..., None], axis=1)
    prad = np.take_along_axis(sk.point_radius, idx, axis=1)
    pts[:, 0] = p0
    prad[:, 0] = np.maximum(r0, sk.point_radius[:, 0])
    count = np.maximum(sk.count - first, 2)
    pad = np.minimum(np.arange(k)[None, :], (count - 1)[:, None])
    pts = np.take_along_axis(pts, pad[..., None], axis=1)
    prad = np.take_along_axis(prad, pad, axis=1)
    seglen = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    s_v = np.maximum(sk.s - s0[comp], 0.0)
    return dataclasses.replace(sk, points=pts, count=count, cum=cum,
                               length=cum[rows, count - 1], s=s_v, radius0=prad[:, 0],
                               point_radius=prad)


def parent_arc_lengths(positions, vertex_branch, parent, points, cum, count, attach_s, radius,
                       weld_dist, reach):
    """Arc length on the parent's skeleton of every vertex near a weld cut.

    The same projection the parent's own vertices get (:func:`_project_near`, around the
    attachment), so that on the cut a child vertex and the parent vertex beside it agree.

    Parameters
    ----------
    positions : (n, 3) float
    vertex_branch : (n,) int
    parent : (b,) int
    points, cum : (b, k, 3), (b, k) float
        Oriented skeletons.
    count : (b,) int
    attach_s, radius : (b,) float
    weld_dist : (n,) float
    reach : (b,) float
        Cut distance up to which a branch's vertices are projected.

    Returns
    -------
    (n,) float64
        NaN where not projected.
    """
    out = np.full(len(positions), np.nan)
    par = parent[vertex_branch]
    sel = np.nonzero((par >= 0) & np.isfinite(weld_dist) &
                     (weld_dist <= reach[vertex_branch]))[0]
    if not len(sel):
        return out
    p = par[sel]
    kid = vertex_branch[sel]
    s_p, _ = _project_near(np.asarray(positions, np.float64)[sel], p, points, cum, count,
                           s_ref=attach_s[kid], window=_WINDOW_RADII * (radius[p] + radius[kid])
                           + weld_dist[sel])
    out[sel] = s_p
    return out


def root_on_parent_axis(sk, split: WeldSplit):
    """Prepend to each cut piece's skeleton where it starts on its parent's axis.

    Generators start a side branch on its parent's axis, inside the parent's tube; so does
    this skeleton: its arc length (and own wind weight) runs from the parent's axis, and the
    leaves on the part of a twig next to its parent are inside its capsule (the wind stage's
    blend brings the weights on the cut back to the parent's).

    Returns
    -------
    Skeletons
    """
    import dataclasses

    from .skeleton import project_on_polylines

    n, k = sk.cum.shape
    rows = np.arange(n)
    kid = split.cut_parent >= 0
    if not kid.any():
        return sk
    par = np.maximum(split.cut_parent, 0)
    # the piece's own direction at its base, followed back to where it comes nearest the
    # parent's axis (a side branch leaves at an angle: the perpendicular foot would miss it)
    base = sk.points[:, 0]
    ahead = sk.points[rows, np.minimum(3, sk.count - 1)]
    d = ahead - base
    d /= np.maximum(np.linalg.norm(d, axis=1), 1e-30)[:, None]
    reach = 4.0 * np.maximum(sk.point_radius[par].max(axis=1), sk.radius0)
    steps = np.linspace(0.0, 1.0, _BACK_STEPS)
    q = base[:, None] - (steps[None, :] * reach[:, None])[..., None] * d[:, None]
    qq = q.reshape(-1, 3)
    pp = np.repeat(par, _BACK_STEPS)
    sp, dist, cum_p = project_on_polylines(qq, pp, sk.points, sk.count, extend=False)
    best = np.argmin(dist.reshape(n, _BACK_STEPS), axis=1)
    sp = sp.reshape(n, _BACK_STEPS)[rows, best]
    seg = np.clip((cum_p[par] < sp[:, None]).sum(axis=1), 1, k - 1)
    c0, c1 = cum_p[par, seg - 1], cum_p[par, seg]
    a = np.where(c1 > c0, (sp - c0) / np.maximum(c1 - c0, 1e-30), 0.0)[:, None]
    foot = (1 - a) * sk.points[par, seg - 1] + a * sk.points[par, seg]
    add = np.where(kid, np.linalg.norm(sk.points[:, 0] - foot, axis=1), 0.0)
    pts = np.concatenate([np.where(kid[:, None], foot, sk.points[:, 0])[:, None], sk.points],
                         axis=1)
    prad = np.concatenate([sk.point_radius[:, :1], sk.point_radius], axis=1)
    count = np.where(kid, sk.count + 1, sk.count)
    idx = np.where(kid[:, None], np.arange(k + 1)[None, :],
                   np.minimum(np.arange(k + 1)[None, :] + 1, k))
    pts = np.take_along_axis(pts, idx[..., None], axis=1)
    prad = np.take_along_axis(prad, idx, axis=1)
    pad = np.minimum(np.arange(k + 1)[None, :], (count - 1)[:, None])
    pts = np.take_along_axis(pts, pad[..., None], axis=1)
    prad = np.take_along_axis(prad, pad, axis=1)
    seglen = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    return dataclasses.replace(sk, points=pts, count=count, cum=cum,
                               length=cum[rows, count - 1], s=sk.s + add[split.comp_w],
                               point_radius=prad)


def _segment_skeletons(positions_w, comp_w, faces_w, n_comp, f, upright=None):
    """One straight segment per piece, from its lowest to its highest geodesic level.

    What a welded piece keeps when it spans fewer than two level sets (:func:`loop_skeletons`
    replaces the others): a stub (bush_1_s45590's 0.1 m stem of radius 0.58 m, cut by the
    children leaving it) still has a length, a direction and a radius, so that no branch has
    a zero-length centre line (whose stretch the wind stage's amplitude limit cannot
    measure: with one, every level's amplitude came out 0 and the tree stood still).

    Returns
    -------
    Skeletons
    """
    from .skeleton import Skeletons

    w = len(positions_w)
    o = np.lexsort((f, comp_w))
    firsts = np.r_[0, np.nonzero(np.diff(comp_w[o]))[0] + 1]
    lasts = np.r_[firsts[1:] - 1, len(o) - 1]
    a = np.zeros((n_comp, 3))
    b = np.zeros((n_comp, 3))
    a[comp_w[o][firsts]] = positions_w[o][firsts]
    b[comp_w[o][lasts]] = positions_w[o][lasts]
    # a multi-stem base (welded_base.py: its foot all sources): upright through its centroid
    # from its lowest to its highest vertex, not a chord from a corner of its flat foot
    flat = np.zeros(n_comp, bool) if upright is None else upright
    if flat.any():
        cnt = np.maximum(np.bincount(comp_w, minlength=n_comp), 1)
        ctr = np.stack([np.bincount(comp_w, weights=positions_w[:, i], minlength=n_comp)
                        for i in range(3)], axis=-1) / cnt[:, None]
        lo = np.full(n_comp, np.inf)
        hi = np.full(n_comp, -np.inf)
        np.minimum.at(lo, comp_w, positions_w[:, 1])
        np.maximum.at(hi, comp_w, positions_w[:, 1])
        a[flat], b[flat] = ctr[flat], ctr[flat]
        a[flat, 1], b[flat, 1] = lo[flat], hi[flat]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-30)[:, None]
    rel = positions_w - a[comp_w]
    s = np.clip(np.einsum("ij,ij->i", rel, u[comp_w]), 0.0, length[comp_w])
    dist = np.linalg.norm(rel - s[:, None] * u[comp_w], axis=1)
    cnt = np.maximum(np.bincount(comp_w, minlength=n_comp), 1)
    r = np.bincount(comp_w, weights=dist, minlength=n_comp) / cnt
    tri = positions_w[faces_w]
    fa = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    area = np.bincount(comp_w[faces_w[:, 0]], weights=fa, minlength=n_comp)
    return Skeletons(points=np.stack([a, b], axis=1), count=np.full(n_comp, 2),
                     cum=np.stack([np.zeros(n_comp), length], axis=1), length=length, s=s,
                     dist=dist, radius0=r, radius1=r.copy(), area=area,
                     point_radius=np.stack([r, r], axis=1))


def piece_skeletons(positions_w, comp_w, graph, faces_w, n_comp, ring, split: WeldSplit):
    """Skeletons of all components after a split: level-set skeletons for welded pieces.

    The other components (separate parts beside a welded trunk, islands the union left)
    go through :func:`vegbake.hierarchy.skeleton.skeletonize` on their own sub-mesh (the
    welded pieces' rows would all be replaced by :func:`loop_skeletons`).
    """
    import dataclasses

    from .skeleton import _pad, ring_polylines, skeletonize

    nb = split.levels.get("near_base")
    upright = None
    if nb is not None and nb.any():
        upright = np.zeros(n_comp, bool)
        upright[comp_w[nb]] = True
        upright &= split.cut_parent < 0
    sk = _segment_skeletons(positions_w, comp_w, faces_w, n_comp, split.levels["f"], upright)
    other = ~split.welded
    if other.any():
        vsel = np.nonzero(other[comp_w])[0]
        new_v = np.full(len(positions_w), -1, np.int64)
        new_v[vsel] = np.arange(len(vsel))
        cs = np.nonzero(other)[0]
        new_c = np.full(n_comp, -1, np.int64)
        new_c[cs] = np.arange(len(cs))
        fsel = faces_w[other[comp_w[faces_w[:, 0]]]]
        sub_pos, sub_comp = positions_w[vsel], new_c[comp_w[vsel]]
        sub_graph = graph[vsel][:, vsel]
        sub_faces = new_v[fsel]
        sub_ring = ring
        if ring is not None:
            sub_ring = ring_polylines(sub_pos, sub_comp, sub_graph, sub_faces, len(cs))
        so = skeletonize(sub_pos, sub_comp, sub_graph, sub_faces, len(cs), ring=sub_ring)
        k = max(sk.points.shape[1], so.points.shape[1])
        cnt = sk.count.copy()
        cnt[cs] = so.count

        def rows(a_all, a_sub, count_all, count_sub):
            out = _pad(a_all, count_all, k)
            out[cs] = _pad(a_sub, count_sub, k)
            return out

        s_all, d_all = sk.s.copy(), sk.dist.copy()
        s_all[vsel], d_all[vsel] = so.s, so.dist
        fields = {"points": rows(sk.points, so.points, sk.count, so.count),
                  "cum": rows(sk.cum, so.cum, sk.count, so.count),
                  "point_radius": rows(sk.point_radius, so.point_radius, sk.count, so.count),
                  "count": cnt, "s": s_all, "dist": d_all}
        for name in ("length", "radius0", "radius1", "area"):
            v = getattr(sk, name).copy()
            v[cs] = getattr(so, name)
            fields[name] = v
        sk = dataclasses.replace(sk, **fields)
    return loop_skeletons(sk, split, positions_w)
