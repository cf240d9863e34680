"""The largest sway of a tree's bark (metres), from the numpy wind oracle: a level, or the
impostor, is written static where this is under half a pixel at its switch height."""

from __future__ import annotations

import numpy as np

from ..tree import Tree

__all__ = ["max_sway"]


def max_sway(tree: Tree, source: np.ndarray | None = None, times: int = 24) -> float:
    """Largest branch displacement (metres) of the bark over ``times`` samples of 10 s."""
    from ..wind.animate import branch_displacement, decode_noise
    from ..wind.params import WindParams

    wd = tree.wind
    if wd is None or not len(wd.packed):
        return 0.0
    params = WindParams.from_extension(wd.params)
    noise = decode_noise(wd.noise)
    sel = np.arange(len(wd.weights)) if source is None else source
    # the tips move most: the 2 % of vertices with the largest summed weight bound the rest
    w = wd.weights[sel]
    top = sel[np.argsort(-w.sum(axis=1))[: max(64, len(sel) // 50)]]
    best = 0.0
    for t in np.linspace(0.0, 10.0, times):
        d = branch_displacement(wd.weights[top], wd.rows[top], wd.packed, noise, params, float(t),
                                wd.levels, None if wd.curve is None else wd.curve[top])
        best = max(best, float(np.linalg.norm(d, axis=1).max()) if len(d) else 0.0)
    return best
