"""The compiled casting path: Embree 3 packets, one call per chunk of points (``_embree3.c``).

:func:`cast_counts` computes what :func:`~vegbake.bake.ao.cast.trace` and the
histogram of :func:`~vegbake.bake.ao.cast._chunk` compute in numpy through
embreex, in one C call that releases the GIL: the directions of the shifted
base set (:func:`~vegbake.bake.ao.sampling.hemisphere_directions`), the
stratified first roulette draw, the leaf layers, and per point the number of
rays that ended with each layer count.  Each point's shift and first roulette
draw are drawn from the chunk's generator exactly as the numpy path draws them;
later roulette draws come from a counter-based hash of (chunk seed, ray, draw)
instead of the generator, so the two paths agree in distribution, not bit for
bit.  The path is used when the extension was built (setup.py; it needs a C
compiler and libembree-dev) and ``VEGBAKE_AO_BACKEND`` is not ``embreex``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .sampling import SHIFTED_METHODS, _base_trig, orthonormal_basis

__all__ = ["available", "backend", "new_scene", "cast_counts", "prepare", "BACKENDS", "first_hit",
           "has_first_hit", "has_cast_hits", "HitRecord"]

try:  # built by setup.py where a compiler and libembree-dev exist
    from . import _embree3
except ImportError:  # pragma: no cover - depends on the machine
    _embree3 = None

#: Values of ``VEGBAKE_AO_BACKEND``: "auto" (the compiled path where built), "embree3"
#: (the compiled path, an error where it was not built), "embreex" (numpy + embreex).
BACKENDS = ("auto", "embree3", "embreex")

MODES = {"stochastic": 0, "product": 1, "opaque": 2}


def available() -> bool:
    """Whether the compiled extension imported."""
    return _embree3 is not None


def backend() -> str:
    """The casting backend in use: "embree3" or "embreex"."""
    want = os.environ.get("VEGBAKE_AO_BACKEND", "auto").strip().lower() or "auto"
    if want not in BACKENDS:
        from ...errors import OptionsError
        raise OptionsError(f"VEGBAKE_AO_BACKEND={want!r} is invalid, it must be one of "
                           + ", ".join(BACKENDS), stage="ao")
    if want == "embree3" and _embree3 is None:
        from ...errors import OptionsError
        raise OptionsError("VEGBAKE_AO_BACKEND=embree3 but the compiled AO extension was not built",
                           stage="ao", fix="install libembree-dev and a C compiler, then reinstall vegbake")
    return "embree3" if (want != "embreex" and _embree3 is not None) else "embreex"


def new_scene(vertices: np.ndarray, faces: np.ndarray):
    """An Embree 3 scene of ``vertices`` (v, 3) float32 and ``faces`` (f, 3) int32, or None."""
    if _embree3 is None or len(faces) == 0:
        return None
    return _embree3.new_scene(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.int32))


def prepare(origins: np.ndarray, axes: np.ndarray, rays: int, sampling: str, rng: np.random.Generator,
            mode: str, roulette_step: float | None):
    """The per-point numbers of a chunk, drawn from its generator in the numpy path's order.

    Returns
    -------
    u0, cos_phi, sin_phi : (rays,) float32
        The base set's first coordinate and its azimuths' cosines and sines.
    frames : (p, 9) float32
        Each point's tangent (rotated by its azimuth shift), bitangent and axis.
    vshift : (p,) float32
        Each point's shift of the first coordinate.
    rshift : (p,) float64 or None
        Each point's shift of its stratified first roulette draws ("stochastic").
    seed : int
        Seed of the later roulette draws.
    """
    assert sampling in SHIFTED_METHODS
    p = len(origins)
    u0, cb, sb = _base_trig(sampling, int(rays))
    shift = rng.random((p, 2))
    axes = np.asarray(axes, np.float64)
    t, bt = orthonormal_basis(axes)
    ang = 2.0 * np.pi * shift[:, 1:2]
    ca, sa = np.cos(ang), np.sin(ang)
    frames = np.concatenate([ca * t + sa * bt, ca * bt - sa * t, axes], axis=1).astype(np.float32)
    vshift = shift[:, 0].astype(np.float32)
    rshift = None
    if mode == "stochastic" and roulette_step is not None:
        rshift = np.ascontiguousarray(rng.random((p, 1))[:, 0])
    seed = int(rng.integers(0, 2 ** 63 - 1))
    return u0, cb, sb, frames, vshift, rshift, seed


def cast_counts(handle, origins: np.ndarray, axes: np.ndarray, rays: int, sampling: str, rng: np.random.Generator,
                *, n_bark: int, max_distance: float, bias: float, tau: float, mode: str, max_layers: int,
                roulette_step: float | None, rows: int, want: np.ndarray | None = None,
                stride: int = 1) -> tuple[np.ndarray, int, np.ndarray | None]:
    """Per point, how many of its rays ended blocked (column 0) or after ``k`` leaves (column ``k + 1``).

    With ``want``, rays ``0, stride, 2 stride, ...`` of the points it marks are cast as first-hit
    queries and record the leaf they meet first (the inter-leaf bounce's estimator,
    :func:`~vegbake.bake.bounce.bounce_from_hits`); the counts are the same bits as without
    ``want``.  With the roulette ("stochastic") only those whose first draw stops them at their
    first leaf are recorded (a first-hit query then answers the AO ray whole); the others are
    marked -2 and cast as usual.  With the product model a recorded ray whose first hit is a
    leaf is cast again as its occlusion query.

    Parameters
    ----------
    handle : capsule
        From :func:`new_scene`.
    origins, axes : (p, 3) float
    rays : int
    sampling : str
        One of :data:`~vegbake.bake.ao.sampling.SHIFTED_METHODS`.
    rng : numpy.random.Generator
        The chunk's generator: draws each point's shift (p, 2), then its roulette
        shift (p, 1), then the seed of the later draws.
    n_bark : int
    max_distance, bias, tau : float
    mode : str
        "stochastic", "product" or "opaque".
    max_layers : int
        Leaves a ray may pass (already cut by ``min_throughput`` for "product").
    roulette_step : float or None
        Stratify each point's first roulette draws along ``frac(i * step + shift)``.
    rows : int
        ``max_layers + 2`` columns of the result.
    want : (p,) bool, optional
        The points whose rays' first hits are recorded (:func:`has_cast_hits` must be true).
    stride : int
        With ``want``: record every ``stride``-th ray, ``ceil(rays / stride)`` per point.

    Returns
    -------
    counts : (p, rows) int64
    queries : int
        Embree queries (a recorded ray cast again counts twice).
    hits : (want.sum(), ceil(rays / stride)) int32 or None
        With ``want``: the leaf (face index among the leaves) each recorded ray meets first,
        -1 where it meets bark first or nothing, -2 where the ray was not recorded.
    """
    assert max_layers <= rows - 2
    u0, cb, sb, frames, vshift, rshift, seed = prepare(origins, axes, rays, sampling, rng, mode, roulette_step)
    p = len(origins)
    counts = np.zeros((p, rows), np.int64)
    extra: tuple = ()
    hits = None
    if want is not None:
        want = np.ascontiguousarray(want, np.uint8)
        hits = np.empty((int(np.count_nonzero(want)), -(-int(rays) // int(stride))), np.int32)
        extra = (want, int(stride), hits)
    queries = _embree3.cast(handle, np.ascontiguousarray(origins, np.float32), frames, vshift, u0, cb, sb, rshift,
                            float(roulette_step or 0.0), seed, float(tau), float(max_distance), float(bias),
                            int(max_layers), MODES[mode], int(n_bark), counts, int(rows), *extra)
    return counts, int(queries), hits


@dataclass(eq=False)
class HitRecord:
    """What :func:`~vegbake.bake.ao.cast.accessibility` records of its rays for the inter-leaf bounce.

    Attributes
    ----------
    want : (p,) bool
        The points whose rays are recorded.
    stride : int
        Every ``stride``-th ray of a point (rays 0, stride, 2 stride...).
    hits : (want.sum(), ceil(rays / stride)) int32 or None
        Filled by :func:`~vegbake.bake.ao.cast.accessibility`: the leaf face each recorded ray meets
        first, -1 where it meets bark first or nothing, -2 where a ray was not recorded (the
        roulette let it through its first leaf).
    """

    want: np.ndarray
    stride: int
    hits: np.ndarray | None = None


def has_cast_hits() -> bool:
    """Whether the compiled :func:`cast_counts` can record first hits (an extension built before cannot)."""
    return _embree3 is not None and getattr(_embree3, "CAST_HITS", 0) >= 1


def has_first_hit() -> bool:
    """Whether the compiled extension has :func:`first_hit` (an extension built before it has not)."""
    return _embree3 is not None and hasattr(_embree3, "first_hit")


def first_hit(handle, origins: np.ndarray, dirs: np.ndarray, max_distance: float) -> np.ndarray:
    """The primitive each ray meets first within ``max_distance`` (-1: none), Embree 3 packets.

    Parameters
    ----------
    handle : capsule
        From :func:`new_scene`.
    origins, dirs : (r, 3) float32

    Returns
    -------
    (r,) int64
    """
    prim = np.empty(len(origins), np.int32)
    _embree3.first_hit(handle, np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(dirs, np.float32),
                       float(max_distance), prim)
    return prim.astype(np.int64)
