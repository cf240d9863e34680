"""Blend the wind data across the cuts of a welded trunk, so the junction moves as one surface.

A welded trunk (``hierarchy/welded.py``) is cut into branch pieces along lines of vertices;
the surface stays connected across every cut.  A parent vertex on one side of a cut moves
with the parent's weights at its own place along the parent; without a blend, the child
vertex next to it would move with the child's (the parent's weights at the one attachment
point plus the child's own sway), which stretches the triangles across the cut.

Each vertex of a cut piece at geodesic distance ``d`` from its cut (``Branches.weld_dist``)
gets, with ``u = clip(d / L, 0, 1)`` and ``t = u^2 (3 - 2u)`` (smoothstep)::

    weights = (1 - t) * W_parent(x) + t * W_child(x)
    curve   = (1 - t) * C_parent(x) + t * C_child(x)

where ``W_parent(x)``, ``C_parent(x)`` are the weights and curve offsets a parent vertex at
the vertex's projection on the parent's skeleton has (``Branches.weld_parent_s``, projected
as the parent's own vertices are, so that on the cut both sides agree) (:func:`vegbake.wind.weights.
branch_point_weights`), and ``L`` = :data:`vegbake.hierarchy.welded.BLEND_RADII` times the
child's base radius, at least half the arc length at which its cut lies (its skeleton starts on
the parent's axis), at most half its length (:func:`vegbake.hierarchy.welded.blend_lengths`).
On the cut (``t = 0``) a child vertex moves exactly as the parent's surface there; past ``L`` it is the child's own.  The rows are the
child's: at the parent's levels they are the parent's rows (the ancestor chain), and at the
child's own level the parent's weight is 0, so the row does not matter where ``t = 0``.
Every term of the displacement is continuous in the weights, so the blended field has no
jump at any time or strength.

**Nested cuts.**  Where a child leaves inside its parent's own band (the parent's vertices
there are blended towards the grandparent), ``W_parent(x)`` alone is the parent's unblended
weights, so the child's side of the cut moved as the parent would without its own blend: on
6 welded ez-tree trees every child-parent cut edge changing by more than 5 % (66 of 66) had its
parent vertex inside the parent's band, against 5-13 % of all such edges.  The parent target
is therefore ``W_parent(x) + delta(x)``, ``delta`` the parent's own blend correction (blended
minus unblended weights and curve offsets of its vertices) interpolated by inverse squared
distance over the :data:`NEST_K` parent vertices nearest ``x`` (measured instead: modified
Shepard weights, continuous where that set changes: oak_large_s1 10.5 -> 13.2 %, no tree
better); pieces are blended level by
level, so a parent's correction is final when its children take it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..hierarchy.welded import BLEND_RADII, blend_lengths
from ..tree import Branches
from .weights import branch_point_weights

__all__ = ["blend_welds", "blend_length", "NEST_K"]

#: Parent vertices over which a nested cut's parent-blend correction is interpolated.
NEST_K = 8


def blend_length(br: Branches) -> np.ndarray:
    """Width of the blend past each branch's cut, (b,) float64 (:func:`vegbake.hierarchy.
    welded.blend_lengths`)."""
    if br.weld_dist is None:
        return np.minimum(BLEND_RADII * br.radius, 0.5 * br.length)
    return blend_lengths(br.radius, br.length, br.vertex_branch, br.vertex_s, br.weld_dist)


def blend_welds(br: Branches, positions, weights, curve, offset, att, brow, level_length, ctab,
                curve_offsets):
    """Weights and curve offsets blended across every weld cut (module docstring).

    Parameters
    ----------
    br : Branches
        With ``weld_dist``.
    positions : (n, 3) float
        Trunk vertices at rest.
    weights : (n, 4) float
    curve : (n, 4, 3) float
    offset, att, brow, level_length
        From :func:`vegbake.wind.weights.chains` and :func:`vertex_weights`.
    ctab : CurveTable
    curve_offsets : callable ``(ctab, branch, s, positions) -> (m, 4, 3)``

    Returns
    -------
    weights : (n, 4) float64
    curve : (n, 4, 3) float64
    blended : (n,) bool
        Vertices whose data changed.
    """
    vb = br.vertex_branch
    par = br.parent[vb]
    length = blend_length(br)[vb]
    d = br.weld_dist
    sel = np.nonzero(np.isfinite(d) & (par >= 0) & (d < length))[0]
    weights = np.asarray(weights, np.float64).copy()
    curve = np.asarray(curve, np.float64).copy()
    blended = np.zeros(len(vb), bool)
    if not len(sel):
        return weights, curve, blended
    p = par[sel]
    x = np.asarray(positions, np.float64)[sel]
    s_p = br.weld_parent_s[sel]
    s_p = np.where(np.isfinite(s_p), s_p, br.attach_s[vb[sel]])
    wp, _ = branch_point_weights(br, p, s_p, offset, att, brow, level_length)
    cp = curve_offsets(ctab, p, s_p, x)
    u = np.clip(d[sel] / np.maximum(length[sel], 1e-30), 0.0, 1.0)
    t = (u * u * (3.0 - 2.0 * u))[:, None]
    # nested cuts: a child leaving inside its parent's own band takes, besides the parent's
    # weights at its projection, the parent's blend correction around it (inverse squared
    # distance over the parent's NEST_K nearest vertices); parents' blends are done first
    pos = np.asarray(positions, np.float64)
    w0, c0 = weights.copy(), curve.copy()
    lv = br.level[vb[sel]]
    kq = NEST_K
    by_branch = np.argsort(vb, kind="stable")          # each branch's vertices, ascending
    bounds = np.searchsorted(vb[by_branch], np.arange(br.n_branches + 1))
    for k in np.unique(lv):               # levels, then parents with a band: per branch
        g = np.nonzero(lv == k)[0]
        dwg = np.zeros((len(g), 4))
        dcg = np.zeros((len(g), 4, 3))
        for q in np.unique(p[g]):
            own = by_branch[bounds[q]:bounds[q + 1]]
            dq = weights[own] - w0[own]
            if not np.any(dq):
                continue
            gq = g[p[g] == q]
            kk = min(kq, len(own))
            dd, nb = cKDTree(pos[own]).query(x[gq], k=kk)
            dd, nb = dd.reshape(len(gq), kk), nb.reshape(len(gq), kk)
            iw = 1.0 / np.maximum(dd, 1e-12) ** 2
            iw /= iw.sum(axis=1, keepdims=True)
            m = np.searchsorted(g, gq)
            dwg[m] = np.einsum("vk,vkl->vl", iw, dq[nb])
            dcg[m] = np.einsum("vk,vklj->vlj", iw, (curve[own] - c0[own])[nb])
        gi = sel[g]
        tg = t[g]
        weights[gi] = (1.0 - tg) * (wp[g] + dwg) + tg * w0[gi]
        curve[gi] = (1.0 - tg[..., None]) * (cp[g] + dcg) + tg[..., None] * c0[gi]
    blended[sel] = True
    return weights, curve, blended

