"""The wind oracle as the metrics sample it: the times, the parameters at a strength, one
displacement of every trunk vertex, polyline lengths."""

from __future__ import annotations

import numpy as np

from .tree import Tree
from .wind import animate
from .wind.params import WindParams

__all__ = ["CHECK_TIMES", "oracle_params", "sampled_displacements"]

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
