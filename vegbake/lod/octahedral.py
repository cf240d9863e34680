"""Hemi-octahedral view maps: the directions an impostor's views are taken from.

A direction ``d`` of the upper hemisphere (``d.y >= 0``, y up) maps to a point of the square
``[-1, 1]^2``: ``p = (d.x, d.z) / (|d.x| + |d.y| + |d.z|)`` (the octahedron's upper half
unfolded onto the plane ``y = 0``), turned 45 degrees, ``q = (p.x + p.z, p.x - p.z)``, so that
the whole square is used: its centre is straight up, its border the horizon
(Praun and Hoppe, "Spherical parametrization and remeshing", SIGGRAPH 2003; for impostors
R. Brucks, "Octahedral impostors", shaderbits.com 2018).  An ``n x n`` grid of views sits on
the grid *vertices* ``q = -1 + 2 i / (n - 1)``, so the horizon views (where trees are seen
from) are among them.  At draw time the direction to the camera falls in one grid cell; the
cell is cut along its diagonal and the three views at the corners of the half it falls in are
blended with their barycentric weights (``nearest3``), the same in ``impostor.wgsl`` and
``js/three/vegbake-three.js``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["encode", "decode", "view_directions", "view_basis", "nearest3", "grid_position"]


def encode(d: np.ndarray) -> np.ndarray:
    """Directions (..., 3) -> points (..., 2) of ``[-1, 1]^2``; the lower hemisphere is
    folded onto the horizon (``d.y`` clamped to 0)."""
    d = np.asarray(d, np.float64)
    x, y, z = d[..., 0], np.maximum(d[..., 1], 0.0), d[..., 2]
    s = np.abs(x) + y + np.abs(z)
    s = np.where(s > 0, s, 1.0)
    px, pz = x / s, z / s
    return np.stack([px + pz, px - pz], axis=-1)


def decode(q: np.ndarray) -> np.ndarray:
    """Points (..., 2) of ``[-1, 1]^2`` -> unit directions (..., 3) of the upper hemisphere."""
    q = np.asarray(q, np.float64)
    px = (q[..., 0] + q[..., 1]) / 2
    pz = (q[..., 0] - q[..., 1]) / 2
    y = 1.0 - np.abs(px) - np.abs(pz)
    d = np.stack([px, np.maximum(y, 0.0), pz], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def view_directions(n: int) -> np.ndarray:
    """(n, n, 3): direction of view (column i, row j), from the tree towards its camera."""
    g = -1.0 + 2.0 * np.arange(n) / (n - 1)
    qi, qj = np.meshgrid(g, g, indexing="xy")           # [row j, column i]
    return decode(np.stack([qi, qj], axis=-1))


def view_basis(d: np.ndarray):
    """(right, up) of the view looking along ``-d`` (the renderer's ``look_at``: world up
    +Y, or +Z when the view is within 2.6 degrees of vertical), each (..., 3)."""
    d = np.asarray(d, np.float64)
    f = -d
    up = np.zeros_like(d)
    vertical = np.abs(f[..., 1]) > 0.999
    up[..., 1] = np.where(vertical, 0.0, 1.0)
    up[..., 2] = np.where(vertical, 1.0, 0.0)
    s = np.cross(f, up)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    u = np.cross(s, f)
    return s, u


def grid_position(d: np.ndarray, n: int) -> np.ndarray:
    """(..., 2) position of direction ``d`` in grid units (column, row), in [0, n - 1]."""
    return (encode(d) * 0.5 + 0.5) * (n - 1)


def nearest3(d: np.ndarray, n: int):
    """The three views blended for direction ``d`` (3,): ((3, 2) int (column, row), (3,) weights
    summing to 1)."""
    g = grid_position(np.asarray(d, np.float64), n)
    cell = np.clip(np.floor(g), 0, n - 2)
    f = g - cell
    c = cell.astype(np.int64)
    if f[0] + f[1] < 1.0:
        corners = np.array([[0, 0], [1, 0], [0, 1]])
        w = np.array([1.0 - f[0] - f[1], f[0], f[1]])
    else:
        corners = np.array([[1, 1], [1, 0], [0, 1]])
        w = np.array([f[0] + f[1] - 1.0, 1.0 - f[1], 1.0 - f[0]])
    return c[None, :] + corners, w
