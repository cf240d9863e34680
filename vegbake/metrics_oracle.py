"""The wind oracle as the metrics sample it: the times, the parameters at a strength, one
displacement of every trunk vertex, polyline lengths."""

from __future__ import annotations

import numpy as np

from .tree import Tree
from .wind import animate
from .wind.params import WindParams

__all__ = ["CHECK_TIMES", "oracle_params"]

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


def _polyline_length(points):
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)
