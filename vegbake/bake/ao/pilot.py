"""The AO pilot: how many rays per point a bake needs for its target error, and the pilot's own
estimates of the points it cast, which the bake keeps instead of casting those points again.

The pilot casts a random subset of the bake's slots twice, with independent randomisations, at
two ray counts; half the mean squared difference of the two estimates is the variance of one
(docs/ao.md, "How many rays").  Its ray count scatters from seed to seed with the subset, so the
target sits below the 2 % limit by the margin that scatter needs (bench/bench_ao_pilot.py).  The
second level's subset is large (:data:`PILOT_POINTS`), which narrows that scatter (on ``paper``
at one target, 187-199 rays over 16 seeds against 175-202 with 2000 points), and its two
estimates of each point, averaged, are as good as the bake's own estimate of it wherever the
bake's ray count is at most ``2 ** (1 / (2 alpha))`` times the level's: there the bake takes them
(``reuse``) and casts only the other points, so a pilot point costs ``2 x 128 - N`` rays beyond
the bake's own (on ``paper`` the pilot's net cost is 0.78 M rays, the 2000-point pilot's 0.64 M).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from . import cast as _cast
from .fast import HitRecord

__all__ = ["auto_rays", "PILOT_RAYS", "PILOT_POINTS", "PILOT_LO_POINTS", "reusable"]

#: Ray counts of the two pilot levels of :func:`auto_rays`.
PILOT_RAYS = (32, 128)
#: Points of the pilot's second level, at most (bench/bench_ao_pilot.py, bench/ao_pilot_reuse.json:
#: 8000 instead of 2000 narrow the rays it picks, so that the target sits at 1.90 % instead of 1.85 %
#: with the worst of 16 seeds still under 2 %; their estimates are kept by the bake, see :func:`reusable`).
PILOT_POINTS = 8000
#: Points of the first level (which only fits the exponent ``alpha``), at most.
PILOT_LO_POINTS = 2000
#: Whether :func:`~vegbake.bake.ao.stage.bake_ao` keeps the pilot's estimates (:func:`reusable`);
#: bench/bench_ao_pilot.py ``--bake`` switches it off for the pilot before.
REUSE = True
#: A tree's slots per pilot point of the second level, at least: a small tree's pilot stays a
#: small share of its bake (its points are cast at ``2 x`` the level's rays, more than the bake's).
SLOTS_PER_PILOT_POINT = 16


def pilot_points(p: int, sample: int | None = None) -> tuple[int, int]:
    """Points of the pilot's two levels for ``p`` slots: (first, second).

    The second level: ``sample`` if given, else :data:`PILOT_POINTS`, at most ``p / 16`` but
    at least 500 (and at most ``p``); the first: at most :data:`PILOT_LO_POINTS` of those.
    """
    if sample is not None:
        hi = int(min(sample, p))
    else:
        hi = int(min(max(p // SLOTS_PER_PILOT_POINT, 500), PILOT_POINTS, p))
    return int(min(hi, PILOT_LO_POINTS)), hi


def auto_rays(scene, origins: np.ndarray, axes: np.ndarray, target_rms: float, *,
              rng: np.random.Generator, sample: int | None = None, max_rays: int = 1024, min_rays: int = 8,
              reuse: dict | None = None, record: tuple[np.ndarray, Callable[[int], int]] | None = None,
              **kw) -> dict:
    """The ray count whose expected RMS error over ``origins`` is ``target_rms``, from a pilot.

    A random subset of the points is cast twice, with independent randomisations, at each of
    :data:`PILOT_RAYS` rays (the second level is twice the first instead when the first is
    already within 2x of the target): the first level on up to :data:`PILOT_LO_POINTS` of the
    subset, the second on all of it (:func:`pilot_points`).  Half the mean squared difference of
    the two estimates is the variance of one estimate (unbiased for randomised QMC as for plain
    Monte Carlo, and pooled over many points, so that it is precise although each point has one
    degree of freedom).  The error falls as ``rays ** -alpha``; ``alpha`` is fitted from the two
    levels (0.57-0.76 on the example trees), and the ray count is extrapolated from the larger
    level.

    Parameters
    ----------
    scene : AOScene
    origins, axes : (p, 3) float
        The points of the bake (a point may be listed more than once: weights).
    target_rms : float
    rng : numpy.random.Generator
    sample : int, optional
        Points of the second level; None: :func:`pilot_points`.
    max_rays, min_rays : int
        Bounds of the result.
    reuse : dict, optional
        Filled with the second level's estimates: ``index`` (m,) int64, the rows of ``origins``
        cast; ``values`` (m, 3) float64, the mean of each one's two estimates; ``stderr`` (m,),
        the standard error of that mean from the two estimates' own (the kind
        :func:`~vegbake.bake.ao.cast.accessibility` gives, which the smoothing's noise guard reads);
        ``rays`` (int), the rays of each estimate; and with
        ``record``, ``hits`` (k, w) int32 with ``hit_rows`` (k,) int64, the first hits of the
        first estimate's recorded rays and the entry of ``index`` each row belongs to.
    record : (want (p,) bool, stride_of) , optional
        Record the first hits of the second level's first estimate of the points ``want`` marks,
        every ``stride_of(rays)``-th ray (the compiled path, as :func:`~.cast.accessibility`).
    **kw
        Passed to :func:`~.cast.accessibility` (``sampling``, ``max_distance``, ``bias``,
        ``transmit``, ``mode``, ``threads``...).

    Returns
    -------
    dict
        ``rays`` (the count), ``pilot_rms`` ({rays: estimated RMS}), ``alpha``,
        ``queries`` (pilot queries), ``points`` ([first, second] level's points).
    """
    p = len(origins)
    n_lo, n_hi = pilot_points(p, sample)
    idx = rng.choice(p, size=n_hi, replace=False) if p > n_hi else np.arange(p)
    est, queries = {}, 0

    def level(n, m, rec=None):
        nonlocal queries
        # both estimates in one call: every point has its own randomisation, so the two copies
        # of a point are independent
        o, a = origins[idx[:m]], axes[idx[:m]]
        v, se, q, _ = _cast.accessibility(scene, np.concatenate([o, o]), np.concatenate([a, a]), rays=n, rng=rng,
                                         record=rec, **kw)
        queries += q
        est[n] = float(np.sqrt(0.5 * np.mean((v[:m] - v[m:]) ** 2)))
        return v[:m], v[m:], se[:m], se[m:]

    lo, hi = PILOT_RAYS
    level(lo, n_lo)
    if est[lo] <= 2.0 * target_rms:  # close already: a nearer second level costs less
        hi = 2 * lo
    rec = None
    if record is not None:
        want, stride_of = record
        w = np.zeros(2 * len(idx), bool)
        w[:len(idx)] = np.asarray(want, bool)[idx]
        rec = HitRecord(w, max(1, int(stride_of(hi))))
    v1, v2, se1, se2 = level(hi, len(idx), rec)
    if reuse is not None:
        reuse.update(index=np.asarray(idx, np.int64), values=0.5 * (v1 + v2), rays=int(hi),
                     stderr=0.5 * np.sqrt(se1 * se1 + se2 * se2))
        if rec is not None:
            reuse.update(hits=rec.hits, hit_rows=np.flatnonzero(rec.want[:len(idx)]))
    if est[hi] <= 0.0:
        return {"rays": int(min_rays), "pilot_rms": est, "alpha": None, "queries": queries, "points": [n_lo, n_hi]}
    alpha = float(np.log(max(est[lo], 1e-12) / est[hi]) / np.log(hi / lo))
    alpha = min(max(alpha, 0.4), 0.9)
    # the count is for every slot at N rays, although the kept points are better (their pair
    # means): spending that on fewer rays elsewhere was measured and not kept (docs/ao.md)
    rays = int(np.ceil(hi * (est[hi] / target_rms) ** (1.0 / alpha)))
    return {"rays": int(min(max(rays, min_rays), max_rays)), "pilot_rms": est, "alpha": alpha, "queries": queries,
            "points": [n_lo, n_hi]}


def reuse_limit(pilot_rays: int, alpha: float) -> float:
    """The most rays per point for which the mean of two ``pilot_rays``-ray estimates is at least as
    good as one estimate: ``pilot_rays * 2 ** (1 / (2 alpha))``."""
    return float(pilot_rays) * 2.0 ** (1.0 / (2.0 * float(alpha)))


def reusable(pilot: dict, rays: int) -> bool:
    """Whether the pilot's averaged pair of ``pilot_rays``-ray estimates is at least as good as one
    ``rays``-ray estimate: ``rays <= pilot_rays * 2 ** (1 / (2 alpha))`` (the variance of one
    falls as ``rays ** (-2 alpha)``; the pair's mean has half a single one's)."""
    alpha = pilot.get("alpha")
    if alpha is None:
        return True  # the pilot saw no error at all
    hi = max(int(k) for k in pilot["pilot_rms"])
    return rays <= reuse_limit(hi, float(alpha))


def reused_points(reuse: dict, slot_point: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bake's points the pilot's estimates stand for, and the points left to cast.

    Parameters
    ----------
    reuse : dict
        Filled by :func:`auto_rays` (its ``index`` rows are slots).
    slot_point : (s,) int64
        Each slot's point (twins share one).
    q : int
        Points of the bake.

    Returns
    -------
    done : (d,) int64
        The points the pilot cast (sorted, each once).
    entry : (d,) int64
        The entry of ``reuse["index"]`` each one's estimate is taken from (its first slot's).
    rest : (q - d,) int64
        The other points (sorted).
    """
    done, entry = np.unique(np.asarray(slot_point)[reuse["index"]], return_index=True)
    keep = np.ones(q, bool)
    keep[done] = False
    return done.astype(np.int64), entry.astype(np.int64), np.flatnonzero(keep)


def merged_hits(reuse: dict, want: np.ndarray, slot_point: np.ndarray, done: np.ndarray, entry: np.ndarray,
                rest: np.ndarray, rest_hits: np.ndarray) -> np.ndarray:
    """The first hits of every wanted point: the bake's for ``rest``, the pilot's for ``done``.

    Parameters
    ----------
    reuse : dict
        With ``hits`` and ``hit_rows`` (:func:`auto_rays` with ``record``).
    want : (q,) bool
        The points recorded.
    slot_point : (s,) int64
    done, entry, rest : int64
        From :func:`reused_points`.
    rest_hits : (want[rest].sum(), k) int32
        The bake's record of the wanted points of ``rest``.

    Returns
    -------
    (want.sum(), k) int32
        Row ``i`` for the ``i``-th wanted point; -2 pads the shorter records (a ray not recorded).
        A pilot record wider than ``k`` keeps every ``j``-th of its columns, ``j = ceil(k_pilot / k)``
        (rays spread over the whole lattice as the bake's stride spreads its own), so the array is
        no wider than the bake's.
    """
    want = np.asarray(want, bool)
    rank = np.cumsum(want) - 1
    k = max(int(rest_hits.shape[1]), 1)
    p_hits = reuse["hits"][:, ::-(-reuse["hits"].shape[1] // k)] if reuse["hits"].shape[1] > k else reuse["hits"]
    out = np.full((int(want.sum()), k), -2, np.int32)
    out[rank[rest[want[rest]]], :rest_hits.shape[1]] = rest_hits
    used = np.zeros(len(reuse["index"]), bool)
    used[entry] = True
    rows = reuse["hit_rows"]
    sel = used[rows]
    point = np.asarray(slot_point)[reuse["index"][rows[sel]]]
    out[rank[point], :p_hits.shape[1]] = p_hits[sel]
    return out
