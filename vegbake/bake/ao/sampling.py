"""Per-point sample sets on the unit square and their map to cosine-weighted hemispheres.

Every point gets its own randomisation of one base set (a Cranley-Patterson
shift, or an Owen scramble for Sobol), so neighbouring points' errors are
independent while each point keeps the low discrepancy of the set.  Which set
gives the lowest error per ray was measured (docs/accuracy.md): the Fibonacci
lattice.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ...errors import OptionsError

__all__ = ["SAMPLING_METHODS", "unit_square_samples", "fibonacci_lattice", "sobol_2d", "owen_scramble",
           "blue_noise", "orthonormal_basis", "cosine_hemisphere", "SHIFTED_METHODS", "base_set",
           "hemisphere_directions"]

STAGE = "ao"

#: Sample sets for the unit square, mapped to the hemisphere by :func:`cosine_hemisphere`.
#:
#: * "lattice": the Fibonacci lattice ``((i + 1/2) / n, frac(i / phi))`` shifted per point;
#: * "sobol-owen": the first ``n`` points of the 2-D Sobol sequence, Owen-scrambled per point
#:   (hash-based nested uniform scrambling, Burley 2020);
#: * "blue-noise": a best-candidate (Mitchell) blue-noise set of ``n`` points on the torus,
#:   shifted per point;
#: * "sobol"/"halton": the unscrambled sequences shifted per point (Cranley-Patterson);
#: * "stratified": a jittered grid per point; "random": plain Monte Carlo.
SAMPLING_METHODS = ("lattice", "sobol-owen", "blue-noise", "sobol", "halton", "stratified", "random")

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0  # 1 / phi


def invalid_sampling(method) -> OptionsError:
    return OptionsError(f"sampling {method!r} is invalid, it must be one of "
                        + ", ".join(repr(m) for m in SAMPLING_METHODS), stage=STAGE)


def fibonacci_lattice(n: int) -> np.ndarray:
    """The ``n``-point Fibonacci lattice ``((i + 1/2) / n, frac(i / phi))``, (n, 2) float64."""
    i = np.arange(n, dtype=np.float64)
    return np.stack([(i + 0.5) / n, np.mod(i * _GOLDEN, 1.0)], axis=1)


def _radical_inverse(i: np.ndarray, base: int) -> np.ndarray:
    """Van der Corput radical inverse of non-negative integers in ``base``."""
    i = i.astype(np.int64).copy()
    out = np.zeros(len(i))
    scale = 1.0 / base
    while np.any(i):
        i, digit = np.divmod(i, base)
        out += digit * scale
        scale /= base
    return out


def _sobol_bits(n: int) -> np.ndarray:
    """First ``n`` points of the 2-D Sobol sequence as 32-bit integers, (n, 2) uint32."""
    bits = 32
    v0 = np.array([1 << (bits - 1 - k) for k in range(bits)], dtype=np.uint64)
    v1 = np.empty(bits, dtype=np.uint64)
    v1[0] = 1 << (bits - 1)
    for k in range(1, bits):
        v1[k] = v1[k - 1] ^ (v1[k - 1] >> np.uint64(1))
    i = np.arange(n, dtype=np.uint64)
    x = np.zeros((n, 2), dtype=np.uint64)
    for k in range(max(1, int(n).bit_length())):
        on = ((i >> np.uint64(k)) & np.uint64(1)).astype(bool)
        x[on, 0] ^= v0[k]
        x[on, 1] ^= v1[k]
    return x.astype(np.uint32)


def sobol_2d(n: int) -> np.ndarray:
    """First ``n`` points of the unscrambled 2-D Sobol sequence, (n, 2) float64.

    Dimension 0 is the base-2 radical inverse; dimension 1 uses the direction
    numbers of the primitive polynomial ``x + 1``.  Natural order: for ``n`` a
    power of two the same point set as ``scipy.stats.qmc.Sobol(2, scramble=False)``.
    """
    return _sobol_bits(n).astype(np.float64) / 2.0 ** 32


def _reverse_bits(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint32)
    x = ((x >> np.uint32(1)) & np.uint32(0x55555555)) | ((x & np.uint32(0x55555555)) << np.uint32(1))
    x = ((x >> np.uint32(2)) & np.uint32(0x33333333)) | ((x & np.uint32(0x33333333)) << np.uint32(2))
    x = ((x >> np.uint32(4)) & np.uint32(0x0F0F0F0F)) | ((x & np.uint32(0x0F0F0F0F)) << np.uint32(4))
    x = ((x >> np.uint32(8)) & np.uint32(0x00FF00FF)) | ((x & np.uint32(0x00FF00FF)) << np.uint32(8))
    return (x >> np.uint32(16)) | (x << np.uint32(16))


def owen_scramble(x: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Hash-based nested uniform (Owen) scrambling of 32-bit fixed-point values.

    Burley 2020, "Practical Hash-based Owen Scrambling" (JCGT 9(4)), with its
    improved Laine-Karras permutation: reverse the bits, hash so that each bit
    flips depending only on the bits above it, reverse back.

    Parameters
    ----------
    x : (..., k) uint32
    seed : (..., 1) or broadcastable uint32
        One scramble per seed.

    Returns
    -------
    (..., k) uint32
    """
    with np.errstate(over="ignore"):
        y = _reverse_bits(x)
        y = y ^ (y * np.uint32(0x3D20ADEA))
        y = y + np.asarray(seed, dtype=np.uint32)
        y = y * ((np.asarray(seed, dtype=np.uint32) >> np.uint32(16)) | np.uint32(1))
        y = y ^ (y * np.uint32(0x05526C56))
        y = y ^ (y * np.uint32(0x53A22864))
        return _reverse_bits(y)


@lru_cache(maxsize=16)
def blue_noise(n: int) -> np.ndarray:
    """A best-candidate blue-noise set of ``n`` points on the unit torus, (n, 2) float64.

    Mitchell's best-candidate algorithm over a fixed pool of ``8 n`` uniform
    candidates (fixed seed: the same set in every run): each new point is the
    candidate farthest (toroidally) from the points placed so far.  Keeping
    every candidate's distance to the placed set makes a step one O(pool)
    update, O(n^2) in all: about 0.1 s for 256 points, seconds for 4096 (built
    once per process and size).
    """
    rng = np.random.default_rng(0x5EED)
    pool = rng.random((8 * max(n, 1), 2)).astype(np.float32)
    pool64 = pool.astype(np.float64)
    nearest = np.full(len(pool), np.inf, np.float32)
    pts = np.empty((n, 2))
    k = 0
    for i in range(n):
        pts[i] = pool64[k]
        d = np.abs(pool - pool[k])
        d = np.minimum(d, np.float32(1.0) - d)
        np.minimum(nearest, (d * d).sum(axis=1), out=nearest)
        k = int(np.argmax(nearest))
    pts.setflags(write=False)
    return pts


def _largest_divisor_at_most(n: int, k: int) -> int:
    for a in range(max(k, 1), 0, -1):
        if n % a == 0:
            return a
    return 1


def _low_discrepancy(method: str, n: int) -> np.ndarray:
    """First ``n`` points of the unscrambled 2-D Sobol or Halton (bases 2, 3) sequence."""
    if method == "sobol":
        return sobol_2d(n)
    i = np.arange(n)
    return np.stack([_radical_inverse(i, 2), _radical_inverse(i, 3)], axis=1)


#: Methods that shift one base set per point (Cranley-Patterson): :func:`hemisphere_directions`
#: turns the shift of ``u1`` into a rotation of the point's tangent frame.
SHIFTED_METHODS = ("lattice", "blue-noise", "sobol", "halton")


def base_set(method: str, n: int) -> np.ndarray:
    """The unshifted ``n``-point set of a method of :data:`SHIFTED_METHODS`, (n, 2) float64."""
    if method == "lattice":
        return fibonacci_lattice(n)
    if method == "blue-noise":
        return blue_noise(n)
    if method in ("sobol", "halton"):
        return _low_discrepancy(method, n)
    raise invalid_sampling(method)


@lru_cache(maxsize=8)
def _base_trig(method: str, n: int):
    base = base_set(method, n)
    phi = 2.0 * np.pi * base[:, 1]
    out = (base[:, 0].astype(np.float32), np.cos(phi).astype(np.float32), np.sin(phi).astype(np.float32))
    for a in out:
        a.setflags(write=False)
    return out


def hemisphere_directions(axes: np.ndarray, rays: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """Cosine-weighted ray directions, ``rays`` per axis, each point's set randomised on its own.

    The same directions as ``cosine_hemisphere(unit_square_samples(...))`` in
    distribution.  For the shifted sets (:data:`SHIFTED_METHODS`) it is faster:
    a shift ``s1`` of ``u1`` adds ``2 pi s1`` to every azimuth, which is a rotation
    of the point's tangent frame, so the cosines and sines of the base set's
    azimuths are computed once per ray count instead of once per ray.

    Parameters
    ----------
    axes : (p, 3) float
        Unit hemisphere axes.
    rays : int
    method : str
        One of :data:`SAMPLING_METHODS`.
    rng : numpy.random.Generator
        Draws each point's shift (or scramble, jitter).

    Returns
    -------
    (p * rays, 3) float32
        Point-major: the rays of point ``i`` are rows ``i * rays ... (i + 1) * rays - 1``.
    """
    axes = np.asarray(axes, dtype=np.float64)
    p = len(axes)
    if method not in SHIFTED_METHODS:
        u = unit_square_samples(p, rays, method, rng, dtype=np.float32)
        return cosine_hemisphere(u, axes).reshape(-1, 3)
    u0, cb, sb = _base_trig(method, int(rays))
    shift = rng.random((p, 2))
    t, bt = orthonormal_basis(axes)
    ang = 2.0 * np.pi * shift[:, 1:2]
    ca, sa = np.cos(ang), np.sin(ang)
    t, bt = (ca * t + sa * bt).astype(np.float32), (ca * bt - sa * t).astype(np.float32)
    n = axes.astype(np.float32)
    v = u0[None, :] + shift[:, :1].astype(np.float32)  # (p, rays): frac(base + shift)
    v -= np.floor(v)
    np.minimum(v, np.float32(1.0 - 2.0 ** -24), out=v)
    cos_t = np.float32(1.0) - v
    np.sqrt(cos_t, out=cos_t)
    np.sqrt(v, out=v)  # sin(theta)
    lx = v * cb
    ly = v * sb
    out = np.empty((p, int(rays), 3), np.float32)
    for c in range(3):
        np.multiply(lx, t[:, c:c + 1], out=out[..., c])
        out[..., c] += ly * bt[:, c:c + 1]
        out[..., c] += cos_t * n[:, c:c + 1]
    return out.reshape(-1, 3)


def unit_square_samples(n_points: int, rays: int, method: str, rng: np.random.Generator, *,
                        dtype=np.float64) -> np.ndarray:
    """Per-point sample sets on the unit square.

    Parameters
    ----------
    n_points : int
    rays : int
        Samples per point.
    method : str
        One of :data:`SAMPLING_METHODS`.
    rng : numpy.random.Generator
        Draws each point's shift or scramble seed (and jitter for "stratified").
    dtype : numpy dtype
        float64 or float32.

    Returns
    -------
    (n_points, rays, 2) dtype
        Values in [0, 1).
    """
    dtype = np.dtype(dtype)
    below_one = np.nextafter(dtype.type(1), dtype.type(0))
    if method == "random":
        return rng.random((n_points, rays, 2), dtype=dtype)
    if method == "stratified":
        a = _largest_divisor_at_most(rays, int(np.sqrt(rays)))
        b = rays // a
        i, j = np.divmod(np.arange(rays), b)
        cell = np.stack([i / a, j / b], axis=-1).astype(dtype)
        jitter = rng.random((n_points, rays, 2), dtype=dtype)
        jitter *= np.array([1.0 / a, 1.0 / b], dtype=dtype)
        jitter += cell[None]
        return np.minimum(jitter, below_one)
    if method == "sobol-owen":
        seeds = rng.integers(0, 2 ** 32, size=(n_points, 1, 2), dtype=np.uint64).astype(np.uint32)
        bits = owen_scramble(_sobol_bits(rays)[None], seeds)
        return (bits.astype(np.float64) / 2.0 ** 32).astype(dtype)  # float64 first: 32 bits exact
    if method == "lattice":
        base = fibonacci_lattice(rays)
    elif method == "blue-noise":
        base = blue_noise(rays)
    elif method in ("sobol", "halton"):
        base = _low_discrepancy(method, rays)
    else:
        raise invalid_sampling(method)
    shift = rng.random((n_points, 1, 2), dtype=dtype)
    out = base.astype(dtype)[None] + shift
    out -= np.floor(out)
    return np.minimum(out, below_one)


def orthonormal_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two tangents completing unit normals to right-handed frames.

    Branchless construction of Duff et al. 2017, "Building an Orthonormal Basis,
    Revisited" (JCGT 6(1)).

    Parameters
    ----------
    normals : (..., 3) float
        Unit vectors.

    Returns
    -------
    tangent, bitangent : (..., 3) float64
        ``tangent x bitangent = normal``.
    """
    n = np.asarray(normals, dtype=np.float64)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    sign = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], axis=-1)
    bt = np.stack([b, sign + y * y * a, -y], axis=-1)
    return t, bt


def cosine_hemisphere(u: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Map unit-square samples to cosine-weighted directions about normals.

    ``cos(theta) = sqrt(1 - u0)``, ``phi = 2 pi u1``: the pdf is
    ``cos(theta) / pi``, so the mean visibility over the samples estimates the
    cosine-weighted accessibility.

    Parameters
    ----------
    u : (n, k, 2) float
        Samples in [0, 1).
    normals : (n, 3) float
        Unit normals, one per point.

    Returns
    -------
    (n, k, 3) float64, or float32 for float32 ``u``
        Unit directions with ``dot(d, normal) >= 0``.
    """
    u = np.asarray(u)
    if u.dtype != np.float32:
        u = u.astype(np.float64)
    ft = u.dtype.type
    sin_t = np.sqrt(u[..., 0])
    cos_t = np.sqrt(np.maximum(ft(1) - u[..., 0], ft(0)))
    phi = ft(2.0 * np.pi) * u[..., 1]
    t, bt = orthonormal_basis(normals)
    n = np.asarray(normals, dtype=np.float64).astype(u.dtype)
    t, bt = t.astype(u.dtype), bt.astype(u.dtype)
    lx = (sin_t * np.cos(phi))[..., None]
    ly = (sin_t * np.sin(phi))[..., None]
    out = lx * t[:, None, :]
    out += ly * bt[:, None, :]
    out += cos_t[..., None] * n[:, None, :]
    return out
