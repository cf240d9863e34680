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
"""

from __future__ import annotations

import numpy as np

from ..hierarchy.welded import BLEND_RADII, blend_lengths
from ..tree import Branches
from .weights import branch_point_weights

__all__ = ["blend_welds", "blend_length"]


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
    weights[sel] = (1.0 - t) * wp + t * weights[sel]
    curve[sel] = (1.0 - t[..., None]) * cp + t[..., None] * curve[sel]
    blended[sel] = True
    return weights, curve, blended

