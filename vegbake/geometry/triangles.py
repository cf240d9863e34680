"""The nearest triangle of a mesh to each of many points (exact point-triangle distance).

Candidates per point: the ``k`` triangles with the nearest centroids and every triangle
around the ``k`` nearest vertices (a long triangle of a coarse tube has its centroid far from
a point beside its edge, but one of its corners is near); the exact closest point on each
candidate (Ericson, *Real-Time Collision Detection*, 2005, sec. 5.1.5, by Voronoi regions)
decides.  The candidates are a search, not a bound: binding the welded ez-tree leaves with
``k = 16`` (the leaf binding's) instead of 48 changes the piece of 40 of oak_medium_s1's 5 320
leaves (its 7 m twig triangles), 5 of trellis_s2's 1 344, none of ash_large_s1's 4 840 (the
tests check a coarse tube against every triangle).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

__all__ = ["closest_on_triangles", "nearest_triangle"]

#: Points per block (bounds the (block, candidates, 3) temporaries).
_BLOCK = 4096


def closest_on_triangles(p, a, b, c):
    """Closest point on triangle ``(a, b, c)`` to ``p``, all broadcast to (..., 3).

    Returns
    -------
    (..., 3) float64
    """
    p, a, b, c = np.broadcast_arrays(p, a, b, c)
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("...i,...i", ab, ap)
    d2 = np.einsum("...i,...i", ac, ap)
    bp = p - b
    d3 = np.einsum("...i,...i", ab, bp)
    d4 = np.einsum("...i,...i", ac, bp)
    cp = p - c
    d5 = np.einsum("...i,...i", ab, cp)
    d6 = np.einsum("...i,...i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    # the Voronoi region of each point: interior (0), edges bc, ac, ab (1-3), then the
    # corners c, b, a (4-6), later ones taking precedence, as in Ericson's order
    region = np.zeros(d1.shape, np.int8)
    region[(va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)] = 1
    region[(vb <= 0) & (d2 >= 0) & (d6 <= 0)] = 2
    region[(vc <= 0) & (d1 >= 0) & (d3 <= 0)] = 3
    region[(d6 >= 0) & (d5 <= d6)] = 4
    region[(d3 >= 0) & (d4 <= d3)] = 5
    region[(d1 <= 0) & (d2 <= 0)] = 6
    out = np.empty(d1.shape + (3,))

    def frac(x, y):
        return x / np.where(y != 0, y, 1.0)

    k = region == 0
    den = va[k] + vb[k] + vc[k]
    den = np.where(den != 0, den, 1.0)
    out[k] = a[k] + (vb[k] / den)[:, None] * ab[k] + (vc[k] / den)[:, None] * ac[k]
    k = region == 1
    x, y = d4[k] - d3[k], d5[k] - d6[k]
    out[k] = b[k] + frac(x, x + y)[:, None] * (c[k] - b[k])
    k = region == 2
    out[k] = a[k] + frac(d2[k], d2[k] - d6[k])[:, None] * ac[k]
    k = region == 3
    out[k] = a[k] + frac(d1[k], d1[k] - d3[k])[:, None] * ab[k]
    for code, corner in ((4, c), (5, b), (6, a)):
        k = region == code
        out[k] = corner[k]
    return out


def nearest_triangle(points, positions, faces, k=8):
    """The nearest triangle of ``faces`` to each point.

    Parameters
    ----------
    points : (n, 3) float
    positions : (v, 3) float
    faces : (m, 3) int
    k : int
        Nearest centroids and nearest vertices searched per point.

    Returns
    -------
    dist : (n,) float64
        Distance to the nearest triangle.
    face : (n,) int64
    closest : (n, 3) float64
        The closest point on it.
    """
    points = np.asarray(points, np.float64)
    positions = np.asarray(positions, np.float64)
    faces = np.asarray(faces, np.int64)
    n, m = len(points), len(faces)
    dist = np.full(n, np.inf)
    face = np.full(n, -1, np.int64)
    closest = np.zeros((n, 3))
    if not n or not m:
        return dist, face, closest
    tri = positions[faces]
    kc = min(k, m)
    kv = min(k, len(positions))
    ctree = cKDTree(tri.mean(axis=1))
    vtree = cKDTree(positions)
    # faces around each vertex, as a CSR row per vertex
    inc = sparse.csr_matrix((np.ones(3 * m), (faces.ravel(), np.repeat(np.arange(m), 3))),
                            shape=(len(positions), m))
    for s in range(0, n, _BLOCK):
        p = points[s:s + _BLOCK]
        _, fc = ctree.query(p, k=kc)
        _, vv = vtree.query(p, k=kv)
        fc = fc.reshape(len(p), kc)
        vv = vv.reshape(len(p), kv)
        rows = inc[vv.ravel()]
        counts = np.diff(rows.indptr).reshape(len(p), kv).sum(axis=1)
        width = int(counts.max()) if len(counts) else 0
        fv = np.full((len(p), max(width, 1)), -1, np.int64)
        owner = np.repeat(np.arange(len(p)), counts)
        start = np.cumsum(counts) - counts
        col = np.arange(len(owner)) - start[owner]
        fv[owner, col] = rows.indices
        cand = np.concatenate([fc, fv], axis=1)
        # each face once per point (a face is around up to 3 of the nearest vertices and can
        # be a nearest centroid too): sorted, repeats and the padding marked off, then the
        # rows packed to the widest count of distinct candidates
        cand = np.sort(np.where(cand >= 0, cand, m), axis=1)
        dup = np.zeros(cand.shape, bool)
        dup[:, 1:] = cand[:, 1:] == cand[:, :-1]
        cand = np.where(dup, m, cand)
        cand = np.sort(cand, axis=1)
        width = int((cand < m).sum(axis=1).max())
        cand = cand[:, :max(width, 1)]
        ok = cand < m
        cand = np.where(ok, cand, cand[:, :1])
        t = tri[cand]                                             # (b, c, 3, 3)
        q = closest_on_triangles(p[:, None, :], t[:, :, 0], t[:, :, 1], t[:, :, 2])
        d = np.linalg.norm(q - p[:, None, :], axis=-1)
        # ties (a point nearest an edge or corner shared by triangles): the lowest face index
        d = np.where(ok, d, np.inf)
        best = np.lexsort((cand, d), axis=-1)[:, 0] if cand.shape[1] > 1 else np.zeros(len(p), np.int64)
        r = np.arange(len(p))
        dist[s:s + _BLOCK] = d[r, best]
        face[s:s + _BLOCK] = cand[r, best]
        closest[s:s + _BLOCK] = q[r, best]
    return dist, face, closest
