"""The numpy reference implementation of the wind animation (the oracle).

This follows ``docs/wind.md`` line by line; the WGSL and GLSL shaders are tested
against it.  Everything is vectorised over vertices.
"""

from __future__ import annotations

import numpy as np

from .params import WindParams

__all__ = ["decode_noise", "sample_noise", "quat_rotate", "decode_packed", "branch_displacement",
           "animate_bark", "animate_leaves", "rodrigues"]

X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])


def decode_noise(codes: np.ndarray) -> np.ndarray:
    """16-bit noise codes to values in [-1, 1].

    Parameters
    ----------
    codes : (s, s, c) uint16

    Returns
    -------
    (s, s, c) float64
    """
    return codes.astype(np.float64) / 65535.0 * 2.0 - 1.0


def sample_noise(noise: np.ndarray, u, v) -> np.ndarray:
    """Manual bilinear, wrapping lookup (row from v, column from u).

    Parameters
    ----------
    noise : (s, s, c) float
    u, v : (n,) float
        Texture coordinates in tiles (any real value; the texture repeats).

    Returns
    -------
    (n, c) float64
    """
    s = noise.shape[0]
    x = np.asarray(u, np.float64) * s - 0.5
    y = np.asarray(v, np.float64) * s - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    i0 = np.mod(x0.astype(np.int64), s)
    j0 = np.mod(y0.astype(np.int64), s)
    i1 = (i0 + 1) % s
    j1 = (j0 + 1) % s
    top = noise[j0, i0] * (1 - fx) + noise[j0, i1] * fx
    bot = noise[j1, i0] * (1 - fx) + noise[j1, i1] * fx
    return top * (1 - fy) + bot * fy


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ``v`` by unit quaternions ``q`` (x, y, z, w).

    Parameters
    ----------
    q : (n, 4) float
    v : (3,) or (n, 3) float

    Returns
    -------
    (n, 3) float64
    """
    qv = q[:, :3]
    w = q[:, 3:4]
    v = np.broadcast_to(v, qv.shape)
    t = 2.0 * np.cross(qv, v)
    return v + w * t + np.cross(qv, t)


def decode_packed(texel: np.ndarray):
    """Split packed texels ``q (1 + phase)`` into unit quaternions and phases.

    Parameters
    ----------
    texel : (n, 4) float

    Returns
    -------
    q : (n, 4) float64
    phase : (n,) float64
    """
    texel = np.asarray(texel, np.float64)
    m = np.linalg.norm(texel, axis=1)
    return texel / m[:, None], m - 1.0


def rodrigues(v: np.ndarray, axis: np.ndarray, theta: float) -> np.ndarray:
    """Rotate vectors ``v`` (n, 3) about the unit ``axis`` (3,) by ``theta`` radians."""
    c, s = np.cos(theta), np.sin(theta)
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis) * (1 - c)


def branch_displacement(weights, rows, packed, noise, params: WindParams, t: float,
                        levels: int = 4) -> np.ndarray:
    """Sum of the per-level branch sways (docs/wind.md, "Branch sway").

    Parameters
    ----------
    weights : (n, 4) float
    rows : (n, 4) int or float
        Branch-table row per level, -1 for none.
    packed : (r, 4) float
        Packed branch texels.
    noise : (s, s, 3) float
        Decoded noise values.
    params : WindParams
        Resolved parameters (absolute amplitudes).
    t : float
        Time in seconds.
    levels : int

    Returns
    -------
    (n, 3) float64
    """
    weights = np.asarray(weights, np.float64)
    rows = np.asarray(rows).astype(np.int64)
    n = len(weights)
    d = np.zeros((n, 3))
    if n == 0 or len(packed) == 0:
        return d
    wind = params.wind_vector
    q_all, phase_all = decode_packed(packed)
    for k in range(min(levels, 4)):
        r = rows[:, k]
        valid = r >= 0
        if not valid.any():
            continue
        idx = np.where(valid)[0]
        q = q_all[r[idx]]
        phase = phase_all[r[idx]]
        right = quat_rotate(q, X)
        up = quat_rotate(q, Y)
        nz = sample_noise(noise, t * params.speed[k] + phase, phase + 0.25 * k)
        f = params.amplitude[k] * params.strength * np.power(weights[idx, k], params.bend[k])
        a = nz[:, 0] + params.push * (right @ wind)
        b = nz[:, 1] + params.push * (up @ wind)
        d[idx] += f[:, None] * (a[:, None] * right + b[:, None] * up)
    return d


def animate_bark(positions, weights, rows, packed, noise, params: WindParams, t: float,
                 levels: int = 4) -> np.ndarray:
    """Animated bark positions at time ``t``.

    Returns
    -------
    (n, 3) float64
    """
    return np.asarray(positions, np.float64) + branch_displacement(
        weights, rows, packed, noise, params, t, levels)


def animate_leaves(positions, normals, weights, rows, pivot, packed, noise, params: WindParams,
                   t: float, levels: int = 4):
    """Animated leaf positions and normals at time ``t`` (docs/wind.md, "Leaves").

    Parameters
    ----------
    positions, normals : (n, 3) float
    weights, rows : (n, 4)
    pivot : (n, 4) float
        Petiole point (xyz) and leaf phase (w).

    Returns
    -------
    positions : (n, 3) float64
    normals : (n, 3) float64
    """
    positions = np.asarray(positions, np.float64)
    normals = np.asarray(normals, np.float64)
    pivot = np.asarray(pivot, np.float64)
    d = branch_displacement(weights, rows, packed, noise, params, t, levels)
    w = params.wind_vector
    p0 = pivot[:, :3]
    phi = pivot[:, 3]
    rel = positions - p0
    axis = np.cross(Y, w)
    axis = axis / np.linalg.norm(axis)
    theta = params.leaf_turn * params.strength
    rel_t = rodrigues(rel, axis, theta)
    n_t = rodrigues(normals, axis, theta)
    gs = params.gust_scale
    g = sample_noise(noise, (p0[:, 0] - w[0] * params.gust_speed * t) / gs,
                     (p0[:, 2] - w[2] * params.gust_speed * t) / gs)
    h = sample_noise(noise, t * params.flutter_speed + phi, phi + 0.5)
    e = params.gust * g + params.flutter * h
    side = np.cross(w, Y)
    mag = params.strength * np.linalg.norm(rel, axis=1)
    flutter = mag[:, None] * (e[:, 0:1] * w + e[:, 1:2] * Y + e[:, 2:3] * side)
    return p0 + rel_t + flutter + d, n_t
