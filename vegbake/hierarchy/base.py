"""Where a tree stands: the height of its base, past branches that hang below it.

A weeping tree's branches hang down past its own base (Sapling's weeping_willow seed 1: a
branch tip 1.89 m below the foot of the trunk, which no generator clips to a ground), so the
lowest bark point is not the base: taken as the base, it made that hanging branch the stem and
the trunk its child, and ``vegbake check`` would call the trunk a floating root.  A stem stands
on its thick end; a hanging branch points its thin tip down.  So when the lowest branch end is
a thin end, the base is the lowest branch end that is its branch's thicker end.
"""

from __future__ import annotations

import numpy as np

__all__ = ["base_height"]


def base_height(end_y: np.ndarray, end_r: np.ndarray, lowest_y: float) -> float:
    """Height of the tree's base.

    Parameters
    ----------
    end_y : (b, 2) float
        Height of both ends of every branch (skeleton ends).
    end_r : (b, 2) float
        Radius of the branch at those ends.
    lowest_y : float
        Height of the lowest bark point.

    Returns
    -------
    float
        ``lowest_y``, unless the lowest branch end is thinner than its branch's other end (a
        hanging tip): then the lowest end that is its branch's thicker one.
    """
    end_y = np.asarray(end_y, float)
    end_r = np.asarray(end_r, float)
    if not len(end_y):
        return float(lowest_y)
    low = np.argmin(end_y, axis=1)
    rows = np.arange(len(end_y))
    low_y = end_y[rows, low]
    thick_low = end_r[rows, low] >= end_r[rows, 1 - low]
    j = int(np.argmin(low_y))
    if thick_low[j] or not thick_low.any():
        return float(lowest_y)
    return float(max(lowest_y, low_y[thick_low].min()))
