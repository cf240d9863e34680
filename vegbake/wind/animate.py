"""The numpy reference implementation of the wind animation (the oracle).

This follows ``docs/wind.md`` line by line; the WGSL and GLSL shaders are tested
against it.  Everything is vectorised over vertices.

The model (docs/wind.md):

* **Branch bend** -- each hierarchy level bends its branch like an inextensible rod: the
  tangent at arc length ``s`` turns by ``u(s) = beta w^(b-1)`` (w the vertex's weight, b the
  level's bend exponent) towards the sway direction, and a point moves to where the bent
  centre line puts it, ``s G(u)`` with ``G(u) = int_0^1 exp(i u x^(b-1)) dx`` (a power
  series).  Lengths along a straight branch are kept exactly; children ride on their
  parent's bent point (the same weights), so they never tear off.
* **Leaves** turn into the wind and flutter as *rotations* about axes through the petiole,
  which rides on its twig: rigid, so every edge length and the leaf's shape are kept.
* **Time** is wrapped to ``[0, period)`` in float64; the speeds are whole numbers of noise
  tiles per period (:meth:`WindParams.resolved`), so the motion is the same at ``t`` and
  ``t + k period``; the host hands the shaders each noise phase modulo one tile
  (:func:`clocks`), so float32 keeps its precision for days.
* **Motion vectors** are the same functions at ``t - dt``.
"""

from __future__ import annotations

from math import factorial

import numpy as np

from .params import WindParams, wrap_time

__all__ = ["decode_noise", "sample_noise", "quat_rotate", "decode_packed", "branch_displacement",
           "animate_bark", "animate_leaves", "rotate_by_vector", "rotate_delta", "leaf_delta", "bend_series",
           "leaf_rotation", "rod_bend", "rod_terms", "rod_displacement", "displacement_bound", "clocks", "BEND_TERMS", "BEND_LIMIT", "SQRT2", "SQRT3"]

X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])

#: Terms of the bend series G(u) (error < 5e-7 of the arc length for |u| <= BEND_LIMIT).
BEND_TERMS = 12
#: Largest tangent turn of a branch (radians): beta saturates smoothly towards it.
BEND_LIMIT = float(np.pi / 2)
SQRT2 = float(np.sqrt(2.0))
SQRT3 = float(np.sqrt(3.0))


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
    return texel / np.maximum(m, 1e-30)[:, None], m - 1.0


def _sinc(x):
    x = np.asarray(x, np.float64)
    return np.where(np.abs(x) < 1e-4, 1.0 - x * x / 6.0, np.sin(x) / np.where(x == 0, 1.0, x))


def rotate_delta(v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """How far ``v`` moves when rotated about ``omega / |omega|`` by ``|omega|`` radians.

    ``R v - v = sinc(th) (omega x v) + (sinc(th/2)^2 / 2) omega x (omega x v)``, th = |omega|:
    stable at omega = 0, and exactly 0 there.

    Parameters
    ----------
    v, omega : (n, 3) or (3,) float

    Returns
    -------
    (n, 3) float64
    """
    omega = np.asarray(omega, np.float64)
    v = np.asarray(v, np.float64)
    th = np.linalg.norm(omega, axis=-1)[..., None]
    a = _sinc(th)
    b = 0.5 * _sinc(0.5 * th) ** 2
    c1 = cross3(omega, v)
    return a * c1 + b * cross3(omega, c1)


def cross3(a, b):
    """``np.cross`` of 3-vectors (broadcast), to the bit: the same products and differences
    without its axis bookkeeping (3x faster on (n, 3) arrays; the stiffness limit calls the
    rotation 64 times a build)."""
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate_by_vector(v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Rotate ``v`` about ``omega / |omega|`` by ``|omega|`` radians (see :func:`rotate_delta`)."""
    return np.asarray(v, np.float64) + rotate_delta(v, omega)


def leaf_delta(v, turn, flutter):
    """The change of ``v`` under the turn, then the flutter rotation (as in the shaders)."""
    d1 = rotate_delta(v, turn)
    return d1 + rotate_delta(np.asarray(v, np.float64) + d1, flutter)


def bend_series(u, m: float, terms: int = BEND_TERMS):
    """``G(u) - 1`` as (real, imaginary), ``G(u) = int_0^1 exp(i u x^m) dx``.

    ``G(u) = sum_n (i u)^n / (n! (m n + 1))``: the end point of a unit-length rod whose
    tangent turns by ``u x^m`` at ``x`` (so ``m = 0`` is a rigid turn, ``m = 1`` a circular
    arc).  Evaluated as ``i u H(u)`` with ``H = sum_{n>=1} (i u)^(n-1) / (n! (m n + 1))`` by
    Horner's rule, so it is exactly 0 at ``u = 0`` (as in the shaders).

    Parameters
    ----------
    u : (n,) float
        Tangent turn at the point (radians).
    m : float
        Profile exponent, ``bend - 1`` (>= 0).

    Returns
    -------
    gx, gy : (n,) float64
        Real and imaginary part of ``G(u) - 1``.
    """
    u = np.asarray(u, np.float64)
    n = terms - 1
    hx = np.full_like(u, 1.0 / (factorial(n) * (m * n + 1.0)))
    hy = np.zeros_like(u)
    for n in range(terms - 2, 0, -1):
        c = 1.0 / (factorial(n) * (m * n + 1.0))
        hx, hy = c - hy * u, hx * u
    return -u * hy, u * hx


def clocks(params: WindParams, t: float):
    """The noise phases at time ``t``, as the host computes them for the shaders (float64).

    Each rate runs a whole number of noise tiles per period, so its phase is taken modulo one
    tile: ``fract(t_w f)`` with ``t_w = t mod period``.  The shaders only ever add these
    numbers in [0, 1) to per-branch phases, so float32 keeps full precision however long the
    program runs.

    Returns
    -------
    level : (4,) float64
        ``fract(t_w speed_k)``.
    flutter : float
        ``fract(t_w flutter_speed)``.
    gust : float
        ``fract(t_w gust_speed / gust_scale)``.
    """
    tw = float(wrap_time(t, params.period))
    level = np.mod(tw * np.asarray(params.speed, np.float64), 1.0)
    return (level, float(np.mod(tw * params.flutter_speed, 1.0)),
            float(np.mod(tw * params.gust_speed / params.gust_scale, 1.0)))


def _level_length(params: WindParams):
    if params.level_length is None:
        raise ValueError("params.level_length is unset: take the parameters from the wind "
                         "stage (WindParams.from_extension) or pass resolved(h, level_length)")
    return np.asarray(params.level_length, np.float64)


def branch_displacement(weights, rows, packed, noise, params: WindParams, t: float,
                        levels: int = 4, curve=None) -> np.ndarray:
    """The per-level branch bends, composed from the outermost level in (docs/wind.md,
    "Branch bend", "Curved branches", "Cross-sections"): ``D <- D_k + R_k D`` with ``R_k`` the
    rotation by the level's tangent turn at the vertex.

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
        Resolved parameters (absolute amplitudes, ``level_length`` set).
    t : float
        Time in seconds (wrapped to ``[0, period)`` here).
    levels : int
    curve : (n, 4, 3) float, optional
        Curve offset per level (:mod:`vegbake.wind.curve`); None: straight branches.

    Returns
    -------
    (n, 3) float64
    """
    weights = np.asarray(weights, np.float64)
    rows = np.asarray(rows).astype(np.int64)
    if curve is not None:
        curve = np.asarray(curve, np.float64).reshape(len(weights), 4, 3)
    n = len(weights)
    d = np.zeros((n, 3))
    if n == 0 or len(packed) == 0:
        return d
    level_length = _level_length(params)
    clock, _, _ = clocks(params, t)
    wind = params.wind_vector
    q_all, phase_all = decode_packed(packed)
    # from the outermost level in: each level turns what the levels above it moved
    # (forward kinematics, docs/wind.md "Cross-sections")
    for k in reversed(range(min(levels, 4))):
        r = rows[:, k]
        valid = r >= 0
        if not valid.any():
            continue
        idx = np.where(valid)[0]
        q = q_all[r[idx]]
        phase = phase_all[r[idx]]
        right = quat_rotate(q, X)
        up = quat_rotate(q, Y)
        axis = np.cross(right, up)
        nz = sample_noise(noise, clock[k] + phase, phase + 0.25 * k)
        a = nz[:, 0] + params.push * (right @ wind)
        b = nz[:, 1] + params.push * (up @ wind)
        sway = params.amplitude[k] * params.strength * (a[:, None] * right + b[:, None] * up)
        mag = np.linalg.norm(sway, axis=1)
        toward = sway / np.maximum(mag, 1e-30)[:, None]
        sk, gx, gy, u = rod_terms(weights[idx, k], level_length[k], params.bend[k], mag)
        dk = rod_displacement(sk, gx, gy, u, axis, toward, None if curve is None else curve[idx, k])
        turn = u[:, None] * cross3(axis, toward)
        d[idx] = dk + d[idx] + rotate_delta(d[idx], turn)
    return d


def rod_bend(w, length: float, bend: float, mag, axis, toward, curve=None) -> np.ndarray:
    """Displacement of points at weight ``w`` of a level whose branches bend like rods.

    ``beta = (pi/2) tanh(b |v| / L / (pi/2))``, ``u = beta w^(b-1)``, and the point at arc
    length ``s = w L`` moves by ``s ((G(u) - 1).x axis + (G(u) - 1).y toward)``
    (docs/wind.md, "Branch bend"), plus ``(R(u) - I) C`` for a curve offset ``C``: the
    rotation by ``u`` about ``axis x toward`` (docs/wind.md, "Curved branches").

    Parameters
    ----------
    w : (n,) float
        The level's weight of each point.
    length : float
        The level's weight normaliser L (metres).
    bend : float
        The level's bend exponent b.
    mag : (n,) float
        Sway magnitude ``|v|`` (metres).
    axis, toward : (n, 3) float
        The branch's bend axis and the unit sway direction.
    curve : (n, 3) float, optional
        The points' curve offsets at this level.

    Returns
    -------
    (n, 3) float64
    """
    return rod_displacement(*rod_terms(w, length, bend, mag), axis, toward, curve)


def rod_terms(w, length: float, bend: float, mag):
    """The direction-free part of :func:`rod_bend`: arc length and ``G(u) - 1`` per point.

    Returns
    -------
    s, gx, gy, u : (n,) float64
        For :func:`rod_displacement` (which applies them to a bend axis and sway direction);
        ``u`` is the tangent's turn at each point.
    """
    w = np.asarray(w, np.float64)
    length = max(float(length), 1e-9)
    beta = BEND_LIMIT * np.tanh(bend * np.asarray(mag, np.float64) / length / BEND_LIMIT)
    s = w * length
    u = np.where(w > 0, beta * np.power(np.maximum(w, 1e-30), bend - 1.0), 0.0)
    gx, gy = bend_series(u, bend - 1.0)
    return s, gx, gy, u


def rod_displacement(s, gx, gy, u, axis, toward, curve=None):
    """``s ((G - 1).x axis + (G - 1).y toward)`` (+ ``(R(u) - I) C``): :func:`rod_bend` from
    :func:`rod_terms`."""
    d = s[:, None] * (gx[:, None] * axis + gy[:, None] * toward)
    if curve is not None:
        d = d + rotate_delta(curve, u[:, None] * cross3(axis, toward))
    return d


def animate_bark(positions, weights, rows, packed, noise, params: WindParams, t: float,
                 levels: int = 4, curve=None) -> np.ndarray:
    """Animated bark positions at time ``t`` (bark normals are left unchanged).

    Returns
    -------
    (n, 3) float64
    """
    return np.asarray(positions, np.float64) + branch_displacement(
        weights, rows, packed, noise, params, t, levels, curve)


def leaf_rotation(pivot, noise, params: WindParams, t: float):
    """The two rotation vectors of each leaf vertex: the turn, then the flutter.

    Parameters
    ----------
    pivot : (n, 4) float
        Petiole point (xyz) and leaf phase (w).

    Returns
    -------
    turn : (3,) float64
        ``leaf_turn s`` about ``normalize(Y x W)`` (the same for every leaf).
    flutter : (n, 3) float64
        ``s (e.x W + e.y Y + e.z (W x Y))`` with ``e = G g + F h``: rolling gusts ``g`` and
        the leaf's own flutter ``h``.
    """
    pivot = np.asarray(pivot, np.float64)
    w = params.wind_vector
    _, c_flutter, c_gust = clocks(params, t)
    p0 = pivot[:, :3]
    phi = pivot[:, 3]
    axis = np.cross(Y, w)
    axis = axis / np.linalg.norm(axis)
    turn = params.leaf_turn * params.strength * axis
    side = np.cross(w, Y)
    gs = params.gust_scale
    g = sample_noise(noise, (p0 @ w) / gs - c_gust, (p0 @ side) / gs)
    h = sample_noise(noise, c_flutter + phi, phi + 0.5)
    e = params.gust * g + params.flutter * h
    flutter = params.strength * (e[:, 0:1] * w + e[:, 1:2] * Y + e[:, 2:3] * side)
    return turn, flutter


def animate_leaves(positions, normals, weights, rows, pivot, packed, noise, params: WindParams,
                   t: float, levels: int = 4, curve=None):
    """Animated leaf positions and normals at time ``t`` (docs/wind.md, "Leaves").

    ``p' = p0 + D + Q (p - p0)``, ``n' = Q n`` with ``Q = flutter o turn``, rotations about
    axes through the petiole ``p0``; ``D`` is the bend of the twig point the leaf hangs from.
    Tangents rotate like normals (pass them as ``normals``).

    Parameters
    ----------
    positions, normals : (n, 3) float
    weights, rows : (n, 4)
    pivot : (n, 4) float
        Petiole point (xyz) and leaf phase (w).
    curve : (n, 4, 3) float, optional
        Curve offsets of the twig point the leaf hangs from.

    Returns
    -------
    positions : (n, 3) float64
    normals : (n, 3) float64
    """
    positions = np.asarray(positions, np.float64)
    normals = np.asarray(normals, np.float64)
    pivot = np.asarray(pivot, np.float64)
    d = branch_displacement(weights, rows, packed, noise, params, t, levels, curve)
    turn, flutter = leaf_rotation(pivot, noise, params, t)
    p0 = pivot[:, :3]
    return (positions + d + leaf_delta(positions - p0, turn, flutter),
            normals + leaf_delta(normals, turn, flutter))


def displacement_bound(weights, rows, params: WindParams, levels: int = 4, rel=None,
                       curve=None):
    """Largest wind displacement of each vertex at strength 1, for any time and direction.

    The bend of level k moves a point by at most ``|sway| w^b <= A_k (sqrt 2 + P) w^b``
    (a rod's end moves no further than its tangent turn times its length allows, and the
    noise is in [-1, 1]); a curve offset ``C`` adds at most ``u |C|`` with
    ``u <= b_k A_k (sqrt 2 + P) w^(b-1) / L_k``; a leaf's rotations add at most
    ``|p - p0| (leaf_turn + sqrt 3 (G + F))``.  Everything scales at most linearly with the
    strength, so ``s`` times this bounds the displacement at strength ``s``.

    Parameters
    ----------
    weights, rows : (n, 4)
    params : WindParams
        Resolved (absolute amplitudes); the strength is ignored.
    rel : (n,) float, optional
        Distance of each leaf vertex from its petiole (leaves only).
    curve : (n, 4, 3) float, optional
        Curve offsets per level.

    Returns
    -------
    (n,) float64
    """
    weights = np.asarray(weights, np.float64)
    rows = np.asarray(rows)
    out = np.zeros(len(weights))
    for k in range(min(levels, 4)):
        w = np.where(rows[:, k] >= 0, weights[:, k], 0.0)
        wb = np.where(w > 0, np.power(np.maximum(w, 1e-30), params.bend[k]), 0.0)
        out += params.amplitude[k] * (SQRT2 + params.push) * wb
        if curve is not None:
            c = np.linalg.norm(np.asarray(curve, np.float64).reshape(len(w), 4, 3)[:, k], axis=1)
            wm = np.where(w > 0, np.power(np.maximum(w, 1e-30), params.bend[k] - 1.0), 0.0)
            length = max(float(_level_length(params)[k]), 1e-9)
            out += (params.amplitude[k] * (SQRT2 + params.push) * params.bend[k] / length
                    * wm * c)
    if rel is not None:
        out += np.asarray(rel, np.float64) * (params.leaf_turn
                                              + SQRT3 * (params.gust + params.flutter))
    return out
