"""Bind leaves to the trunk at their petiole (paper §5.3).

A leaf is a connected component of the (position-welded) leaves mesh: a quad,
crossed quads or a card.  Its petiole is the midpoint of the leaf's edge nearest
the trunk (the edge whose midpoint is closest to a trunk vertex; for a quad
hanging from a twig: its bottom edge).  The leaf adopts the weights and rows of
the trunk vertex nearest that petiole point.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..hierarchy.segment import components, weld

__all__ = ["bind_leaves"]

def bind_leaves(leaf_pos, leaf_faces, trunk_pos, *, weld_tol: float, rng):
    """Leaf components, petiole pivots and the trunk vertex each leaf binds to.

    Parameters
    ----------
    leaf_pos : (n, 3) float
    leaf_faces : (m, 3) int
    trunk_pos : (t, 3) float
    weld_tol : float
        Absolute weld distance for leaf connectivity.
    rng : numpy.random.Generator
        For the per-leaf phases.

    Returns
    -------
    leaf_of_vertex : (n,) int64
    pivot : (l, 3) float64
        Petiole point per leaf.
    bound : (l,) int64
        Nearest trunk vertex to each pivot.
    phase : (l,) float64
        Per-leaf phase in [0, 1).
    distance : (l,) float64
        Pivot-to-trunk-vertex distance.
    """
    wid = weld(leaf_pos, weld_tol)
    n_leaf, leaf = components(wid, leaf_faces)
    kd = cKDTree(trunk_pos)
    edges = np.concatenate([leaf_faces[:, [0, 1]], leaf_faces[:, [1, 2]], leaf_faces[:, [2, 0]]])
    mid = 0.5 * (leaf_pos[edges[:, 0]] + leaf_pos[edges[:, 1]])
    d, _ = kd.query(mid)
    owner = leaf[edges[:, 0]]
    # nearest edge per leaf; ties broken by edge order (stable)
    order = np.lexsort((np.arange(len(d)), d, owner))
    first = np.r_[True, owner[order][1:] != owner[order][:-1]]
    best = np.full(n_leaf, -1, np.int64)
    best[owner[order][first]] = order[first]
    pivot = mid[best]
    dist, bound = kd.query(pivot)
    phase = rng.random(n_leaf)
    return leaf, pivot, bound.astype(np.int64), phase, dist
