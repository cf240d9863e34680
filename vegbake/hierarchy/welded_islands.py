"""Islands beside a welded trunk that lie inside another piece: parts of its surface.

A welded trunk can come with small separate shells (``hierarchy/welded.py`` cuts only the
connected surface): in the boolean unions of ``tests/welded_corpus.py`` they are a child's
base cap poking out of a thin parent, or a few triangles of a tube's end left outside the
parent that swallowed the rest; a remesh or a Skin modifier leaves the same kind of crumbs.
Such an island has no ring of its own: it lies inside the capsule of the branch whose
surface it belongs to.  Hung in the hierarchy as a branch of its own it is a second first
piece of the branch it came from, or a twig hung from whatever it touched (of the 149
wrong logical branches of that kind on the 48 welded ez-tree trees, 111 had an island as a
piece; 93 of those lie inside another piece's capsule, and 3 of the 94 islands that are a
real branch's own surface do).

:func:`absorb_islands`: a component that was not cut from a welded one and of which at least
:data:`MIN_SHARE` of the vertices lie inside another piece's capsule (distance to its axis at
most :data:`INSIDE` x its radius there) joins that piece (the one most of those vertices lie
in): its vertices take the piece's skeleton parameter and sway with it (with the piece's own
weights: an island has no cut, so no blend; measured, giving each moved vertex the weld
distance of the piece's nearest vertex: oak_large_s1's worst edge 23.7 -> 35.0 %, where the
fork cut had left the island beside its host).  A real twig, even a separate one beside a welded trunk,
runs out of every other capsule within a few of its parent's radii.  The same test on the
small cut pieces that are a second first piece (a crumb of a child's base cut from the
parent beside the child's own piece) was measured and not kept: +0.0008 mean parents on the
48 welded trees, but their edges worse (oak_large_s1 23.7 -> 53.9 %, oak_small_s2 120 ->
146 %).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["absorb_islands", "INSIDE", "MIN_SHARE"]

#: A vertex is inside a capsule when its distance to the axis is at most this x the radius.
INSIDE = 1.0
#: Share of an island's vertices inside one other piece for it to join that piece.
MIN_SHARE = 0.5
#: Capsule candidates per vertex.
_K = 16


def absorb_islands(positions_w, sk, split):
    """Merge each island inside another piece into that piece (module docstring).

    Parameters
    ----------
    positions_w : (w, 3) float
    sk : Skeletons
        Of ``split``'s pieces (final: oriented, started past the cut).
    split : WeldSplit

    Returns
    -------
    sk : Skeletons
        Rows of the absorbed pieces removed; their vertices' ``s`` and ``dist`` on the host.
    split : WeldSplit
        ``comp_w``, ``n_comp``, ``cut_parent``, ``welded``, ``cut_centre`` renumbered.
    n : int
        Islands absorbed.
    """
    from ..geometry.capsules import Capsules
    from .skeleton import project_on_polylines

    comp = split.comp_w
    n_comp = split.n_comp
    cp = split.cut_parent
    island = ~np.asarray(split.welded, bool) & (cp < 0)
    v = np.nonzero(island[comp])[0]
    if not len(v) or n_comp < 2:
        return sk, split, 0
    caps = Capsules.from_polylines(sk.points, sk.cum, sk.count, sk.point_radius)
    seg, dist, _, radius = caps.candidates(positions_w[v], k=min(_K, len(caps)))
    owner = caps.owner[seg]                                            # (m, k)
    q = np.where(owner != comp[v][:, None], dist / np.maximum(radius, 1e-30), np.inf)
    best = np.argmin(q, axis=1)
    rows = np.arange(len(v))
    host_v = owner[rows, best]
    inside = q[rows, best] <= INSIDE
    # per island: the piece most of its inside vertices lie in, and their share
    n_v = np.bincount(comp[v], minlength=n_comp)
    iv, hv = comp[v][inside], host_v[inside]
    if not len(iv):
        return sk, split, 0
    pair, cnt = np.unique(iv * n_comp + hv, return_counts=True)
    pi, ph = pair // n_comp, pair % n_comp
    o = np.lexsort((ph, -cnt, pi))
    first = np.r_[True, pi[o][1:] != pi[o][:-1]]
    pi, ph, cnt = pi[o][first], ph[o][first], cnt[o][first]
    take = cnt >= MIN_SHARE * n_v[pi]
    target = np.arange(n_comp)
    target[pi[take]] = ph[take]
    # an island absorbed into an island that is absorbed too goes on to that one's host
    for _ in range(n_comp):
        nxt = target[target]
        if np.array_equal(nxt, target):
            break
        target = nxt
    gone = target != np.arange(n_comp)
    gone &= island
    if not gone.any():
        return sk, split, 0
    target = np.where(gone, target, np.arange(n_comp))
    if gone[target].any():                     # a cycle of islands: keep them as they are
        return sk, split, 0
    moved = np.nonzero(gone[comp])[0]
    new_host = target[comp[moved]]
    s_new, d_new, _ = project_on_polylines(positions_w[moved], new_host, sk.points, sk.count,
                                           extend=False)
    keep = ~gone
    new_id = np.full(n_comp, -1, np.int64)
    new_id[keep] = np.arange(int(keep.sum()))
    comp_new = new_id[target[comp]]
    s_all, d_all = sk.s.copy(), sk.dist.copy()
    s_all[moved], d_all[moved] = s_new, d_new
    area = sk.area.copy()
    np.add.at(area, target[gone], sk.area[gone])
    sk = dataclasses.replace(
        sk, points=sk.points[keep], count=sk.count[keep], cum=sk.cum[keep],
        length=sk.length[keep], s=s_all, dist=d_all, radius0=sk.radius0[keep],
        radius1=sk.radius1[keep], area=area[keep], point_radius=sk.point_radius[keep])
    cut_parent = np.where(cp >= 0, new_id[np.maximum(cp, 0)], -1)[keep]
    split = dataclasses.replace(
        split, comp_w=comp_new, n_comp=int(keep.sum()), cut_parent=cut_parent,
        welded=np.asarray(split.welded)[keep], cut_centre=split.cut_centre[keep],
        arm_radius=None if split.arm_radius is None else split.arm_radius[keep])
    return sk, split, int(gone.sum())
