"""Branch frames (up, right), quaternions and the packed branch texel (paper §5.1.2)."""

from __future__ import annotations

import numpy as np

__all__ = ["branch_frames", "matrix_to_quaternion", "pack_rows", "bend_axes"]


def bend_axes(skeleton, skeleton_s, root, offset, exponent):
    """The axis each logical branch bends about: its tangent averaged with the bend's weight.

    The bend (docs/wind.md) keeps lengths exactly along a straight line; along a curved
    branch the length changes, to first order, by the integral of (tangent - axis) . (the
    tangent's turn).  The turn grows like ``s^exponent``, so the axis that cancels the first
    order is ``normalize(int t(s) s^exponent ds)`` over the whole continuation chain.

    Parameters
    ----------
    skeleton : (b, k, 3) float
    skeleton_s : (b, k) float
    root : (b,) int
        Chain root of each branch.
    offset : (b,) float
        Arc length of the chain before each branch.
    exponent : (b,) float
        ``bend - 1`` of each branch's level.

    Returns
    -------
    (b, 3) float64
        Unit axis per branch (the chain root's row holds its chain's); a chain of zero
        length gets +Y.
    """
    seg = np.diff(np.asarray(skeleton, np.float64), axis=1)
    mid = np.asarray(offset, np.float64)[:, None] + 0.5 * (skeleton_s[:, 1:] + skeleton_s[:, :-1])
    scale = max(float(mid.max(initial=0.0)), 1e-30)       # one scale: chains stay consistent
    wgt = np.power(np.maximum(mid / scale, 0.0), np.asarray(exponent, np.float64)[:, None])
    v = (seg * wgt[..., None]).sum(axis=1)
    size = (np.linalg.norm(seg, axis=2) * wgt).sum(axis=1)
    acc = np.zeros_like(v)
    np.add.at(acc, root, v)
    tot = np.zeros(len(v))
    np.add.at(tot, root, size)
    acc, tot = acc[root], tot[root]
    n = np.linalg.norm(acc, axis=1)
    ok = n > 1e-9 * np.maximum(tot, 1e-300)
    return np.where(ok[:, None], acc / np.maximum(n, 1e-300)[:, None], [0.0, 1.0, 0.0])


def branch_frames(axis: np.ndarray):
    """Orthonormal up/right vectors perpendicular to each branch axis.

    ``up`` is world +Y made perpendicular to the axis; for near-vertical branches
    (|axis.y| > 0.95) world +X is used instead.  ``right = up x axis``, so
    (right, up, axis) is right handed like (X, Y, Z).

    Parameters
    ----------
    axis : (r, 3) float
        Unit axes.

    Returns
    -------
    up, right : (r, 3) float64
    """
    axis = np.asarray(axis, np.float64)
    ref = np.where((np.abs(axis[:, 1]) > 0.95)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    up = ref - np.einsum("ij,ij->i", ref, axis)[:, None] * axis
    up /= np.linalg.norm(up, axis=1)[:, None]
    right = np.cross(up, axis)
    right /= np.linalg.norm(right, axis=1)[:, None]
    return up, right


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (Shepperd's method), w >= 0.

    Parameters
    ----------
    m : (r, 3, 3) float
        Rotation matrices (columns are the images of X, Y, Z).

    Returns
    -------
    (r, 4) float64
    """
    m = np.asarray(m, np.float64)
    t = np.trace(m, axis1=1, axis2=2)
    q = np.zeros((len(m), 4))
    d = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    case = np.where(t > d.max(axis=1), 3, d.argmax(axis=1))
    # w largest
    s = np.sqrt(np.maximum(1.0 + t, 1e-30)) * 2
    c = case == 3
    q[c] = np.stack([(m[c, 2, 1] - m[c, 1, 2]) / s[c], (m[c, 0, 2] - m[c, 2, 0]) / s[c],
                     (m[c, 1, 0] - m[c, 0, 1]) / s[c], 0.25 * s[c]], axis=1)
    for i, (j, k) in enumerate([(1, 2), (2, 0), (0, 1)]):
        c = case == i
        s = np.sqrt(np.maximum(1.0 + m[c, i, i] - m[c, j, j] - m[c, k, k], 1e-30)) * 2
        qi = np.zeros((c.sum(), 4))
        qi[:, i] = 0.25 * s
        qi[:, j] = (m[c, j, i] + m[c, i, j]) / s
        qi[:, k] = (m[c, k, i] + m[c, i, k]) / s
        qi[:, 3] = (m[c, k, j] - m[c, j, k]) / s
        q[c] = qi
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1)[:, None]


def pack_rows(axis, up, right, phase, base, length, level):
    """The packed texel and the 64-byte branch record per data row.

    Parameters
    ----------
    axis, up, right : (r, 3) float
    phase : (r,) float in [0, 1)
    base : (r, 3) float
    length : (r,) float
    level : (r,) int

    Returns
    -------
    packed : (r, 4) float32
        ``q (1 + phase)`` (docs/wind.md).
    table : (r, 16) float32
        ``[packed, base.xyz, length, up.xyz, phase, right.xyz, level]``.
    """
    m = np.stack([right, up, axis], axis=2)
    q = matrix_to_quaternion(m)
    packed = (q * (1.0 + np.asarray(phase, np.float64))[:, None]).astype(np.float32)
    table = np.concatenate([packed, base, length[:, None], up, phase[:, None], right,
                            np.asarray(level, np.float64)[:, None]], axis=1).astype(np.float32)
    return packed, table
