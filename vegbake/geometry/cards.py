"""Leaf cards' own normals.

A leaf card's shading (its HL2 translucency frame, which side the sun is on, the diffuse
and specular terms) is defined about the card's surface normal.  Some generators write
other normals: ez-tree models a leaf as two crossed quads that share one normal, so on
the second quad the vertex normal lies in the card's own plane (about half of its leaf
triangles; the viewer then lit those cards as if they faced 90 degrees away, and the
backlit translucency lift of ez-tree's Oak Small was 1.35x instead of 1.80x,
docs/translucency.md §10).  :func:`card_normals` replaces a vertex normal by the
area-weighted normal of the faces it belongs to where the two are more than
``max_bend`` apart; gently bent normals (a curved leaf, a little softening) are kept.
"""

from __future__ import annotations

import numpy as np

__all__ = ["card_normals", "MAX_BEND_DEG"]

#: Vertex normals further than this from their faces' normal are not the card's.
MAX_BEND_DEG = 45.0


def card_normals(positions: np.ndarray, normals: np.ndarray, faces: np.ndarray,
                 max_bend: float = MAX_BEND_DEG) -> tuple[np.ndarray, int]:
    """Leaf normals with each badly bent one replaced by its faces' own normal.

    Parameters
    ----------
    positions : (n, 3) float
    normals : (n, 3) float
        Unit vertex normals as the file gives them.
    faces : (m, 3) int
    max_bend : float
        Degrees; a vertex normal further than this from the plane normal of its faces
        (taken on whichever side the normal is nearer) is replaced.

    Returns
    -------
    normals : (n, 3) float64
        A replaced normal points to the side the card's vertex normals point to on
        average (a mean cosine with the winding's normal below -0.25: against the winding),
        else along the face winding (they lie in the card's plane: no side to follow); the
        others are unchanged.
    replaced : int
        How many vertex normals were replaced.
    """
    p = np.asarray(positions, np.float64)
    n0 = np.asarray(normals, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    nv = len(p)
    if nv == 0 or len(f) == 0:
        return n0.copy(), 0
    ng = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])   # twice the area
    acc = np.zeros((nv, 3))
    for c in range(3):
        np.add.at(acc, f[:, c], ng)
    length = np.linalg.norm(acc, axis=1)
    plane = acc / np.maximum(length, 1e-300)[:, None]
    unit0 = n0 / np.maximum(np.linalg.norm(n0, axis=1), 1e-300)[:, None]
    cos = np.abs((plane * unit0).sum(axis=1))
    bad = (length > 0) & (cos < np.cos(np.radians(max_bend)))
    if not bad.any():
        return n0.copy(), 0
    # the side per connected card: where the card's vertex normals agree with its winding
    # on average, along the winding, else against it; no clear side (mean cosine > -0.25):
    # the winding
    import scipy.sparse
    from scipy.sparse.csgraph import connected_components

    graph = scipy.sparse.coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 0]],
                                                           np.r_[f[:, 1], f[:, 2]])),
                                    shape=(nv, nv))
    k, label = connected_components(graph, directed=False)
    agree = np.bincount(label, weights=(plane * unit0).sum(axis=1), minlength=k)
    count = np.bincount(label, minlength=k).astype(np.float64)
    side = np.where(agree < -0.25 * np.maximum(count, 1.0), -1.0, 1.0)
    out = n0.copy()
    out[bad] = side[label[bad], None] * plane[bad]
    return out, int(bad.sum())
