"""Leaf-card thinning: one kept card per cluster, scaled up to carry the cluster's area.

Clusters are cells of an axis-aligned grid over the cards' centres whose side is a
number of pixels at the level's switch height, split by card orientation (crossed cards
share a centre).  The card kept in a cell is the one of
highest priority among the cards kept by the previous (finer) level, so a leaf that
disappears never comes back at a coarser level and the kept leaf of a cluster is stable
across levels.  Priority: cards on twigs that are wide enough to draw, then wider twigs,
then a seeded random key.  The kept card is scaled about its petiole by
``sqrt(cluster area / card area)``: the total leaf area is preserved (the LOD stage then
calibrates these scales down to LOD 0's coverage, lod/coverage.py: one scaled card does not
overlap itself the way the cluster's cards overlap each other).
"""

from __future__ import annotations

import numpy as np

__all__ = ["leaf_areas", "leaf_priority", "thin_leaves", "thin_leaves_to", "orientation_bins"]


def leaf_areas(positions: np.ndarray, faces: np.ndarray, leaf_of_vertex: np.ndarray,
               n_leaves: int) -> np.ndarray:
    """One-sided area of each leaf card (sum of its triangles), m².

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int
    leaf_of_vertex : (n,) int
    n_leaves : int

    Returns
    -------
    (n_leaves,) float64
    """
    p = np.asarray(positions, np.float64)
    f = np.asarray(faces, np.int64)
    a = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1)
    return np.bincount(leaf_of_vertex[f[:, 0]], weights=a, minlength=n_leaves)


def orientation_bins(normals: np.ndarray) -> np.ndarray:
    """One of 12 orientation classes per card (double sided: n and -n are one class).

    The class is the axis of the normal's largest component and the signs of the other two
    once that component is made positive: crossed cards (ez-tree's, conifer sprays) share a
    centre but never a class, so thinning never folds a cross into one flat card.

    Parameters
    ----------
    normals : (L, 3) float

    Returns
    -------
    (L,) int64 in [0, 12)
    """
    n = np.asarray(normals, np.float64)
    axis = np.argmax(np.abs(n), axis=1)
    n = n * np.where(n[np.arange(len(n)), axis] < 0, -1.0, 1.0)[:, None]
    others = np.stack([n[np.arange(len(n)), (axis + 1) % 3], n[np.arange(len(n)), (axis + 2) % 3]], 1)
    return axis * 4 + (others[:, 0] >= 0) * 2 + (others[:, 1] >= 0)


def leaf_priority(twig_width_px: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A total order of the leaves (larger first): twig width, then a seeded random key.

    Parameters
    ----------
    twig_width_px : (n_leaves,) float
        Width of the twig each leaf grows on (any fixed screen height: only the order counts).
    rng : numpy Generator

    Returns
    -------
    (n_leaves,) int64
        Rank, 0 for the most important leaf.
    """
    key = rng.random(len(twig_width_px))
    order = np.lexsort((-key, -np.asarray(twig_width_px, np.float64)))
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return rank


def thin_leaves(centre: np.ndarray, area: np.ndarray, rank: np.ndarray, candidates: np.ndarray,
                drawable: np.ndarray, cell: float, origin: np.ndarray, orientation=None,
                represented=None):
    """Pick one card per grid cell and the scale that keeps the cell's leaf area.

    Parameters
    ----------
    centre : (L, 3) float
        Centre of each card (its vertices' mean).
    area : (L,) float
        Card area.
    rank : (L,) int
        From :func:`leaf_priority` (0 first).
    candidates : (L,) bool
        Leaves the previous level kept.
    drawable : (L,) bool
        Leaves whose twig is wide enough to draw at this level; they are preferred over
        those on sub-pixel twigs.
    cell : float
        Grid cell side, metres (0 keeps every candidate at scale 1).
    origin : (3,) float
        Grid origin (the same for every level, so cells of side 2c hold whole cells of c).
    orientation : (L,) int, optional
        :func:`orientation_bins`: a cluster holds cards of one orientation class only.
    represented : (L,) float, optional
        Leaf area each card stands for now (a candidate's scaled area, 0 for the others);
        a cell's area is the sum of these, so grids that do not nest lose no area.
        Default: ``area`` (LOD-0 area of every leaf in the cell).

    Returns
    -------
    kept : (L,) bool
    scale : (L,) float64
        Linear scale of each kept card (1 elsewhere).
    """
    n = len(area)
    scale = np.ones(n)
    if cell <= 0 or n == 0:
        return candidates.copy(), scale
    ijk = np.floor((np.asarray(centre, np.float64) - origin) / cell).astype(np.int64)
    if orientation is not None:
        ijk = np.concatenate([ijk, np.asarray(orientation, np.int64)[:, None]], axis=1)
    _, cell_of = np.unique(ijk, axis=0, return_inverse=True)
    cell_of = cell_of.reshape(-1)
    n_cells = int(cell_of.max()) + 1
    cell_area = np.bincount(cell_of, weights=area if represented is None else represented,
                            minlength=n_cells)
    # winner of each cell: candidate with (drawable first, then rank) smallest
    key = np.where(candidates, rank + np.where(drawable, 0, n), 3 * n)
    order = np.lexsort((key, cell_of))
    first = np.ones(n, bool)
    first[1:] = cell_of[order][1:] != cell_of[order][:-1]
    winners = order[first]
    winners = winners[candidates[winners]]
    kept = np.zeros(n, bool)
    kept[winners] = True
    # the cell's area goes to its winner (cells without a candidate lose theirs)
    safe = np.maximum(area[winners], 1e-30)
    scale[winners] = np.sqrt(np.maximum(cell_area[cell_of[winners]], area[winners]) / safe)
    return kept, scale


def thin_leaves_to(centre: np.ndarray, area: np.ndarray, rank: np.ndarray,
                   candidates: np.ndarray, drawable: np.ndarray, target: int,
                   origin: np.ndarray, orientation=None, represented=None, *,
                   steps: int = 24):
    """:func:`thin_leaves` with the smallest cell that keeps at most ``target`` cards.

    The cell side is bisected in log space between a thousandth of a card and the crown's
    size; fewer kept cards never need a smaller cell, so the search is monotone up to the
    grid's quantisation.

    Returns
    -------
    kept : (L,) bool
    scale : (L,) float64
    cell : float
        The chosen cell side, metres (0 when every candidate fits the target).
    """
    n_cand = int(np.count_nonzero(candidates))
    if n_cand <= target or len(area) == 0:
        scale = np.ones(len(area))
        if represented is not None:
            ok = candidates & (area > 0)
            scale[ok] = np.sqrt(np.maximum(represented[ok], 0) / area[ok])
        return candidates.copy(), scale, 0.0
    c = np.asarray(centre, np.float64)
    span = float(np.ptp(c[candidates], axis=0).max()) if n_cand > 1 else 1.0
    lo, hi = 1e-3 * float(np.sqrt(np.median(area))), 2.0 * max(span, 1e-9)
    best = thin_leaves(c, area, rank, candidates, drawable, hi, origin, orientation,
                       represented) + (hi,)
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        kept, scale = thin_leaves(c, area, rank, candidates, drawable, mid, origin, orientation,
                                  represented)
        if np.count_nonzero(kept) <= target:
            hi, best = mid, (kept, scale, mid)
        else:
            lo = mid
    return best
