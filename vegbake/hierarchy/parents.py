"""Order branches by diameter and build the hierarchy by intersection (paper §5.1.1).

* Diameter: twice the larger end radius (the cross-section at the base of a
  tapering branch), robust to taper.  Branches are sorted largest first.
* Contact: each end of a branch is tested against the skeleton capsules of all
  larger branches (cKDTree over segment midpoints, then exact point-segment
  distances): clearance = distance to the axis - local radius.  The end with
  contact (clearance <= ``contact`` x own radius) is the base; the larger branch it
  touches most deeply is the parent.  Parents are always larger, so the hierarchy
  has no cycles by construction.
* No contact: a branch whose lower end is near the ground is a root (level 0; a
  bush has several); otherwise it is an orphan twig, attached to the nearest
  larger branch with a counted warning.
* Continuations: a child that starts at its parent's tip and carries on in the
  parent's direction (angle < ``continuation_angle``) continues the same logical
  branch: it keeps the parent's level, and its weights run on from the parent's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .skeleton import Skeletons, project_on_polylines

__all__ = ["HierarchyOptions", "order_and_link"]


@dataclass(frozen=True)
class HierarchyOptions:
    """Options of the segment/hierarchy stages.

    Attributes
    ----------
    weld_tolerance : float
        Weld distance as a fraction of the trunk's bounding-box diagonal.
    contact : float
        Contact tolerance as a multiple of the child's radius.
    continuation_angle : float
        Degrees; a child at its parent's tip within this angle is a continuation.
    neighbours : int
        Candidate segments per end in the k-d tree query.
    """

    weld_tolerance: float = 1e-6
    contact: float = 1.0
    continuation_angle: float = 35.0
    neighbours: int = 48


def _seg_distance(p, a, b):
    """Distance of points p (n,3) to segments a-b (n,3) and the segment parameter."""
    d = b - a
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-30)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / l2, 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1), t


def order_and_link(sk: Skeletons, ground_y: float, size: float, opts: HierarchyOptions):
    """Rank, orient and link the components.

    Parameters
    ----------
    sk : Skeletons
        One skeleton per component, as :func:`skeleton.skeletonize` returns them.
    ground_y : float
        Lowest trunk height (roots start near it).
    size : float
        Trunk bounding-box diagonal.
    opts : HierarchyOptions

    Returns
    -------
    dict
        ``order`` (b,) component of each ranked branch, ``flip`` (b,) bool (end 1 is the
        base), ``parent``, ``level``, ``continuation``, ``attach_s``, ``orphans`` and the
        oriented ``points``/``count``/``cum``/``length``/``radius`` arrays.
    """
    n = len(sk.length)
    rows = np.arange(n)
    last = sk.count - 1
    end0 = sk.points[:, 0]
    end1 = sk.points[rows, last]
    radius = np.maximum(sk.radius0, sk.radius1)
    low = np.minimum(end0[:, 1], end1[:, 1])
    order = np.lexsort((rows, low, -np.round(radius / max(size, 1e-12) * 1e7)))
    rank = np.empty(n, np.int64)
    rank[order] = rows
    # segments of all skeletons, with local radius interpolated along the length
    k1 = sk.points.shape[1] - 1
    seg_valid = np.arange(k1)[None, :] < (sk.count - 1)[:, None]
    sc, sj = np.nonzero(seg_valid)
    sa = sk.points[sc, sj]
    sb = sk.points[sc, sj + 1]
    u0 = sk.cum[sc, sj] / np.maximum(sk.length[sc], 1e-12)
    u1 = sk.cum[sc, sj + 1] / np.maximum(sk.length[sc], 1e-12)
    ra = sk.radius0[sc] + (sk.radius1[sc] - sk.radius0[sc]) * u0
    rb = sk.radius0[sc] + (sk.radius1[sc] - sk.radius0[sc]) * u1
    srank = rank[sc]
    tree = cKDTree(0.5 * (sa + sb))
    ends = np.concatenate([end0, end1])  # query q: component q % n, end q // n
    qcomp = np.concatenate([rows, rows])
    qrank = rank[qcomp]
    k = min(opts.neighbours, len(sa))
    _, nb = tree.query(ends, k=k)
    nb = nb.reshape(len(ends), -1)
    best_clear = np.full(len(ends), np.inf)
    best_seg = np.full(len(ends), -1, np.int64)
    for j in range(nb.shape[1]):
        s = nb[:, j]
        ok = srank[s] < qrank
        dist, t = _seg_distance(ends, sa[s], sb[s])
        clear = dist - (ra[s] + (rb[s] - ra[s]) * t)
        better = ok & (clear < best_clear)
        best_clear[better] = clear[better]
        best_seg[better] = s[better]
    # queries without a larger candidate among the neighbours: brute force (rare)
    missing = np.nonzero((best_seg < 0) & (qrank > 0))[0]
    for q in missing:
        cand = np.nonzero(srank < qrank[q])[0]
        p = np.broadcast_to(ends[q], (len(cand), 3))
        dist, t = _seg_distance(p, sa[cand], sb[cand])
        clear = dist - (ra[cand] + (rb[cand] - ra[cand]) * t)
        i = int(np.argmin(clear))
        best_clear[q] = clear[i]
        best_seg[q] = cand[i]
    c0, c1 = best_clear[:n], best_clear[n:]
    tol = opts.contact * radius + 1e-6 * size
    touch0, touch1 = c0 <= tol, c1 <= tol
    flip = np.where(touch0 & touch1, c1 < c0, touch1 & ~touch0)
    none = ~touch0 & ~touch1
    ground_tol = np.maximum(2.0 * radius, 0.02 * size)
    is_root = (rank == 0) | (none & (low <= ground_y + ground_tol))
    lower_is_1 = end1[:, 1] < end0[:, 1]
    flip = np.where(is_root, lower_is_1, flip)
    orphan = none & ~is_root
    flip = np.where(orphan, sk.radius1 > sk.radius0, flip)
    base_q = np.where(flip, rows + n, rows)
    parent_comp = np.where(is_root, -1, sc[np.maximum(best_seg[base_q], 0)])
    parent_comp = np.where(best_seg[base_q] < 0, -1, parent_comp)
    is_root |= parent_comp < 0
    # orient polylines base -> tip
    kk = sk.points.shape[1]
    idx = np.where(flip[:, None], (last[:, None] - np.arange(kk)[None, :]), np.arange(kk)[None, :])
    idx = np.clip(idx, 0, last[:, None])
    points = np.take_along_axis(sk.points, idx[..., None], axis=1)
    seglen = np.linalg.norm(np.diff(points, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    r_base = np.where(flip, sk.radius1, sk.radius0)
    r_tip = np.where(flip, sk.radius0, sk.radius1)
    # attachment parameter on the parent
    base_pt = points[:, 0]
    pc = np.maximum(parent_comp, 0)
    attach_s, _, _ = project_on_polylines(base_pt, pc, points, sk.count, extend=False)
    attach_s = np.where(is_root, 0.0, attach_s)
    # continuations: at the parent's tip, aligned with the parent's last segment
    first_dir = points[:, 1] - points[:, 0]
    first_dir /= np.maximum(np.linalg.norm(first_dir, axis=1), 1e-12)[:, None]
    last_dir = points[rows, last] - points[rows, last - 1]
    last_dir /= np.maximum(np.linalg.norm(last_dir, axis=1), 1e-12)[:, None]
    cosang = np.einsum("ij,ij->i", first_dir, last_dir[pc])
    plen = sk.length[pc]
    near_tip = attach_s >= plen - np.maximum(2.0 * r_tip[pc], 0.03 * plen)
    cand = ~is_root & near_tip & (cosang >= np.cos(np.radians(opts.continuation_angle)))
    continuation = np.zeros(n, bool)
    ci = np.nonzero(cand)[0]
    if len(ci):
        o = np.lexsort((-cosang[ci], pc[ci]))
        ci = ci[o]
        firsts = np.r_[True, pc[ci][1:] != pc[ci][:-1]]
        continuation[ci[firsts]] = True
    # re-index everything by rank
    new_parent = np.where(parent_comp >= 0, rank[np.maximum(parent_comp, 0)], -1)[order]
    cont = continuation[order]
    level = np.zeros(n, np.int64)
    inc = np.where(cont, 0, 1)
    par = new_parent
    for _ in range(n + 1):
        nxt = np.where(par >= 0, level[np.maximum(par, 0)] + inc, 0)
        if np.array_equal(nxt, level):
            break
        level = nxt
    return {
        "order": order, "rank": rank, "flip": flip[order], "parent": new_parent,
        "level": level, "continuation": cont, "attach_s": attach_s[order],
        "orphans": int(orphan.sum()), "orphan": orphan[order], "points": points[order],
        "count": sk.count[order], "cum": cum[order], "length": sk.length[order],
        "radius": r_base[order], "radius_tip": r_tip[order],
    }
