"""Per-vertex ambient occlusion with translucent leaves (paper §3.4, PHYSICS.md §8).

Each vertex integrates cosine-weighted visibility over its hemisphere.  Bark
blocks a ray; a leaf attenuates it by the leaf's transmitted colour and the ray
goes on, so light that reaches the bark through several leaf layers is dim and
green (paper fig. 4).  Leaves are two-sided: both sides of every leaf vertex
are baked.  Rays are cast by Embree (embreex) in large vectorised batches; the
only Python loop is over leaf layers.  The maths, sources and measured defaults
are in ``docs/ao.md`` and ``docs/accuracy.md``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import BakeError, OptionsError
from ..pipeline import Context
from ..tree import Mesh

__all__ = [
    "AOOptions",
    "AOResult",
    "SAMPLING_METHODS",
    "DEFAULT_LEAF_COLOR",
    "DEFAULT_LEAF_TRANSMITTANCE",
    "MAX_DISTANCE_FRACTION",
    "BIAS_FRACTION",
    "SMOOTHING_NORMAL_POWER",
    "SMOOTHING_NOISE_SIGMAS",
    "WELD_NORMAL_COS",
    "bake_ao",
    "ray_lengths",
    "leaf_hit_transmittance",
    "unit_square_samples",
    "cosine_hemisphere",
    "orthonormal_basis",
    "sample_points",
    "AOScene",
    "build_scene",
    "accessibility",
    "smooth_vertex_values",
    "cone_accessibility",
]

STAGE = "ao"

#: Sample generators for the unit square, mapped to the hemisphere by
#: :func:`cosine_hemisphere`.  "stratified" is a per-vertex jittered grid,
#: "sobol"/"halton" are the unscrambled low-discrepancy sets with a per-vertex
#: Cranley-Patterson rotation, "random" is plain Monte Carlo.
SAMPLING_METHODS = ("stratified", "random", "sobol", "halton")

#: Default transmitted fraction of the dominant channel per leaf layer.
DEFAULT_LEAF_TRANSMITTANCE = 0.3

#: Default translucency colour of a leaf (linear RGB), normalised by its maximum.
DEFAULT_LEAF_COLOR = (0.45, 0.75, 0.2)

#: ``max_distance=None`` means this fraction of the diagonal of the bounding box
#: of trunk and leaves (a ray longer than the diagonal cannot hit the tree, so
#: 1.0 would be "unlimited").  Measured in docs/accuracy.md.
MAX_DISTANCE_FRACTION = 0.5

#: ``bias=None`` means this fraction of the bounding-box diagonal: ray origins
#: are moved this far along the normal, and re-cast rays this far past a leaf.
BIAS_FRACTION = 1e-5

#: Smoothing link weight ``max(0, n_i . n_j) ** SMOOTHING_NORMAL_POWER``: neighbours
#: looking into other hemispheres (ring neighbours on a coarse branch) count little.
SMOOTHING_NORMAL_POWER = 8.0

#: Smoothing averages a neighbour only while the two values differ by no more
#: than about this many standard errors of their difference (measured best of
#: 1, 2, 3 in docs/accuracy.md; larger values blur real contact occlusion).
SMOOTHING_NOISE_SIGMAS = 1.0

#: Rays per Embree batch (bounds memory: ~60 bytes per ray in flight).
_BATCH_RAYS = 1 << 19
#: A bake with fewer rays than this stays in one process (spawning workers costs ~1 s).
PARALLEL_MIN_RAYS = 4_000_000


@dataclass(frozen=True)
class AOOptions:
    """Options of the AO bake.

    Attributes
    ----------
    rays : int
        Rays per vertex (per side for leaves).  A perfect square gives a square
        stratified grid; a power of two suits "sobol".  128 (with "sobol") is
        the smallest power of two that keeps the RMS error under 2 % on the
        ``small`` example tree (docs/accuracy.md).
    max_distance : float or None
        Rays longer than this (metres) count as unoccluded (with the tint they
        gathered).  None: ``MAX_DISTANCE_FRACTION`` of the tree's bounding-box
        diagonal.
    sampling : str
        One of :data:`SAMPLING_METHODS`.  "sobol" (default) measured 5-11 %
        lower error than the jittered grid at the same ray count.
    smoothing : int
        Passes of 1-ring averaging over the position-welded mesh after the bake
        (indirect light is of low frequency, paper §3.4), weighted by normal
        agreement and guarded by each vertex's Monte Carlo standard error so
        that only noise is averaged (:func:`smooth_vertex_values`).  0 (the
        default) disables it: measured, it helps below ~32 rays and costs
        accuracy from 64 rays on (docs/accuracy.md).
    max_layers : int
        Leaf layers a ray may pass through; a ray that would need more counts as
        blocked (error at most ``tau ** max_layers`` per ray).
    bias : float or None
        Self-intersection offset in metres.  None: ``BIAS_FRACTION`` of the
        bounding-box diagonal.
    min_throughput : float
        A ray whose brightest transmitted channel falls below this stops and
        counts as blocked (error at most ``min_throughput`` per ray; 1/256 is
        below one step of an 8-bit vertex colour).
    workers : int
        Processes that cast rays (embreex holds the GIL, so threads would not
        help).  1 (the default): in this process; 0: one per CPU core when the
        bake casts at least :data:`PARALLEL_MIN_RAYS` rays.  The result does not
        depend on it: every batch of points has its own seed.  (On the 2-"core"
        development machine two processes run no faster than one: measured, a
        pure-Python burn takes 1.80 s in one process and 3.61 s for twice the
        work in two, so the default stays in-process.)
    """

    rays: int = 128
    max_distance: float | None = None
    sampling: str = "sobol"
    smoothing: int = 0
    max_layers: int = 8
    bias: float | None = None
    min_throughput: float = 1.0 / 256.0
    workers: int = 1

    def __post_init__(self):
        if self.sampling not in SAMPLING_METHODS:
            raise _invalid_sampling(self.sampling)
        if isinstance(self.rays, bool) or not isinstance(self.rays, (int, np.integer)) or self.rays < 1:
            raise OptionsError(f"rays must be a positive integer, got {self.rays!r}", stage=STAGE)
        if isinstance(self.smoothing, bool) or not isinstance(self.smoothing, (int, np.integer)) or self.smoothing < 0:
            raise OptionsError(f"smoothing must be an integer >= 0, got {self.smoothing!r}", stage=STAGE)
        if (isinstance(self.max_layers, bool) or not isinstance(self.max_layers, (int, np.integer))
                or self.max_layers < 0):
            raise OptionsError(f"max_layers must be an integer >= 0, got {self.max_layers!r}", stage=STAGE)
        if self.max_distance is not None and not (np.isfinite(self.max_distance) and self.max_distance > 0):
            raise OptionsError(
                f"max_distance must be a positive number of metres or None, got {self.max_distance!r}",
                stage=STAGE)
        if self.bias is not None and not (np.isfinite(self.bias) and self.bias >= 0):
            raise OptionsError(f"bias must be >= 0 metres or None, got {self.bias!r}", stage=STAGE)
        if isinstance(self.workers, bool) or not isinstance(self.workers, (int, np.integer)) or self.workers < 0:
            raise OptionsError(f"workers must be an integer >= 0, got {self.workers!r}", stage=STAGE)
        if not (0.0 <= self.min_throughput < 1.0):
            raise OptionsError(f"min_throughput must be in [0, 1), got {self.min_throughput!r}", stage=STAGE)


@dataclass(frozen=True, eq=False)
class AOResult:
    """Baked per-vertex accessibility (1 = open sky, 0 = fully occluded), linear RGB.

    Attributes
    ----------
    trunk : (n_trunk, 3) float32
    leaves_front : (n_leaf, 3) float32
        The side the leaf vertex normal points to.
    leaves_back : (n_leaf, 3) float32
        The opposite side.
    rays_cast : int
        Embree queries issued (bark occlusion queries plus every leaf layer).
    seconds : float
        Wall time of the bake.
    """

    trunk: np.ndarray
    leaves_front: np.ndarray
    leaves_back: np.ndarray
    rays_cast: int
    seconds: float


# --------------------------------------------------------------------------- #
# Pure numeric pieces
# --------------------------------------------------------------------------- #

def leaf_hit_transmittance(leaf_transmittance: float, leaf_color=DEFAULT_LEAF_COLOR) -> np.ndarray:
    """RGB fraction of light a ray keeps when it passes one leaf.

    ``leaf_transmittance * leaf_color / max(leaf_color)``: the dominant channel
    (green for a leaf) transmits exactly ``leaf_transmittance``, the others
    less, so each layer makes the light dimmer and greener.

    Parameters
    ----------
    leaf_transmittance : float
        In [0, 1].
    leaf_color : (3,) float
        Translucency colour, non-negative with a positive maximum.

    Returns
    -------
    (3,) float64
    """
    tau = float(leaf_transmittance)
    color = np.asarray(leaf_color, dtype=np.float64)
    if not (np.isfinite(tau) and 0.0 <= tau <= 1.0):
        raise OptionsError(f"leaf_transmittance must be in [0, 1], got {leaf_transmittance!r}", stage=STAGE)
    if color.shape != (3,) or not np.all(np.isfinite(color)) or color.min() < 0 or color.max() <= 0:
        raise OptionsError(
            f"leaf_color must be 3 non-negative numbers with a positive maximum, got {leaf_color!r}",
            stage=STAGE)
    return tau * color / color.max()


def unit_square_samples(n_points: int, rays: int, method: str, rng: np.random.Generator, *,
                        dtype=np.float64) -> np.ndarray:
    """Per-point sample sets on the unit square.

    Parameters
    ----------
    n_points : int
    rays : int
        Samples per point.
    method : str
        One of :data:`SAMPLING_METHODS`.  "stratified": an ``a x b`` jittered
        grid (``a * b = rays``, ``a`` the largest divisor <= sqrt(rays)), jittered
        independently per point.  "sobol"/"halton": the first ``rays`` points of
        the unscrambled sequence, shifted per point by a random vector modulo 1
        (Cranley-Patterson rotation).  "random": independent uniforms.
    rng : numpy.random.Generator
    dtype : numpy dtype
        float64 or float32.

    Returns
    -------
    (n_points, rays, 2) dtype
        Values in [0, 1).
    """
    dtype = np.dtype(dtype)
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
        return np.minimum(jitter, np.nextafter(dtype.type(1), dtype.type(0)))
    if method in ("sobol", "halton"):
        base = _low_discrepancy(method, rays).astype(dtype)
        shift = rng.random((n_points, 1, 2), dtype=dtype)
        out = base[None] + shift
        out -= np.floor(out)
        return out
    raise _invalid_sampling(method)


def _invalid_sampling(method) -> OptionsError:
    return OptionsError(f"sampling {method!r} is invalid, it must be one of "
                        + ", ".join(repr(m) for m in SAMPLING_METHODS), stage=STAGE)


def _largest_divisor_at_most(n: int, k: int) -> int:
    for a in range(max(k, 1), 0, -1):
        if n % a == 0:
            return a
    return 1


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


def _sobol_2d(n: int) -> np.ndarray:
    """First ``n`` points of the unscrambled 2-D Sobol sequence (a (0,2)-sequence in base 2).

    Dimension 0 is the base-2 radical inverse; dimension 1 uses the direction
    numbers of the primitive polynomial ``x + 1`` (``v_k = v_{k-1} ^ (v_{k-1} >> 1)``).
    Natural (not Gray-code) order: for ``n`` a power of two the same point set as
    ``scipy.stats.qmc.Sobol(2, scramble=False)``, without importing scipy.stats.
    """
    bits = 32
    v0 = np.array([1 << (bits - 1 - k) for k in range(bits)], dtype=np.uint64)
    v1 = np.empty(bits, dtype=np.uint64)
    v1[0] = 1 << (bits - 1)
    for k in range(1, bits):
        v1[k] = v1[k - 1] ^ (v1[k - 1] >> np.uint64(1))
    i = np.arange(n, dtype=np.uint64)
    x0 = np.zeros(n, dtype=np.uint64)
    x1 = np.zeros(n, dtype=np.uint64)
    for k in range(max(1, int(n).bit_length())):
        on = ((i >> np.uint64(k)) & np.uint64(1)).astype(bool)
        x0[on] ^= v0[k]
        x1[on] ^= v1[k]
    return np.stack([x0, x1], axis=1).astype(np.float64) / float(1 << bits)


def _low_discrepancy(method: str, n: int) -> np.ndarray:
    """First ``n`` points of the unscrambled 2-D Sobol or Halton (bases 2, 3) sequence."""
    if method == "sobol":
        return _sobol_2d(n)
    i = np.arange(n)
    return np.stack([_radical_inverse(i, 2), _radical_inverse(i, 3)], axis=1)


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


def cone_accessibility(half_angle: float | np.ndarray, transmittance: float | np.ndarray = 0.0):
    """Analytic accessibility of a point under a cone of occluders about its normal.

    The cosine-weighted measure of directions within ``t0`` of the normal is
    ``sin^2 t0``; those keep ``tau`` of their light, so the accessibility is
    ``1 - (1 - tau) sin^2 t0`` (derivation in docs/ao.md).

    Parameters
    ----------
    half_angle : float or (n,) float
        Cone half angle ``t0``, radians, in [0, pi/2].
    transmittance : float or (n,) float
        Occluder transmittance ``tau`` per channel, in [0, 1].

    Returns
    -------
    float or (n,) float64
    """
    s = np.sin(np.asarray(half_angle, dtype=np.float64))
    return 1.0 - (1.0 - np.asarray(transmittance, dtype=np.float64)) * s * s


def sample_points(trunk: Mesh, leaves: Mesh | None, bias: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and hemisphere axes of every baked point.

    Order: trunk vertices, leaf vertices (front), leaf vertices (back).  Origins
    are offset by ``bias`` along the side's axis, so a leaf vertex's back-side
    rays start behind its own quad and never hit it.

    Parameters
    ----------
    trunk : Mesh
    leaves : Mesh or None
    bias : float
        Metres.

    Returns
    -------
    origins : (p, 3) float64
    axes : (p, 3) float64
        Unit hemisphere axes.
    """
    as3 = lambda a: np.asarray(a, dtype=np.float64).reshape(-1, 3)  # noqa: E731
    pos = [as3(trunk.positions)]
    nrm = [_unit(as3(trunk.normals))[0]]
    if leaves is not None and leaves.n_vertices:
        front = _unit(as3(leaves.normals))[0]
        pos += [as3(leaves.positions), as3(leaves.positions)]
        nrm += [front, -front]
    p = np.concatenate(pos)
    n = np.concatenate(nrm)
    return p + bias * n, n


def _unit(v: np.ndarray) -> tuple[np.ndarray, int]:
    """Unit vectors; zero or non-finite rows become +Y.  Returns (vectors, bad count)."""
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    bad = ~(np.isfinite(length) & (length > 1e-12))
    out = np.where(bad, np.array([0.0, 1.0, 0.0]), v / np.where(bad, 1.0, length))
    return out, int(bad.sum())


# --------------------------------------------------------------------------- #
# Ray casting
# --------------------------------------------------------------------------- #

@dataclass(frozen=True, eq=False)
class AOScene:
    """Embree scenes of the tree, built by :func:`build_scene` (float32 geometry).

    Attributes
    ----------
    bark : embreex.rtcore_scene.EmbreeScene
        Opaque trunk triangles (occlusion queries).
    leaves : embreex.rtcore_scene.EmbreeScene
        Translucent leaf triangles (intersection queries, one per layer).
    has_bark, has_leaves : bool
        Whether the scene holds any triangles.
    """

    bark: object
    leaves: object
    has_bark: bool
    has_leaves: bool
    meshes: tuple = ()


def build_scene(trunk: Mesh, leaves: Mesh | None) -> AOScene:
    """Two Embree scenes, one per material, so bark can use the cheaper occlusion query.

    Parameters
    ----------
    trunk : Mesh
    leaves : Mesh or None

    Returns
    -------
    AOScene
    """
    import embreex.mesh_construction as emc
    import embreex.rtcore_scene as rtcs

    def arrays(mesh):
        if mesh is None or mesh.n_faces == 0:
            return None
        return (np.ascontiguousarray(mesh.positions, dtype=np.float32),
                np.ascontiguousarray(mesh.faces, dtype=np.int32))

    return _scene_from_arrays(arrays(trunk), arrays(leaves))


def _scene_from_arrays(bark_arrays, leaf_arrays) -> AOScene:
    import embreex.mesh_construction as emc
    import embreex.rtcore_scene as rtcs

    def scene_of(arr):
        scene = rtcs.EmbreeScene()
        if arr is not None:
            emc.TriangleMesh(scene, arr[0], arr[1])
        return scene, arr is not None

    bark, has_bark = scene_of(bark_arrays)
    leaf, has_leaves = scene_of(leaf_arrays)
    return AOScene(bark, leaf, has_bark, has_leaves, (bark_arrays, leaf_arrays))


_WORKER_SCENE = None


def _worker_init(bark_arrays, leaf_arrays):
    global _WORKER_SCENE
    _WORKER_SCENE = _scene_from_arrays(bark_arrays, leaf_arrays)


def _batch(scene, origins, axes, rays, sampling, seed, max_distance, bias, transmit, max_layers,
           min_throughput):
    """Mean, channel-averaged variance and query count of one batch of points."""
    u = unit_square_samples(len(origins), rays, sampling, np.random.default_rng(seed),
                            dtype=np.float32)
    d = cosine_hemisphere(u, axes).reshape(-1, 3)
    o = np.repeat(origins.astype(np.float32), rays, axis=0)
    thr, c = _trace(scene, o, d, max_distance, bias, transmit, max_layers, min_throughput)
    thr = thr.reshape(len(origins), rays, 3)
    m = thr.mean(axis=1, dtype=np.float64)
    var = np.maximum((thr * thr).mean(axis=1, dtype=np.float64) - m * m, 0.0).mean(axis=1)
    return m, var, c


def _worker_batch(args):
    return _batch(_WORKER_SCENE, *args)


def _trace(scene: AOScene, origins: np.ndarray, dirs: np.ndarray, max_distance: float, bias: float,
           transmit: np.ndarray, max_layers: int, min_throughput: float) -> tuple[np.ndarray, int]:
    """Transmitted RGB of each ray (bark: 0; each leaf: times ``transmit``).

    origins, dirs : (r, 3) float32.  Returns ((r, 3) float32, queries issued).
    """
    r = len(origins)
    throughput = np.ones((r, 3), np.float32)
    transmit = transmit.astype(np.float32)
    cast = 0
    if scene.has_bark:
        occ = scene.bark.run(origins, dirs, dists=np.full(r, max_distance, np.float32), query="OCCLUDED")
        cast += r
        blocked = occ >= 0
        throughput[blocked] = 0.0
        live = np.flatnonzero(~blocked)
    else:
        live = np.arange(r)
    if not scene.has_leaves or len(live) == 0:
        return throughput, cast
    org = origins[live].astype(np.float32)
    d = dirs[live]
    remaining = np.full(len(live), max_distance, np.float32)
    last = np.full(len(live), -1, np.int64)  # leaf triangle hit last (a re-hit is a precision artefact)
    layers = np.zeros(len(live), np.int64)
    for _ in range(2 * max_layers + 2):
        hit = scene.leaves.run(org, d, dists=remaining.copy(), output=1)  # run writes tfar into dists
        cast += len(live)
        h = np.flatnonzero(hit["geomID"] >= 0)
        if len(h) == 0:
            break
        prim = hit["primID"][h].astype(np.int64)
        new = prim != last[h]
        live, org, d, remaining, layers = live[h], org[h], d[h], remaining[h], layers[h] + new
        over = layers > max_layers
        throughput[live[over]] = 0.0  # would need more leaf layers than allowed
        throughput[live[new & ~over]] *= transmit
        step = hit["tfar"][h] + np.float32(bias)
        org = org + d * step[:, None]
        remaining = remaining - step
        peak = throughput[live].max(axis=1)
        bright = (peak > 0) & (peak >= min_throughput)
        throughput[live[~over & ~bright]] = 0.0  # too dim to matter: stop (error < min_throughput)
        go = (remaining > 0) & ~over & bright
        live, org, d, remaining, layers, last = live[go], org[go], d[go], remaining[go], layers[go], prim[go]
        if len(live) == 0:
            break
    else:
        throughput[live] = 0.0
    return throughput, cast


def accessibility(scene: AOScene, origins: np.ndarray, axes: np.ndarray, *, rays: int, sampling: str,
                  rng: np.random.Generator, max_distance: float, bias: float, transmit=None,
                  max_layers: int = 8, min_throughput: float = 1.0 / 256.0,
                  ctx: Context | None = None, workers: int = 1) -> tuple[np.ndarray, np.ndarray, int]:
    """Monte Carlo cosine-weighted accessibility of points (no smoothing).

    Parameters
    ----------
    scene : AOScene
    origins : (p, 3) float
        Ray origins, already offset from the surface.
    axes : (p, 3) float
        Unit hemisphere axes.
    rays : int
        Rays per point.
    sampling : str
        One of :data:`SAMPLING_METHODS`.
    rng : numpy.random.Generator
    max_distance, bias : float
        Metres.
    transmit : (3,) float, optional
        RGB kept per leaf layer (:func:`leaf_hit_transmittance`); default the
        default leaf's.
    max_layers : int
    min_throughput : float
    ctx : Context, optional
        For progress.
    workers : int
        Processes (see :class:`AOOptions`); the result does not depend on it.

    Returns
    -------
    values : (p, 3) float64
        In [0, 1].
    stderr : (p,) float64
        Standard error of each point's mean (channel-averaged sample variance
        over ``rays``, with one pseudo-sample of variance 1/4 so that a point
        whose rays all agree is not taken as exact).
    rays_cast : int
    """
    origins = np.asarray(origins, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64)
    if transmit is None:
        transmit = leaf_hit_transmittance(DEFAULT_LEAF_TRANSMITTANCE, DEFAULT_LEAF_COLOR)
    transmit = np.asarray(transmit, dtype=np.float64)
    p = len(origins)
    out = np.zeros((p, 3))
    var = np.zeros(p)
    per_batch = max(1, _BATCH_RAYS // rays)
    cast = 0
    starts = list(range(0, p, per_batch))
    seeds = rng.integers(0, 2**63 - 1, size=len(starts))
    jobs = [(origins[a:a + per_batch], axes[a:a + per_batch], rays, sampling, int(sd), max_distance,
             bias, transmit, max_layers, min_throughput) for a, sd in zip(starts, seeds)]
    if workers == 0:
        workers = (os.cpu_count() or 1) if p * rays >= PARALLEL_MIN_RAYS else 1
    workers = min(workers, len(jobs))
    if workers > 1 and scene.meshes:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: Embree's thread pool must not be forked
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init, initargs=scene.meshes)
        with pool:
            results = pool.map(_worker_batch, jobs)
            for a, (m, v, c) in zip(starts, results):
                out[a:a + len(m)] = m
                var[a:a + len(m)] = v
                cast += c
                if ctx is not None:
                    ctx.step(STAGE, a + len(m), p)
    else:
        for a, job in zip(starts, jobs):
            m, v, c = _batch(scene, *job)
            out[a:a + len(m)] = m
            var[a:a + len(m)] = v
            cast += c
            if ctx is not None:
                ctx.step(STAGE, a + len(m), p)
    stderr = np.sqrt((var * rays + 0.25) / ((rays + 1.0) * rays))
    return np.clip(out, 0.0, 1.0), stderr, cast


# --------------------------------------------------------------------------- #
# Smoothing
# --------------------------------------------------------------------------- #

#: Vertices closer than the weld tolerance whose normals agree to this cosine are
#: one node for smoothing (a UV seam); with differing normals (a hard edge) they
#: stay two nodes joined by a link.
WELD_NORMAL_COS = 0.999


def smooth_vertex_values(positions: np.ndarray, faces: np.ndarray, values: np.ndarray, passes: int, *,
                         normals: np.ndarray | None = None, normal_power: float = 0.0,
                         stderr: np.ndarray | None = None, noise_sigmas: float = 2.0,
                         weld_tolerance: float = 0.0) -> np.ndarray:
    """Average values with their 1-ring neighbours, ``passes`` times.

    Vertices closer than ``weld_tolerance`` are welded first: with agreeing
    normals (cosine >= :data:`WELD_NORMAL_COS`: a UV seam) they become one node
    with the mean value, so seams neither break the smoothing nor leave two
    values at one point; with differing normals (a hard edge) they stay two
    nodes joined by a link.  Mesh edges link their nodes.  A link ``i-j``
    weighs

    * ``max(0, n_i . n_j) ** normal_power`` when normals are given: AO is smooth
      over positions but not over normal directions, so on a coarse branch the
      ring neighbours, which look into other hemispheres, count little;
    * times ``exp(-d^2 / (2 k^2 (s_i^2 + s_j^2)))`` when standard errors ``s``
      are given (``d`` the value difference, ``k = noise_sigmas``): only what
      Monte Carlo noise can explain is averaged, real detail such as contact
      occlusion is kept.

    One pass is ``x_i <- (x_i + sum_j w_ij x_j) / (1 + sum_j w_ij)``.

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int
    values : (n, c) float
    passes : int
    normals : (n, 3) float, optional
        Unit hemisphere axes of the values.
    normal_power : float
        Exponent of the normal-agreement weight; 0 ignores normals.
    stderr : (n,) float, optional
        Standard error of each value.
    noise_sigmas : float
        ``k`` above.
    weld_tolerance : float
        Metres; 0 welds exactly coincident vertices only.

    Returns
    -------
    (n, c) float64
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if passes <= 0 or n == 0:
        return values.copy()
    positions = np.asarray(positions, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    nrm = None if normals is None else np.asarray(normals, dtype=np.float64)

    # weld coincident vertices with agreeing normals into nodes
    pairs = cKDTree(positions).query_pairs(r=max(weld_tolerance, 0.0), output_type="ndarray").reshape(-1, 2)
    same = np.ones(len(pairs), bool) if nrm is None else (
        (nrm[pairs[:, 0]] * nrm[pairs[:, 1]]).sum(axis=1) >= WELD_NORMAL_COS)
    if same.any():
        link = scipy.sparse.coo_matrix((np.ones(int(same.sum())), (pairs[same, 0], pairs[same, 1])),
                                       shape=(n, n))
        k, node = connected_components(link, directed=False)
    else:
        k, node = n, np.arange(n)
    count = np.bincount(node, minlength=k).astype(np.float64)

    def node_mean(a):
        out = np.zeros((k,) + a.shape[1:])
        np.add.at(out, node, a)
        return out / count.reshape((-1,) + (1,) * (a.ndim - 1))

    x = node_mean(values)

    # links between nodes: mesh edges and hard-edge duplicates
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]], pairs[~same]])
    e = node[e]
    e = e[e[:, 0] != e[:, 1]]
    pattern = scipy.sparse.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                                      shape=(k, k)).tocsr()  # duplicate links merge here
    coo = pattern.tocoo()
    i, j = coo.row, coo.col
    w = np.ones(len(i))
    if nrm is not None and normal_power > 0:
        nn = _unit(node_mean(nrm))[0]
        cos = (nn[i] * nn[j]).sum(axis=1)
        w *= np.where(cos > 1e-6, np.maximum(cos, 1e-6) ** normal_power, 0.0)
    if stderr is not None:
        se2 = node_mean(np.asarray(stderr, dtype=np.float64) ** 2) / count  # mean of count estimates
        diff2 = ((x[i] - x[j]) ** 2).mean(axis=1)
        z = 0.5 * diff2 / (noise_sigmas ** 2 * (se2[i] + se2[j]) + 1e-30)
        w *= np.exp(-np.minimum(z, 700.0))  # 700: no underflow
    keep = w > 1e-9  # negligible links would only leave denormal dust
    adj = scipy.sparse.csr_matrix((w[keep], (i[keep], j[keep])), shape=(k, k))
    inv = 1.0 / (1.0 + np.asarray(adj.sum(axis=1)).ravel())
    for _ in range(int(passes)):
        x = (x + adj @ x) * inv[:, None]
    return x[node]


# --------------------------------------------------------------------------- #
# The stage
# --------------------------------------------------------------------------- #

def _check_mesh(mesh: Mesh, what: str) -> None:
    pos = np.asarray(mesh.positions)
    faces = np.asarray(mesh.faces)
    if pos.ndim != 2 or pos.shape[1] != 3 or np.asarray(mesh.normals).shape != pos.shape:
        raise BakeError(f"{what} positions and normals must both be (n, 3), got {pos.shape} and "
                        f"{np.asarray(mesh.normals).shape}", stage=STAGE)
    if not np.all(np.isfinite(pos)):
        raise BakeError(f"{what} has non-finite vertex positions", stage=STAGE,
                        fix="clean the mesh before baking")
    if faces.size and (faces.min() < 0 or faces.max() >= len(pos)):
        raise BakeError(f"{what} face indices out of range 0..{len(pos) - 1}", stage=STAGE)


def ray_lengths(trunk: Mesh, leaves: Mesh | None, options: AOOptions) -> tuple[float, float]:
    """The ``max_distance`` and ``bias`` a bake uses, in metres.

    ``None`` options resolve to :data:`MAX_DISTANCE_FRACTION` and
    :data:`BIAS_FRACTION` of the diagonal of the bounding box of trunk and leaves.

    Parameters
    ----------
    trunk : Mesh
    leaves : Mesh or None
    options : AOOptions

    Returns
    -------
    max_distance, bias : float
    """
    pts = [np.asarray(trunk.positions, dtype=np.float64).reshape(-1, 3)]
    if leaves is not None:
        pts.append(np.asarray(leaves.positions, dtype=np.float64).reshape(-1, 3))
    allp = np.concatenate(pts)
    diagonal = float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0))) if len(allp) else 0.0
    scale = diagonal if diagonal > 0 else 1.0
    max_distance = options.max_distance if options.max_distance is not None else MAX_DISTANCE_FRACTION * scale
    bias = options.bias if options.bias is not None else BIAS_FRACTION * scale
    return float(max_distance), float(bias)


def bake_ao(trunk: Mesh, leaves: Mesh | None, options: AOOptions, ctx: Context, *,
            leaf_transmittance: float = DEFAULT_LEAF_TRANSMITTANCE,
            leaf_color=DEFAULT_LEAF_COLOR) -> AOResult:
    """Bake translucency-aware per-vertex ambient occlusion.

    Parameters
    ----------
    trunk : Mesh
        Bark: blocks rays.
    leaves : Mesh or None
        Two-sided translucent leaves: each layer a ray passes keeps
        :func:`leaf_hit_transmittance` of its light.
    options : AOOptions
    ctx : Context
        ``ctx.rng("ao")`` seeds the samples (same inputs, same output);
        progress via ``ctx.step``; warnings via ``ctx.warn``.
    leaf_transmittance : float
        Transmitted fraction of the dominant colour channel per leaf layer.
    leaf_color : (3,) float
        Leaf translucency colour (normalised by its maximum).

    Returns
    -------
    AOResult
        ``trunk`` (n_trunk, 3), ``leaves_front`` and ``leaves_back`` (n_leaf, 3),
        float32 in [0, 1].
    """
    t0 = time.perf_counter()
    transmit = leaf_hit_transmittance(leaf_transmittance, leaf_color)
    _check_mesh(trunk, "trunk")
    if leaves is not None:
        _check_mesh(leaves, "leaves")
    n_trunk = trunk.n_vertices
    n_leaf = leaves.n_vertices if leaves is not None else 0
    if n_trunk + n_leaf == 0:
        raise BakeError("nothing to bake: trunk and leaves have no vertices", stage=STAGE)

    max_distance, bias = ray_lengths(trunk, leaves, options)

    bad = _unit(np.asarray(trunk.normals, dtype=np.float64))[1]
    if n_leaf:
        bad += _unit(np.asarray(leaves.normals, dtype=np.float64))[1]
    ctx.warn(STAGE, "vertices with a zero or non-finite normal were baked facing +Y", bad)

    origins, axes = sample_points(trunk, leaves if n_leaf else None, bias)
    scene = build_scene(trunk, leaves if n_leaf else None)
    values, stderr, cast = accessibility(
        scene, origins, axes, rays=int(options.rays), sampling=options.sampling, rng=ctx.rng(STAGE),
        max_distance=float(max_distance), bias=float(bias), transmit=transmit,
        max_layers=int(options.max_layers), min_throughput=float(options.min_throughput), ctx=ctx,
        workers=int(options.workers))

    trunk_ao = values[:n_trunk]
    front = values[n_trunk:n_trunk + n_leaf]
    back = values[n_trunk + n_leaf:]
    if options.smoothing > 0:
        nt, nl = n_trunk, n_leaf
        parts = [(trunk, slice(0, nt), axes[:nt])]
        if n_leaf:
            parts += [(leaves, slice(nt, nt + nl), axes[nt:nt + nl]), (leaves, slice(nt + nl, None), axes[nt + nl:])]
        values = np.concatenate([
            smooth_vertex_values(mesh.positions, mesh.faces, values[sl], options.smoothing, normals=ax,
                                 normal_power=SMOOTHING_NORMAL_POWER, stderr=stderr[sl],
                                 noise_sigmas=SMOOTHING_NOISE_SIGMAS, weld_tolerance=bias)
            for mesh, sl, ax in parts])
        trunk_ao = values[:n_trunk]
        front = values[n_trunk:n_trunk + n_leaf]
        back = values[n_trunk + n_leaf:]
    if not n_leaf:
        front = back = np.zeros((0, 3))
    seconds = time.perf_counter() - t0
    ctx.log(STAGE, f"{n_trunk + 2 * n_leaf} points x {options.rays} rays, {cast} queries in {seconds:.2f} s "
                   f"({cast / max(seconds, 1e-9) / 1e6:.2f} M rays/s)", level=2)
    def f32(a):
        a = np.clip(a, 0.0, 1.0)
        return np.ascontiguousarray(np.where(a < 1e-30, 0.0, a), dtype=np.float32)  # no float32 denormals

    return AOResult(trunk=f32(trunk_ao), leaves_front=f32(front), leaves_back=f32(back),
                    rays_cast=int(cast), seconds=float(seconds))

