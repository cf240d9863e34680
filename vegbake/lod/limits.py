"""The chains whose geometry comes from error limits (lod/chain.py builds them):

* halving (``LodOptions.method == "halving"``): level k at ``screen_height / 2**k``, its bark
  error, leaf cell and twig cut the limits (``error_px``, ``cell_px``, ``twig_px``) there;
* targeted (``--lod-ratio R``): level k keeps ``R**k`` of LOD 0 and its switch height is
  the largest the same limits allow.

docs/lod.md, "Targeted chains" and "What each level drops".
"""

from __future__ import annotations

import numpy as np

from .bark import simplify_bark, simplify_bark_to, surviving_branches, twig_widths_px
from .leaves import thin_leaves, thin_leaves_to

__all__ = ["_halved_level", "_targeted_level"]


def _ancestors(parent: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``mask`` plus every ancestor of a set branch."""
    out = mask.copy()
    cur = np.where(mask)[0]
    while len(cur):
        p = parent[cur]
        p = p[(p >= 0) & ~out[np.maximum(p, 0)]]
        p = np.unique(p)
        out[p] = True
        cur = p
    return out


def _drop_twigs(br, wd, thin, kept, twig_leaves):
    """(kept branches, kept cards) once the ``thin`` twigs go.

    ``twig_leaves="drop"``: a thin twig goes with its leaves unless it (or a child) carries
    a kept card; ``"keep"``: thin twigs go and their leaves stay.  ``kept`` None: no leaves.
    """
    if kept is None or twig_leaves == "keep":
        return surviving_branches(br, thin), None if kept is None else kept.copy()
    carriers = np.zeros(br.n_branches, bool)
    carriers[wd.leaf_branch[kept]] = True
    keep_branch = surviving_branches(br, thin & ~_ancestors(np.asarray(br.parent), carriers))
    return keep_branch, kept & keep_branch[wd.leaf_branch]


def _targeted_level(tree, options, k, height, h_prev, ratio, leaf_ratio, candidates, leaf_data,
                    represented=None):
    """Level ``k`` of a targeted chain: its geometry from ``ratio ** k``, its switch height
    from the error metric (the largest, at most ``h_prev``, whose errors meet the limits)."""
    br, wd, leaves = tree.branches, tree.wind, tree.leaves
    has_leaves = leaf_data is not None
    if has_leaves:
        centre, area, rank, origin, orient = leaf_data
        n_leaves = len(area)
    all_bark = np.ones(br.n_branches, bool)
    n_bark0 = tree.trunk.n_faces
    kept = scale = None
    # 1. the level's geometry from its target: ratio**k of LOD 0's cards and bark
    cell_m = 0.0
    if has_leaves:
        target = max(1, int(round(leaf_ratio ** k * n_leaves)))
        kept, scale, cell_m = thin_leaves_to(centre, area, rank, candidates,
                                             np.ones(n_leaves, bool), target, origin, orient,
                                             represented)
    faces, err_m = simplify_bark_to(tree.trunk, br, all_bark,
                                    max(1, int(round(ratio ** k * n_bark0))))
    # 2. its switch height: the closest view (most pixels) at which the predicted
    # errors stay under their calibrated limits, never above the finer level's
    h = h_prev
    if err_m > 0:
        h = min(h, options.error_px * height / err_m)
    if cell_m > 0:
        h = min(h, options.cell_px * height / cell_m)
    # 3. twigs below twig_px at that height go (with their leaves, unless a twig
    # carries a cluster's kept card); the bark keeps the same error bound.  Where the
    # target is still missed, the switch moves further out until enough twigs go.
    target_tris = ratio ** k * (n_bark0 + (leaves.n_faces if has_leaves else 0))

    def at(h, kept0=kept if has_leaves else None):
        thin = twig_widths_px(br, height, h) < options.twig_px
        keep_branch, kept_h = _drop_twigs(br, wd, thin, kept0, options.twig_leaves)
        f, e = faces, err_m
        if not keep_branch.all():
            f, e2 = simplify_bark(tree.trunk, br, keep_branch, err_m)
            e = max(err_m, e2) if err_m > 0 else e2
        n_leaf_tris = (int(kept_h.sum()) * leaves.n_faces / n_leaves) if has_leaves else 0
        return keep_branch, kept_h, f, e, len(f) + n_leaf_tris

    res = at(h)
    if res[4] > target_tris * 1.02 and options.twig_px > 0:
        lo_h, hi_h = h * 1e-3, h
        low = at(lo_h)
        if low[4] <= target_tris * 1.02:
            res = low
            for _ in range(12):
                mid = float(np.sqrt(lo_h * hi_h))
                r = at(mid)
                if r[4] <= target_tris * 1.02:
                    lo_h, res = mid, r
                else:
                    hi_h = mid
            h = lo_h
    keep_branch, kept_h, faces, err_m, _ = res
    if has_leaves:
        kept = kept_h
        candidates = kept
    else:
        kept = scale = None
    return h, kept, scale, cell_m, faces, err_m, keep_branch, candidates


def _halved_level(tree, options, k, height, candidates, leaf_data):
    """Level ``k`` of a halving chain: switch at ``screen_height / 2**k``, geometry from the
    error limits there."""
    br, wd = tree.branches, tree.wind
    h = float(options.screen_height) / 2 ** k
    px = height / h
    thin = twig_widths_px(br, height, h) < options.twig_px
    kept = scale = None
    cell_m = float(options.cell_px) * px
    if leaf_data is not None:
        centre, area, rank, origin, orient = leaf_data
        drawable = ~thin[wd.leaf_branch]
        kept, scale = thin_leaves(centre, area, rank, candidates, drawable, cell_m, origin,
                                  orient)
    keep_branch, kept = _drop_twigs(br, wd, thin, kept, options.twig_leaves)
    faces, err_m = simplify_bark(tree.trunk, br, keep_branch, options.error_px * px)
    return h, kept, scale, cell_m, faces, err_m, keep_branch
