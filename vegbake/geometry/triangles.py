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
    # interior by default, then the edge and vertex regions override it
    den = np.where(va + vb + vc != 0, va + vb + vc, 1.0)
    v, w = vb / den, vc / den
    out = a + v[..., None] * ab + w[..., None] * ac
    bc = c - b

    def put(mask, q):
        nonlocal out
        out = np.where(mask[..., None], q, out)

    def frac(x, y):
        return x / np.where(y != 0, y, 1.0)

    # edges (checked before the vertices, which take precedence)
    put((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
        b + frac(d4 - d3, (d4 - d3) + (d5 - d6))[..., None] * bc)
    put((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + frac(d2, d2 - d6)[..., None] * ac)
    put((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + frac(d1, d1 - d3)[..., None] * ab)
    put((d6 >= 0) & (d5 <= d6), c)
    put((d3 >= 0) & (d4 <= d3), b)
    put((d1 <= 0) & (d2 <= 0), a)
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
        ok = cand >= 0
        cand = np.where(ok, cand, fc[:, :1])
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
