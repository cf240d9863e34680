"""Geometry of the default chain's mesh levels: a share of LOD 0's triangles, bark first.

Level k of the default chain (``LodOptions.method == "measured"``) keeps at most
``SHARES[k - 1]`` of LOD 0's triangles (55 %, 30 %, ...).  The budget is spent in the order
that costs the least on screen (measured, docs/lod.md "The default chain"):

1. **bark**, simplified by meshoptimizer on positions only (at the distances a coarser level
   is drawn, a bark triangle is sub-pixel and its shading error with it; the outline is what
   shows), bisected for the smallest absolute error that meets the bark's share, up to
   ``BARK_ERROR`` of the tree's height;
2. **twigs collapsed into their cards**: the thinnest twigs' bark goes, their leaves stay
   where they are (each still moves with its own LOD-0 rows), thinnest first, until the
   bark fits (only twigs thinner than ``TWIG_WIDTH`` of the height);
3. **leaves** last: cards thinned to one per cluster (lod/leaves.py) with the kept cards'
   scales calibrated to LOD 0's coverage (lod/coverage.py).

Every vertex a level keeps is a LOD-0 vertex, as in lod/chain.py.
"""

from __future__ import annotations

import numpy as np

from .bark import simplify_bark, simplify_bark_to, surviving_branches
from .leaves import thin_leaves_to

__all__ = ["SHARES", "BARK_ERROR", "TWIG_WIDTH", "share_level", "level_shares"]

#: Triangle share of LOD 0 of each mesh level after LOD 0 (#21: <= 55 %, <= 30 %).
SHARES = (0.55, 0.30, 0.15, 0.08, 0.04, 0.02)
#: Largest bark deviation of a mesh level, as a share of the tree's height (0.4 %: 0.26 px
#: when the tree is 64 px tall).
BARK_ERROR = 0.004
#: Only twigs thinner than this share of the tree's height collapse into their cards (half a
#: pixel wide when the tree is 128 px tall): thicker branches are the crown's outline, and
#: where the budget needs more, the leaf cards pay (measured: oak_large's 30 % level with
#: every twig collapsed lost its branches, C3 0.29-0.33).
TWIG_WIDTH = 1.0 / 256


def level_shares(levels: int, impostor: bool) -> tuple:
    """The triangle shares of the mesh levels after LOD 0 of a ``levels``-level chain (the
    last level is the impostor when ``impostor``)."""
    n = max(0, int(levels) - 1 - (1 if impostor else 0))
    return SHARES[:n]


def _twig_order(branches, height: float) -> np.ndarray:
    """Non-stem branches thinner than ``TWIG_WIDTH`` of ``height``, thinnest first (ties by
    index: deterministic)."""
    r = np.asarray(branches.radius, np.float64)
    parent = np.asarray(branches.parent)
    idx = np.where((parent >= 0) & (2.0 * r < TWIG_WIDTH * height))[0]
    return idx[np.lexsort((idx, r[idx]))]


def share_level(tree, share: float, leaf_data, candidates, represented, *,
                bark_error: float = BARK_ERROR):
    """Faces, kept cards and card scales of a level with at most ``share`` of LOD 0's
    triangles.

    Parameters
    ----------
    tree : Tree
    share : float
        Target share of LOD 0's triangles (bark and leaves together).
    leaf_data : tuple or None
        ``(centre (L, 3), area (L,), rank (L,), origin (3,), orient (L,))`` of the cards
        (lod/chain.py), None without leaves.
    candidates : (L,) bool or None
        Cards the finer level kept.
    represented : (L,) float or None
        Leaf area each candidate stands for.
    bark_error : float
        Largest bark error, share of the tree's height.

    Returns
    -------
    faces : (m, 3) int64
        Bark triangles (LOD-0 trunk vertices).
    err_m : float
        meshoptimizer's bark error, metres.
    keep_branch : (b,) bool
        Branches whose bark the level keeps.
    kept : (L,) bool or None
    scale : (L,) float64 or None
        Area-preserving scale of each kept card (before the coverage calibration).
    counts : dict
        ``bark_error_m``, ``twigs_collapsed``, ``leaf_target``.
    """
    br, trunk, leaves = tree.branches, tree.trunk, tree.leaves
    height = max(float(tree.height), 1e-9)
    n_bark0 = trunk.n_faces
    n_leaf0 = leaves.n_faces if leaf_data is not None else 0
    target = int(np.floor(share * (n_bark0 + n_leaf0)))
    n_cand = int(candidates.sum()) if leaf_data is not None else 0
    per_card = n_leaf0 / max(len(leaf_data[1]), 1) if leaf_data is not None else 0.0
    leaf_tris = int(round(n_cand * per_card))
    all_b = np.ones(br.n_branches, bool)
    cap = bark_error * height
    # 1. bark on positions only, up to the cap
    bark_target = max(target - leaf_tris, 0)
    faces, err = simplify_bark_to(trunk, br, all_b, max(bark_target, 1), attribute_weight=0.0,
                                  max_error=cap)
    keep_branch = all_b
    collapsed = 0
    # 2. twigs into their cards (bark goes, leaves stay), thinnest first, by bisection
    if len(faces) > bark_target:
        order = _twig_order(br, height)

        def at(n_drop):
            drop = np.zeros(br.n_branches, bool)
            drop[order[:n_drop]] = True
            kb = surviving_branches(br, drop)
            f, e = simplify_bark(trunk, br, kb, cap, attribute_weight=0.0)
            return kb, f, e

        lo, hi = 0, len(order)
        best = at(hi)
        if len(best[1]) <= bark_target:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                r = at(mid)
                if len(r[1]) <= bark_target:
                    hi, best = mid, r
                else:
                    lo = mid
            collapsed = hi
        else:
            collapsed = len(order)
        keep_branch, faces, err = best
    kept = scale = None
    leaf_target = None
    # 3. leaves: what the bark leaves of the budget
    if leaf_data is not None:
        centre, area, rank, origin, orient = leaf_data
        room = max(target - len(faces), 0)
        leaf_target = max(1, int(np.floor(room / max(per_card, 1e-9))))
        drawable = np.ones(len(area), bool)
        kept, scale, _cell = thin_leaves_to(centre, area, rank, candidates, drawable,
                                            leaf_target, origin, orient, represented)
    counts = {"bark_error_m": float(err), "twigs_collapsed": int(collapsed),
              "leaf_target": leaf_target, "target_triangles": target}
    return faces, float(err), keep_branch, kept, scale, counts
