"""The orphan search of the parent choice: the nearest reached branch of each unreached branch.

Split out of :mod:`vegbake.hierarchy.parents` (issue #23: modules under ~500 lines); it uses
these through ``parents._nearest_other``.  Measured in bench/memory.md ("Big trees"): the loop
over every segment per branch was 48 s of a 64 s hierarchy stage on 8 trees in one file; the
k-d path answers the same edges in 2.4 s.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nearest_other", "nearest_allowed", "nearest_other_loop"]


def nearest_other(caps, end0, end1, which, allowed=None):
    """For each branch in ``which``, the nearest axis point of another branch from its ends.

    ``allowed`` (n,) bool limits the other branches (default: all).  Where no branch of
    ``which`` is itself allowed (the caller's case: the unreached branches look for a
    reached one), one k-d tree over samples of the allowed segments answers every end at
    once (:func:`nearest_allowed`): linear instead of (branches x segments), the same
    edges and distances as the loop (:func:`nearest_other_loop`), which does the rest.

    Returns
    -------
    child, end, parent : (e,) int64
        One edge per branch that has another branch at all.
    dist : (e,) float64
        Distance from that end to the other branch's axis.
    """
    which = np.asarray(which, np.int64)
    if allowed is not None and len(which) and not np.asarray(allowed)[which].any():
        return nearest_allowed(caps, end0, end1, which, np.asarray(allowed, bool))
    return nearest_other_loop(caps, end0, end1, which, allowed)


def nearest_allowed(caps, end0, end1, which, allowed):
    """:func:`nearest_other` when no branch of ``which`` is allowed: exact, via a k-d tree.

    Each allowed segment is sampled at spacing at most ``s`` (both ends included), so every
    point of it lies within ``s / 2`` of one of its samples.  For a query point, the segment
    of its nearest sample is at exact distance ``U``; any segment nearer than ``U`` then has
    a sample within ``U + s / 2``, so the segments of the samples in that ball hold the
    nearest one.  Their exact distances are those of :func:`segment_distance` as the loop
    computes them, and ties go to the lowest segment index as its ``argmin`` does.
    """
    from scipy.spatial import cKDTree

    from ..geometry.capsules import segment_distance

    empty = (np.zeros(0, np.int64),) * 3 + (np.zeros(0),)
    seg = np.flatnonzero(allowed[caps.owner])
    if len(seg) == 0 or len(which) == 0:
        return empty
    a, b = caps.a[seg], caps.b[seg]
    length = np.linalg.norm(b - a, axis=1)
    s = max(float(np.median(length)), 1e-12)
    steps = np.maximum(1, np.ceil(length / s)).astype(np.int64)
    per = steps + 1
    rep = np.repeat(np.arange(len(seg)), per)
    k = np.arange(int(per.sum())) - np.repeat(np.cumsum(per) - per, per)
    t = k / steps[rep]
    samples = a[rep] + t[:, None] * (b - a)[rep]
    tree = cKDTree(samples)
    u = len(which)
    q = np.concatenate([end0[which], end1[which]])
    _, nn = tree.query(q, k=1)
    upper, _ = segment_distance(q, a[rep[nn]], b[rep[nn]])
    radius = upper + 0.5 * s + 1e-9 * (upper + s)
    balls = tree.query_ball_point(q, radius)
    sizes = np.fromiter((len(x) for x in balls), np.int64, len(balls))
    qi = np.repeat(np.arange(len(q)), sizes)
    cand = rep[np.fromiter((i for x in balls for i in x), np.int64, int(sizes.sum()))]
    key = np.unique(qi * len(seg) + cand)
    qi, cand = key // len(seg), key % len(seg)
    d, _ = segment_distance(q[qi], a[cand], b[cand])
    o = np.lexsort((cand, d, qi))  # per query: smallest distance, then lowest segment
    first = o[np.r_[True, qi[o][1:] != qi[o][:-1]]]
    best_d = np.empty(len(q))
    best_s = np.empty(len(q), np.int64)
    best_d[qi[first]] = d[first]
    best_s[qi[first]] = cand[first]
    use1 = best_d[u:] < best_d[:u]  # the loop keeps end 0 unless end 1 is strictly nearer
    end = use1.astype(np.int64)
    pick = np.where(use1, np.arange(u) + u, np.arange(u))
    return which.copy(), end, caps.owner[seg[best_s[pick]]].astype(np.int64), best_d[pick].astype(np.float64)


def nearest_other_loop(caps, end0, end1, which, allowed=None):
    """:func:`nearest_other` branch by branch against every segment (the general case)."""
    from ..geometry.capsules import segment_distance

    out = ([], [], [], [])
    for c in which:  # few: branches out of reach of every candidate search
        best = None
        for e, p in ((0, end0[c]), (1, end1[c])):
            other = caps.owner != c
            if allowed is not None:
                other &= allowed[caps.owner]
            if not other.any():
                continue
            d, _ = segment_distance(p[None], caps.a[other], caps.b[other])
            j = int(np.argmin(d))
            if best is None or d[j] < best[3]:
                best = (c, e, int(caps.owner[other][j]), float(d[j]))
        if best is not None:
            for lst, v in zip(out, best):
                lst.append(v)
    return (np.asarray(out[0], np.int64), np.asarray(out[1], np.int64),
            np.asarray(out[2], np.int64), np.asarray(out[3], np.float64))
