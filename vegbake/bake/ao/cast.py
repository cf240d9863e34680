"""Casting: visibility of ray batches through bark and leaf layers, in threads, in rounds.

A ray's result is the number of leaf layers it passed before it escaped
(``k >= 0``) or -1 when it was blocked; its RGB weight is a table lookup
``factor ** k``.  Two leaf models with the same mean:

* "stochastic" (default): at each leaf the ray goes on with probability
  ``p = max(transmit)`` (the leaf's dominant-channel transmittance) and its
  weight is multiplied by ``transmit / p`` (the leaf tint, max 1): Russian
  roulette.  A ray costs about one query however many layers are behind it.
  The first draw is made before the ray is cast: a ray that will not pass its
  first leaf is blocked by whatever it meets first, leaf or bark, which
  Embree's occlusion query (any hit, no hit record) answers; only the rays
  that will pass a leaf (a fraction ``p``) take the intersection query.
* "product": every leaf hit multiplies the weight by ``transmit`` and the ray
  goes on: one further query per layer, less variance per ray.

Opaque leaves (``max(transmit) == 0``) and bark-only trees use Embree's
occlusion query, the cheapest.

Embree's queries release the GIL, so batches are cast in threads.  Points are
cut into chunks of fixed size, each with its own seed, so the result does not
depend on the number of threads.  With ``target_error`` the points are cast in
rounds and a point stops once its standard error is under the target.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numpy as np

from ...errors import OptionsError
from .fast import HitRecord, cast_counts
from .sampling import SHIFTED_METHODS, hemisphere_directions
from .scene import AOScene, hit_distance

__all__ = ["DEFAULT_LEAF_TRANSMITTANCE", "DEFAULT_LEAF_COLOR", "leaf_hit_transmittance", "TRANSMISSION_MODES", "trace", "accessibility", "round_sizes", "CHUNK_RAYS"]

STAGE = "ao"

#: Leaf models (see the module docstring).
TRANSMISSION_MODES = ("stochastic", "product")

#: Rays per chunk of work: small enough for live progress and balanced threads,
#: large enough that the per-call overhead of numpy and embreex stays small.
CHUNK_RAYS = 1 << 16

#: Rays per chunk on the GPU (:mod:`.gpu`): one dispatch each.
GPU_CHUNK_RAYS = 1 << 20

#: A call is cut into at least this many chunks where it has the points (chunks of at
#: least ``MIN_CHUNK_RAYS``), so that a small call (the pilot's) keeps every thread
#: busy; the cut depends on the points and rays only, never on the thread count.
MIN_CHUNKS = 16
MIN_CHUNK_RAYS = 1 << 12

_BLOCKED = -1

#: Spread each point's first roulette draws over [0, 1) along a third lattice
#: coordinate ``frac(i * (sqrt(2) - 1) + shift)`` instead of drawing them
#: independently (measured in docs/accuracy.md).
STRATIFIED_ROULETTE = True
_ROULETTE_STEP = np.sqrt(2.0) - 1.0

#: Default transmitted fraction of the dominant channel per leaf layer.
DEFAULT_LEAF_TRANSMITTANCE = 0.3

#: Default translucency colour of a leaf (linear RGB), normalised by its maximum.
DEFAULT_LEAF_COLOR = (0.45, 0.75, 0.2)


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


def trace(scene: AOScene, origins: np.ndarray, dirs: np.ndarray, max_distance: float, bias: float, *,
          transmit: np.ndarray, mode: str = "stochastic", max_layers: int = 8,
          min_throughput: float = 1.0 / 256.0, rng: np.random.Generator | None = None,
          roulette: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Leaf layers each ray passed, or -1 where it was blocked.

    Parameters
    ----------
    scene : AOScene
    origins, dirs : (r, 3) float32
    max_distance, bias : float
        Metres; a ray that travels ``max_distance`` escapes.
    transmit : (3,) float
        RGB kept per leaf layer.
    mode : str
        One of :data:`TRANSMISSION_MODES`.
    max_layers : int
        A ray that would pass more leaves counts as blocked.
    min_throughput : float
        "product": a ray whose brightest channel falls below this counts as blocked.
    rng : numpy.random.Generator
        Roulette draws ("stochastic").
    roulette : (r,) float, optional
        Uniforms for each ray's first roulette draw (stratified per point by the
        caller); later draws come from ``rng``.

    Returns
    -------
    layers : (r,) int8
    queries : int
        Embree queries issued.
    """
    r = len(origins)
    layers = np.zeros(r, np.int8)
    if scene.embree is None or r == 0:
        return layers, 0
    tau = float(np.max(transmit))
    max_layers = _effective_layers(transmit, mode, max_layers, min_throughput)
    if not scene.has_leaves or tau <= 0.0 or max_layers <= 0:
        occ = scene.embree.run(origins, dirs, dists=np.full(r, max_distance, np.float32), query="OCCLUDED")
        layers[occ >= 0] = _BLOCKED
        return layers, r
    queries = 0
    if mode == "stochastic":
        # the first roulette draw is made before casting: a ray that will not pass its first leaf
        # is blocked by whatever it meets first, leaf or bark, which Embree's occlusion query answers
        first = roulette if roulette is not None else rng.random(r)
        stop = np.flatnonzero(first >= tau)
        if len(stop):
            occ = scene.embree.run(_take(origins, stop), _take(dirs, stop),
                                   dists=np.full(len(stop), max_distance, np.float32), query="OCCLUDED")
            layers[stop[occ >= 0]] = _BLOCKED
            queries += len(stop)
        live = np.flatnonzero(first < tau)
        if len(live) == 0:
            return layers, queries
        org, d = _take(origins, live), _take(dirs, live)
    else:
        live, org, d = np.arange(r), origins, dirs
    remaining = np.full(len(live), max_distance, np.float32)
    last = np.full(len(live), -1, np.int64)  # leaf hit last: a re-hit of it is a precision artefact
    passed = mode == "stochastic"  # the first leaf of these rays passes (drawn above)
    for _ in range(2 * max_layers + 2):
        prim = scene.embree.run(org, d, dists=remaining.copy())
        queries += len(live)
        h = np.flatnonzero(prim >= 0)
        if len(h) == 0:
            return layers, queries
        prim = prim[h].astype(np.int64)
        bark = prim < scene.n_bark
        layers[live[h[bark]]] = _BLOCKED
        leaf = np.flatnonzero(~bark)
        h, prim = h[leaf], prim[leaf]
        new = prim != last[h]
        ids = live[h]
        if passed:
            survive = np.ones(len(h), bool)
            passed = False
        elif mode == "stochastic":
            survive = ~new | (rng.random(len(h)) < tau)
        else:
            survive = np.ones(len(h), bool)
        k = layers[ids].astype(np.int64) + new
        over = k > max_layers
        go = survive & ~over
        layers[ids[~go]] = _BLOCKED
        layers[ids[go]] = k[go]
        h, prim = h[go], prim[go]
        if len(h) == 0:
            return layers, queries
        o, dd = _take(org, h), _take(d, h)
        step = hit_distance(scene, prim, o, dd) + np.float32(bias)
        live, org, d = live[h], o + dd * step[:, None], dd
        remaining, last = remaining[h] - step, prim
        keep = remaining > 0
        if not keep.all():
            keep = np.flatnonzero(keep)
            live, org, d, remaining, last = live[keep], _take(org, keep), _take(d, keep), remaining[keep], last[keep]
        if len(live) == 0:
            return layers, queries
    layers[live] = _BLOCKED  # ran out of iterations (cannot happen with the bound above)
    return layers, queries


def _effective_layers(transmit, mode: str, max_layers: int, min_throughput: float) -> int:
    """``max_layers``, cut for "product" where the throughput falls below ``min_throughput``."""
    tau = float(np.max(transmit))
    if mode == "product" and 0 < tau < 1 and min_throughput > 0:
        return min(max_layers, int(np.floor(np.log(min_throughput) / np.log(tau))))
    return max_layers


def _fast_mode(scene: AOScene, transmit, mode: str, max_layers: int) -> str:
    """The compiled path's mode: "opaque" where :func:`trace` takes the occlusion query only."""
    if not scene.has_leaves or float(np.max(transmit)) <= 0.0 or max_layers <= 0:
        return "opaque"
    return mode


def _take(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Rows ``idx`` of a (r, 3) array, or ``a`` itself when ``idx`` is every row.

    ``np.take`` along axis 0 gathers rows about 8x faster than ``a[idx]``."""
    return a if len(idx) == len(a) else np.take(a, idx, axis=0)


def _weight_table(transmit: np.ndarray, mode: str, max_layers: int) -> np.ndarray:
    """(max_layers + 2, 3) float64: row 0 for blocked rays, row k + 1 for ``k`` layers."""
    transmit = np.asarray(transmit, dtype=np.float64)
    tau = float(transmit.max())
    factor = transmit / tau if (mode == "stochastic" and tau > 0) else transmit
    k = np.arange(max_layers + 1)[:, None]
    return np.vstack([np.zeros((1, 3)), factor[None, :] ** k])


def _chunk(scene, origins, axes, rays, sampling, seed, max_distance, bias, transmit, mode, max_layers,
           min_throughput, table, want=None, stride=1):
    """Sum and sum of squares (per channel), query count and first hits (``want``) of one chunk of points."""
    rng = np.random.default_rng(seed)
    p = len(origins)
    on_gpu = getattr(scene, "gpu", None) is not None
    if (on_gpu or scene.fast is not None) and sampling in SHIFTED_METHODS:
        layers = _effective_layers(transmit, mode, max_layers, min_throughput)
        if on_gpu:
            from .gpu import cast_counts as gpu_cast_counts
        cast = gpu_cast_counts if on_gpu else cast_counts
        hits = None
        got = cast(scene.gpu if on_gpu else scene.fast, origins, axes, rays, sampling, rng, n_bark=scene.n_bark,
                   max_distance=max_distance, bias=bias, tau=float(np.max(transmit)),
                   mode=_fast_mode(scene, transmit, mode, layers), max_layers=layers,
                   roulette_step=_ROULETTE_STEP if STRATIFIED_ROULETTE else None, rows=len(table),
                   **({} if want is None else {"want": want, "stride": stride}))
        counts, queries = got[0].astype(np.float64), got[1]
        if want is not None:
            hits = got[2]
        return counts @ table, counts @ (table * table), queries, hits
    d = hemisphere_directions(axes, rays, sampling, rng)
    o = np.repeat(origins.astype(np.float32), rays, axis=0)
    roulette = None
    if mode == "stochastic" and STRATIFIED_ROULETTE:
        # a third lattice coordinate: each point's first roulette draws are spread evenly
        roulette = _roulette_base(rays)[None, :] + rng.random((p, 1))
        roulette = (roulette - np.floor(roulette)).ravel()
    layers, queries = trace(scene, o, d, max_distance, bias, transmit=transmit, mode=mode,
                            max_layers=max_layers, min_throughput=min_throughput, rng=rng,
                            roulette=roulette)
    # per point, how many rays ended with each layer count (row 0: blocked), then the weights
    rows = len(table)
    key = layers.reshape(p, rays).astype(np.intp)
    key += (1 + rows * np.arange(p, dtype=np.intp))[:, None]
    counts = np.bincount(key.ravel(), minlength=p * rows).reshape(p, rows).astype(np.float64)
    return counts @ table, counts @ (table * table), queries, None


@lru_cache(maxsize=8)
def _roulette_base(rays: int) -> np.ndarray:
    out = np.arange(rays) * _ROULETTE_STEP
    out.setflags(write=False)
    return out


def round_sizes(rays: int, min_rays: int | None) -> list[int]:
    """Rays per round: ``min_rays``, then doubling each point's total up to ``rays``.

    ``min_rays=None`` (or >= rays): one round of ``rays``.
    """
    if min_rays is None or min_rays >= rays:
        return [int(rays)]
    sizes, total = [int(min_rays)], int(min_rays)
    while total < rays:
        step = min(total, rays - total)
        sizes.append(step)
        total += step
    return sizes


def accessibility(scene: AOScene, origins: np.ndarray, axes: np.ndarray, *, rays: int, sampling: str,
                  rng: np.random.Generator, max_distance: float, bias: float, transmit=None,
                  max_layers: int = 8, min_throughput: float = 1.0 / 256.0, mode: str = "product",
                  min_rays: int | None = None, target_error: float | None = None, threads: int = 0,
                  progress=None, record: HitRecord | None = None) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Monte Carlo cosine-weighted accessibility of points.

    Parameters
    ----------
    scene : AOScene
    origins : (p, 3) float
        Ray origins, already offset from the surface.
    axes : (p, 3) float
        Unit hemisphere axes.
    rays : int
        Rays per point (the most, with ``target_error``).
    sampling : str
        One of :data:`~vegbake.bake.ao.sampling.SAMPLING_METHODS`.
    rng : numpy.random.Generator
        Draws the base seed.
    max_distance, bias : float
        Metres.
    transmit : (3,) float, optional
        RGB kept per leaf layer; default the default leaf's.
    max_layers : int
    min_throughput : float
    mode : str
        One of :data:`TRANSMISSION_MODES`.
    min_rays : int, optional
        Rays of the first round; None: one round of ``rays``.
    target_error : float, optional
        A point stops after a round once its standard error is at most this.
    threads : int
        Casting threads; 0: one per CPU core.  The result does not depend on it.
    progress : vegbake.progress.Progress, optional
        Advanced by rays cast; its total is set to what is done plus this
        call's rays, and re-estimated after each round.
    record : HitRecord, optional
        Record the first hits of every ``record.stride``-th ray of the points in
        ``record.want`` into ``record.hits`` (the compiled path, one round; the
        values are the same bits as without).

    Returns
    -------
    values : (p, 3) float64
        In [0, 1].
    stderr : (p,) float64
        Standard error of each point's mean (channel-averaged sample variance,
        with one pseudo-sample of variance 1/4 so that a point whose rays all
        agree is not taken as exact).
    queries : int
    rays_per_point : (p,) int64
    """
    origins = np.asarray(origins, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64)
    if transmit is None:
        transmit = leaf_hit_transmittance(DEFAULT_LEAF_TRANSMITTANCE)
    transmit = np.asarray(transmit, dtype=np.float64)
    p = len(origins)
    sizes = round_sizes(int(rays), min_rays)
    if target_error is None:
        sizes = [int(rays)]
    if record is not None:
        assert len(sizes) == 1 and scene.fast is not None and getattr(scene, "gpu", None) is None \
            and sampling in SHIFTED_METHODS, "first hits are recorded by the compiled path in one round"
        rank = np.cumsum(record.want) - 1  # each wanted point's row of the record
        record.hits = np.empty((int(np.count_nonzero(record.want)), -(-int(rays) // record.stride)), np.int32)
    table = _weight_table(transmit, mode, max_layers)
    s1 = np.zeros((p, 3))
    s2 = np.zeros((p, 3))
    n = np.zeros(p, np.int64)
    active = np.arange(p)
    base = int(rng.integers(0, 2 ** 63 - 1))
    threads = threads or (os.cpu_count() or 1)
    queries = 0
    if progress is not None:
        progress.total = progress.done + p * sizes[0]
    with ThreadPoolExecutor(max(1, threads)) as pool:
        for j, size in enumerate(sizes):
            chunk_rays = GPU_CHUNK_RAYS if getattr(scene, "gpu", None) is not None else CHUNK_RAYS
            per = max(1, min(chunk_rays // size, max(MIN_CHUNK_RAYS // size, -(-len(active) // MIN_CHUNKS))))
            starts = range(0, len(active), per)

            def job(c, a, size=size, j=j, per=per):
                if progress is not None:
                    progress.update(0)  # a bar that was cancelled (vegbake.aside) raises here
                ids = active[a:a + per]
                want = None if record is None else record.want[ids]
                out = _chunk(scene, origins[ids], axes[ids], size, sampling, [base, j, c], max_distance, bias,
                             transmit, mode, max_layers, min_throughput, table, want,
                             1 if record is None else record.stride)
                if want is not None and out[3] is not None and len(out[3]):
                    record.hits[rank[ids][want]] = out[3]
                if progress is not None:
                    progress.update(len(ids) * size)
                return out

            every = len(active) == p  # active is 0..p-1: chunks are slices
            for c, (a, (t1, t2, q, _)) in enumerate(zip(starts, pool.map(job, range(len(starts)), starts))):
                ids = slice(a, a + per) if every else active[a:a + per]
                s1[ids] += t1
                s2[ids] += t2
                n[ids] += size
                queries += q
            stderr = _stderr(s1[active], s2[active], n[active])
            if j + 1 < len(sizes):
                active = active[stderr > target_error]
                if progress is not None:
                    progress.total = progress.done + len(active) * sizes[j + 1]
            if len(active) == 0:
                break
    mean = s1 / n[:, None]
    return np.clip(mean, 0.0, 1.0), _stderr(s1, s2, n), queries, n


def _stderr(s1: np.ndarray, s2: np.ndarray, n: np.ndarray) -> np.ndarray:
    nf = n.astype(np.float64)
    mean = s1 / nf[:, None]
    var = np.maximum(s2 / nf[:, None] - mean * mean, 0.0).mean(axis=1)
    return np.sqrt((var * nf + 0.25) / ((nf + 1.0) * nf))
