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

**Nested cuts.**  A child that leaves inside its parent's own band (the parent's vertices
there are blended towards the grandparent) inherits, at the parent's levels, the parent's
*unblended* weights at its attachment, and ``W_parent(x)`` at its cut is unblended too: its
side of the cut moved as the parent would without its own blend (on 6 welded ez-tree trees
every child-parent cut edge changing by more than 5 %, 66 of 66, had its parent vertex inside
the parent's band, against 5-13 % of all such edges).  So the parent's blend correction
``delta`` (its vertices' blended minus unblended weights and curve offsets, interpolated by
inverse squared distance over its :data:`NEST_K` vertices nearest a point) is carried down:
every branch's inherited levels take ``delta`` at its base (and its leaves with it:
``inherited``), and in its band ``W_parent(x) + delta(x)``.  Branches are blended top-down
(by level), so a parent's data are final when its children take them.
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
    inherited : tuple of (b, 4) and (b, 4, 3) float64
        Per branch, the parent's blend correction at its attachment added to the levels it
        inherits (0 where none): the leaves bound to a branch take it too.
    """
    vb = br.vertex_branch
    par = br.parent[vb]
    length = blend_length(br)[vb]
    d = br.weld_dist
    sel = np.nonzero(np.isfinite(d) & (par >= 0) & (d < length))[0]
    weights = np.asarray(weights, np.float64).copy()
    curve = np.asarray(curve, np.float64).copy()
    blended = np.zeros(len(vb), bool)
    off_w = np.zeros((br.n_branches, 4))
    off_c = np.zeros((br.n_branches, 4, 3))
    if not len(sel):
        return weights, curve, blended, (off_w, off_c)
    p = par[sel]
    x = np.asarray(positions, np.float64)[sel]
    s_p = br.weld_parent_s[sel]
    s_p = np.where(np.isfinite(s_p), s_p, br.attach_s[vb[sel]])
    wp, _ = branch_point_weights(br, p, s_p, offset, att, brow, level_length)
    cp = curve_offsets(ctab, p, s_p, x)
    u = np.clip(d[sel] / np.maximum(length[sel], 1e-30), 0.0, 1.0)
    t = u * u * (3.0 - 2.0 * u)
    pos = np.asarray(positions, np.float64)
    w0, c0 = weights.copy(), curve.copy()
    by_branch = np.argsort(vb, kind="stable")             # each branch's vertices, ascending
    bounds = np.searchsorted(vb[by_branch], np.arange(br.n_branches + 1))
    in_sel = np.full(len(vb), -1, np.int64)
    in_sel[sel] = np.arange(len(sel))
    trees: dict[int, cKDTree] = {}

    def correction(q, pts):
        """The parent ``q``'s blend correction at ``pts`` (inverse squared distance over its
        NEST_K nearest vertices), (m, 4) and (m, 4, 3)."""
        own = by_branch[bounds[q]:bounds[q + 1]]
        dq, dcq = weights[own] - w0[own], curve[own] - c0[own]
        if not len(own) or not (dq.any() or dcq.any()):
            return np.zeros((len(pts), 4)), np.zeros((len(pts), 4, 3))
        if q not in trees:
            trees[q] = cKDTree(pos[own])
        kk = min(NEST_K, len(own))
        dd, nb = trees[q].query(pts, k=kk)
        dd, nb = dd.reshape(len(pts), kk), nb.reshape(len(pts), kk)
        iw = 1.0 / np.maximum(dd, 1e-12) ** 2
        iw /= iw.sum(axis=1, keepdims=True)
        return np.einsum("vk,vkl->vl", iw, dq[nb]), np.einsum("vk,vklj->vlj", iw, dcq[nb])

    # top-down, so that a parent's data are final when its children take them: per branch
    # (a few hundred), vectorised over its vertices
    kids = np.nonzero(br.parent >= 0)[0]
    for c in kids[np.argsort(br.level[kids], kind="stable")]:
        q = int(br.parent[c])
        own = by_branch[bounds[c]:bounds[c + 1]]
        inherit = np.arange(4) < min(int(br.level[c]), 4)
        da, dca = correction(q, br.base[c][None])
        off_w[c] = np.where(inherit, da[0], 0.0)
        off_c[c] = np.where(inherit[:, None], dca[0], 0.0)
        if not len(own):
            continue
        weights[own] = w0[own] + off_w[c]
        curve[own] = c0[own] + off_c[c]
        band = own[in_sel[own] >= 0]
        if len(band):
            j = in_sel[band]
            dw, dc = correction(q, pos[band])
            tj = t[j][:, None]
            weights[band] = (1.0 - tj) * (wp[j] + dw) + tj * weights[band]
            curve[band] = (1.0 - tj[..., None]) * (cp[j] + dc) + tj[..., None] * curve[band]
    np.clip(weights, 0.0, 1.0, out=weights)
    blended[sel] = True
    blended |= np.any(weights != w0, axis=1)
    return weights, curve, blended, (off_w, off_c)
