"""Polygon triangulation for the OBJ and PLY readers: fans where they are right, ear clipping
where they are not.

A fan ``(0, i, i + 1)`` covers a polygon exactly only when the polygon is convex; a concave
polygon's fan covers area outside it and overlaps itself (a 1000-corner concave leaf outline:
fan area 17.19 against the polygon's 0.113).  So each polygon with more than three corners
is tested, all at once with numpy:

- its normal is Newell's (the area-weighted normal of the best-fit plane, exact for planar
  polygons; Newell 1972, in Sutherland, Sproull & Schumacker, "A characterization of ten
  hidden-surface algorithms", 1974);
- it is convex when every corner turns the same way about that normal (collinear and
  repeated corners, turning by 0, allowed) and the turns add up to one full turn (a
  pentagram turns the same way at each corner but twice round).

Convex polygons keep the fan, so their triangles (and every output built from them) are the
same as before; the others are projected onto their best-fit plane and ear clipped with
mapbox's earcut (``mapbox_earcut``: Meister's ear clipping, "Polygons have ears", 1975, with
z-order hashing and the removal of collinear and duplicate points), each triangle wound like
the polygon.  Degenerate polygons (zero Newell normal: all corners collinear) keep the fan.
"""

from __future__ import annotations

import numpy as np

__all__ = ["triangulate_polygons"]

#: Relative tolerance of the convexity test: a corner turning the wrong way by less than this
#: (times its edge lengths and the normal) counts as collinear.
_TURN_TOL = 1e-9
#: Tolerance (radians) on the total turn of a convex polygon (2 pi).  Where no corner turns
#: the wrong way the total is a whole number of turns for a planar polygon (2 pi: simple,
#: 4 pi: a pentagram); a non-planar one (a twisted quad of a bark tube) deviates slightly.
_WINDING_TOL = 1.0


def _fan(first: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, 3) corner indices and (t,) polygon of the fans ``(0, i, i + 1)`` of every polygon."""
    n_tri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(len(counts)), n_tri)
    i = np.arange(len(poly)) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    o = first[poly]
    return np.stack([o, o + i, o + i + 1], axis=1), poly


def _concave(p: np.ndarray, first: np.ndarray, counts: np.ndarray):
    """Which polygons a fan would get wrong, and every polygon's Newell normal.

    Parameters
    ----------
    p : (c, 3) float64
        Corner positions, polygon after polygon.
    first, counts : (m,) int64
        Each polygon's first corner and corner count (all >= 3).

    Returns
    -------
    concave : (m,) bool
    normal : (m, 3) float64
        Newell normals (not normalised; zero for degenerate polygons).
    """
    concave = np.zeros(len(counts), bool)
    normal = np.zeros((len(counts), 3))
    for c in np.unique(counts):  # polygons of one corner count at a time: (m_c, c, 3) arrays
        which = np.flatnonzero(counts == c)
        rows = (first[which][:, None] + np.arange(c)[None, :]).reshape(-1)
        concave[which], normal[which] = _concave_same(p[rows].reshape(len(which), c, 3))
    return concave, normal


def _concave_same(p: np.ndarray):
    """:func:`_concave` of (m, c, 3) corners of polygons that all have c corners."""
    q = p - p[:, :1]  # about the first corner: no cancellation far from the origin
    normal = np.cross(q, np.roll(q, -1, axis=1)).sum(axis=1)
    e2 = np.roll(p, -1, axis=1) - p      # edge out of each corner
    e1 = np.roll(e2, 1, axis=1)          # edge into it
    norm = np.linalg.norm(normal, axis=1)
    turn_sin = np.einsum("mcj,mj->mc", np.cross(e1, e2), normal)
    scale = np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2) * norm[:, None]
    concave = (turn_sin < -_TURN_TOL * scale).any(axis=1)
    if p.shape[1] > 4:
        # same-way turns adding up to more than one turn (a pentagram); a quad cannot, as
        # each turn is under pi
        angle = np.arctan2(turn_sin / np.where(norm > 0, norm, 1.0)[:, None],
                           np.einsum("mcj,mcj->mc", e1, e2))
        concave |= np.abs(angle.sum(axis=1) - 2 * np.pi) > _WINDING_TOL
    return concave & (norm > 0), normal


def _ear_clip(p: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(t, 3) local corner indices of one polygon's ear clipping, wound about ``normal``."""
    import mapbox_earcut

    nz = normal / np.linalg.norm(normal)
    u = np.cross(nz, [1.0, 0.0, 0.0] if abs(nz[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(nz, u)  # (u, v, n) right handed: the polygon winds counter-clockwise
    xy = np.ascontiguousarray((p - p[0]) @ np.stack([u, v], axis=1))
    tri = mapbox_earcut.triangulate_float64(xy, np.array([len(p)], np.uint32))
    tri = np.asarray(tri, np.int64).reshape(-1, 3)
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flip = area2 < 0
    tri[flip] = tri[flip][:, ::-1]
    return tri


def triangulate_polygons(positions: np.ndarray, vertex: np.ndarray,
                         counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Triangles of polygons given corner after corner.

    Parameters
    ----------
    positions : (n, 3) float
        Vertex positions.
    vertex : (c,) int64
        The vertex of each corner, polygon after polygon (``c = counts.sum()``).
    counts : (m,) int64
        Corners of each polygon; polygons with fewer than 3 give no triangle.

    Returns
    -------
    tri : (t, 3) int64
        Corner indices (into ``vertex``) of each triangle, polygon after polygon.
    poly : (t,) int64
        The polygon of each triangle.
    n_ear_clipped : int
        How many polygons were ear clipped (the others are fans).
    """
    counts = np.asarray(counts, np.int64)
    first = np.cumsum(counts) - counts
    tri, poly = _fan(first, counts)
    big = np.flatnonzero(counts > 3)
    if len(big) == 0:
        return tri, poly, 0
    sel = _corner_ranges(first[big], counts[big])
    p = np.asarray(positions, np.float64)[vertex[sel]]
    sub_first = np.cumsum(counts[big]) - counts[big]
    concave, normal = _concave(p, sub_first, counts[big])
    which = np.flatnonzero(concave)
    if len(which) == 0:
        return tri, poly, 0
    keep = ~np.isin(poly, big[which])
    tris, polys = [tri[keep]], [poly[keep]]
    for w in which:
        b = int(big[w])
        s = int(sub_first[w])
        local = _ear_clip(p[s:s + counts[b]], normal[w])
        if len(local) == 0:  # earcut found nothing (self-intersecting): the fan, as before
            local = np.stack([np.zeros(counts[b] - 2, np.int64), np.arange(1, counts[b] - 1),
                              np.arange(2, counts[b])], axis=1)
        tris.append(local + first[b])
        polys.append(np.full(len(local), b, np.int64))
    tri, poly = np.concatenate(tris), np.concatenate(polys)
    order = np.argsort(poly, kind="stable")
    return tri[order], poly[order], len(which)


def _corner_ranges(first: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(first[i], first[i] + counts[i])``."""
    start = np.repeat(first - (np.cumsum(counts) - counts), counts)
    return start + np.arange(int(counts.sum()))
