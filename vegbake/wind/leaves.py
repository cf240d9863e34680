"""Bind leaves to the trunk at their petiole (paper §5.3).

A leaf is a connected component of the (position-welded) leaves mesh: a quad,
crossed quads or a card.  Its petiole is the part of the leaf nearest the trunk:
the mean of the leaf's vertices whose distance to the nearest trunk vertex is
within 5% of the leaf's size of the smallest such distance (for a quad hanging
from a twig: the midpoint of its bottom edge).  The leaf adopts the weights and
rows of the trunk vertex nearest that petiole point.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..hierarchy.segment import components, weld

__all__ = ["bind_leaves", "PETIOLE_BAND"]

#: Band above the nearest distance, as a fraction of the leaf's size, that counts as petiole.
PETIOLE_BAND = 0.05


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
    d, _ = kd.query(leaf_pos)
    lo = np.full(n_leaf, np.inf)
    np.minimum.at(lo, leaf, d)
    bmin = np.full((n_leaf, 3), np.inf)
    bmax = np.full((n_leaf, 3), -np.inf)
    for i in range(3):
        np.minimum.at(bmin[:, i], leaf, leaf_pos[:, i])
        np.maximum.at(bmax[:, i], leaf, leaf_pos[:, i])
    size = np.linalg.norm(bmax - bmin, axis=1)
    near = d <= lo[leaf] + PETIOLE_BAND * size[leaf]
    cnt = np.bincount(leaf[near], minlength=n_leaf)
    pivot = np.stack([np.bincount(leaf[near], weights=leaf_pos[near, i], minlength=n_leaf)
                      for i in range(3)], axis=1) / np.maximum(cnt, 1)[:, None]
    dist, bound = kd.query(pivot)
    phase = rng.random(n_leaf)
    return leaf, pivot, bound.astype(np.int64), phase, dist
