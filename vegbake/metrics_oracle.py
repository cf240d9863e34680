"""The wind oracle as the metrics sample it: the times, the parameters at a strength, one
displacement of every trunk vertex, polyline lengths."""

from __future__ import annotations

import numpy as np

from .tree import Tree
from .wind import animate
from .wind.params import WindParams

__all__ = ["CHECK_TIMES", "oracle_params", "sampled_displacements", "group_motion",
           "motion_at", "blend_motion"]

#: Times (seconds) at which the wind metrics sample the oracle.
CHECK_TIMES = (0.0, 1.7, 3.3, 6.1, 9.4, 17.9)


def oracle_params(tree: Tree, strength: float = 3.0, params: WindParams | None = None):
    """Wind parameters for the oracle at ``strength``.

    Parameters
    ----------
    tree : Tree
        With wind data: its extension parameters (amplitudes, level lengths) are the base.
    strength : float
    params : WindParams, optional
        Artist parameters to use instead of the tree's (resolved for its height and level
        lengths).
    """
    import dataclasses

    ext = tree.wind.params
    if params is None:
        base = WindParams.from_extension(ext)
    else:
        base = params.resolved(tree.height, level_length=ext.get("levelLength"))
    return dataclasses.replace(base, strength=float(strength))


def _displace(tree: Tree, weights, rows, params: WindParams, t: float, curve=None):
    w = tree.wind
    noise = animate.decode_noise(w.noise) if w.noise.dtype == np.uint16 else w.noise
    return animate.branch_displacement(weights, rows, w.packed, noise, params, t, w.levels,
                                       curve)


def sampled_displacements(tree: Tree, *, strength: float = 3.0, times=CHECK_TIMES,
                          params: WindParams | None = None) -> dict:
    """The oracle's displacement of every trunk vertex at each sampled time, computed once.

    The wind metrics (:func:`vegbake.metrics_check.own_tear_gaps`, ``surface_stretch``,
    ``edge_change``, ``weld_gaps``) take it as ``displaced``, so that ``vegbake check``
    animates the tree once per time instead of once per metric and time.

    Returns
    -------
    dict
        ``{t: (n, 3) float64}`` for every ``t`` in ``times``.
    """
    w = tree.wind
    p = oracle_params(tree, strength, params)
    return {float(t): _displace(tree, w.weights, w.rows, p, t, w.curve) for t in times}


def _displace_at(tree: Tree, params: WindParams, t: float, displaced=None):
    """The trunk's displacement at ``t``: from ``displaced`` (:func:`sampled_displacements`
    at the same strength and parameters) when given, else computed."""
    if displaced is not None:
        return displaced[float(t)]
    w = tree.wind
    return _displace(tree, w.weights, w.rows, params, t, w.curve)


def _polyline_length(points):
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


def group_motion(rest, disp, group, n_groups):
    """Each vertex group's motion as an affine map: ``d(x) ~ a + M (x - c)``.

    The wind turns every cross-section with its tangent (docs/wind.md, "Cross-sections"), so a
    ring's vertices do not all move alike: the ring's surface at a point ``x`` moves by its
    mean displacement plus the turn of ``x``'s offset from the ring's centre.  ``M`` is the
    least-squares linear part over the group, of minimum norm: a ring in a plane gives no
    out-of-plane part, so a point off the ring's plane moves as its projection on the plane
    does (the rendered tube between two rings is their linear blend: its centre runs on the
    chord between the rings' centres).  For a ring that only translates ``M = 0`` and ``a``
    is the mean.

    Parameters
    ----------
    rest, disp : (m, 3) float
        Rest position and displacement of each group member.
    group : (m,) int
        Group of each member, in ``[0, n_groups)``.

    Returns
    -------
    c, a : (g, 3) float64
        Mean rest point and mean displacement.
    m : (g, 3, 3) float64
        NaN for a group whose points span less than a plane (no turn to fit).
    """
    rest = np.asarray(rest, np.float64)
    disp = np.asarray(disp, np.float64)
    group = np.asarray(group, np.int64)
    cnt = np.maximum(np.bincount(group, minlength=n_groups), 1)[:, None]
    c = np.stack([np.bincount(group, weights=rest[:, i], minlength=n_groups)
                  for i in range(3)], axis=-1) / cnt
    a = np.stack([np.bincount(group, weights=disp[:, i], minlength=n_groups)
                  for i in range(3)], axis=-1) / cnt
    x = rest - c[group]
    y = disp - a[group]
    sxx = np.zeros((n_groups, 3, 3))
    sxy = np.zeros((n_groups, 3, 3))
    np.add.at(sxx, group, x[:, :, None] * x[:, None, :])
    np.add.at(sxy, group, x[:, :, None] * y[:, None, :])
    # d = a + M x:  M^T = pinv(sum x x^T) sum x y^T
    ev, vec = np.linalg.eigh(sxx)
    keep = ev > 1e-6 * np.maximum(ev[:, -1:], 1e-300)
    inv = np.where(keep, 1.0 / np.where(keep, ev, 1.0), 0.0)
    pinv = np.einsum("gij,gj,gkj->gik", vec, inv, vec)
    m = np.swapaxes(pinv @ sxy, 1, 2)
    # a ring collapsed to a point or a line (a twig's closed tip) shows no turn: NaN, which
    # blend_motion replaces by its neighbour's
    m[keep.sum(axis=1) < 2] = np.nan
    return c, a, m


def motion_at(c, a, m, g, x):
    """The motion of :func:`group_motion` of groups ``g`` at points ``x``: (l, 3) float64."""
    g = np.asarray(g, np.int64)
    return a[g] + np.einsum("lij,lj->li", m[g], np.asarray(x, np.float64) - c[g])


def blend_motion(c, a, m, lo, hi, f, x):
    """The rendered surface's motion at points ``x`` between groups ``lo`` and ``hi`` of
    :func:`group_motion`, at blend ``f`` (0 at ``lo``): the GPU draws it as the linear blend of
    the two rings, so a point at offset ``o`` from the chord between their centres moves as
    the blend of each ring's motion at ``o``: ``lerp(a) + lerp(M) (x - lerp(c))``.  A collapsed
    ring (NaN ``M``) turns as the other one.

    Parameters
    ----------
    lo, hi : (l,) int
    f : (l,) or (l, 1) float
    x : (l, 3) float

    Returns
    -------
    (l, 3) float64
    """
    f = np.asarray(f, np.float64).reshape(-1, 1)
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    o = np.asarray(x, np.float64) - ((1 - f) * c[lo] + f * c[hi])
    m_lo, m_hi = m[lo], m[hi]
    # a collapsed ring (NaN) turns as its neighbour; two of them: a translation
    bad_lo = np.isnan(m_lo).any(axis=(1, 2))
    bad_hi = np.isnan(m_hi).any(axis=(1, 2))
    m_lo = np.where(bad_lo[:, None, None], np.where(bad_hi[:, None, None], 0.0, m_hi), m_lo)
    m_hi = np.where(bad_hi[:, None, None], m_lo, m_hi)
    return ((1 - f) * (a[lo] + np.einsum("lij,lj->li", m_lo, o))
            + f * (a[hi] + np.einsum("lij,lj->li", m_hi, o)))
