"""One bounce of light between leaves: a per-vertex, per-side transfer factor (``_VEGBAKE_BOUNCE``).

A leaf inside a crown is lit not only by the sun and sky it sees but by the other leaves it
sees, which reflect and transmit the light they receive.  The bake measures, for each leaf
vertex and side, the cosine-weighted fraction of its hemisphere that is covered by leaves,
each covering leaf weighted by the light that leaf receives (its own baked AO, the mean of
its two sides' luminance, as the fraction of the open sky's light reaching it):

    b = (1 / pi) * integral over the hemisphere of [first hit is a leaf] * A_hit * cos(theta)

estimated with cosine-distributed rays (the AO's Fibonacci lattice, shifted per point), so
``b`` is the mean of ``[leaf hit] * A_hit`` over the rays.  The shader turns it into
irradiance (docs/translucency.md §12):

    E_bounce = b * (rho + tau) * (E_sun / 4 + E_sky0)

where ``rho + tau`` is the leaves' reflectance plus transmittance, ``E_sun / 4`` the sun's
irradiance on a leaf of random orientation (1/2 the mean |cos|) times the half of it that
leaves on the side seen (reflected or transmitted), and ``E_sky0`` the sky irradiance fit's
constant term (the mean over orientations of the sky's irradiance on one side).  That is the
first term of the inter-leaf scattering of Cycles' path tracer (measured against it with
and without bounces in docs/translucency.md §12).

Where the AO casts through the compiled path, the bounce's rays are the AO's own: the AO's
rays are the same cosine-distributed lattice, shifted per point, from the same origins
(offset by the bias along the side's axis) over the same distance, so every
``stride``-th of a leaf point's AO rays is cast as a first-hit query and records the leaf it
meets (:class:`~vegbake.bake.ao.fast.HitRecord`); :func:`bounce_from_hits` weights those
hits with the leaves' AO once it is baked.  With the AO's roulette only the rays its first
draw stops at their first leaf are recorded (for them the first-hit query is the whole AO
query): each ray's direction is cosine-distributed whatever that draw (the point's lattice
shift, azimuth and roulette shift are independent), so the mean over the recorded rays is
the same estimator, on about ``1 - tau`` of them.  No separate pass: :func:`bake_bounce` remains
for the other casting paths (embreex, the GPU, adaptive rounds) and for fewer AO rays per
point than :data:`BOUNCE_RAYS`.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..tree import Mesh
from .ao.fast import first_hit, has_first_hit
from .ao.points import unit
from .ao.sampling import cosine_hemisphere, unit_square_samples
from .ao.scene import build_scene

__all__ = ["BOUNCE_RAYS", "bake_bounce", "bounce_from_hits", "hit_light", "LUMA"]

#: Rays per leaf vertex and side: the factor's noise is about 0.5 / sqrt(rays) of it per
#: vertex (binomial); 48 keeps it near 7 % (about 2 % of a leaf's light, where the bounce is
#: a third of it).  From the AO's rays: at least this many are kept on average (``paper``: 58).
BOUNCE_RAYS = 48

#: Rec. 709 luminance weights (the AO's luminance for the covering leaves' light).
LUMA = np.array([0.2126, 0.7152, 0.0722])

_CHUNK = 1 << 19


def bake_bounce(trunk: Mesh, leaves: Mesh, ao_front: np.ndarray, ao_back: np.ndarray, *,
                max_distance: float, bias: float, rng: np.random.Generator,
                rays: int = BOUNCE_RAYS, threads: int = 0) -> np.ndarray:
    """The one-bounce transfer factor of every leaf vertex's front and back side.

    Parameters
    ----------
    trunk : Mesh
        Bark: a ray that meets it first gathers nothing.
    leaves : Mesh
        The leaves (two-sided); ``n_leaf`` vertices.
    ao_front, ao_back : (n_leaf, 3) float
        The leaves' baked AO (linear RGB) of each side: the light a covering leaf receives.
    max_distance, bias : float
        Metres (the AO's ray length and origin offset): a ray that goes further escapes.
    rng : numpy.random.Generator
        Shifts each point's lattice (same seed, same output).
    rays : int
        Rays per vertex and side.
    threads : int
        Casting threads (embreex releases the GIL); 0: one per CPU.  Fixed chunks: the
        result does not depend on it.

    Returns
    -------
    (n_leaf, 2) float32
        ``b`` of the front (the normal's side) and back side, in [0, 1].
    """
    n_leaf = leaves.n_vertices
    out = np.zeros((n_leaf, 2), np.float32)
    if n_leaf == 0 or leaves.n_faces == 0:
        return out
    scene = build_scene(trunk if trunk.n_faces else None, leaves, device="cpu")
    if scene.embree is None:
        return out
    pos = np.asarray(leaves.positions, np.float64).reshape(-1, 3)
    nrm = unit(np.asarray(leaves.normals, np.float64).reshape(-1, 3))[0]
    origins = np.concatenate([pos + bias * nrm, pos - bias * nrm])      # (2 n_leaf, 3)
    axes = np.concatenate([nrm, -nrm])
    light_of = hit_light(leaves, ao_front, ao_back)                      # (n_faces,)
    u = unit_square_samples(len(origins), rays, "lattice", rng, dtype=np.float32)
    total = np.zeros(len(origins), np.float64)
    per = max(1, _CHUNK // rays)
    compiled = scene.fast is not None and has_first_hit()

    def chunk(s):
        sl = slice(s, min(s + per, len(origins)))
        d = cosine_hemisphere(u[sl], axes[sl].astype(np.float32)).reshape(-1, 3)
        o = np.repeat(origins[sl].astype(np.float32), rays, axis=0)
        if compiled:  # Embree 3 packets (about 1.35x less CPU than embreex), same hits but for ties
            prim = first_hit(scene.fast, o, d, max_distance)
        else:
            prim = np.asarray(scene.embree.run(np.ascontiguousarray(o), np.ascontiguousarray(d, dtype=np.float32),
                                               dists=np.full(len(o), max_distance, np.float32)), np.int64)
        leaf = prim >= scene.n_bark
        gathered = np.where(leaf, light_of[np.where(leaf, prim - scene.n_bark, 0)], 0.0)
        total[sl] = gathered.reshape(-1, rays).sum(axis=1)

    with ThreadPoolExecutor(max(1, threads or os.cpu_count() or 1)) as pool:
        list(pool.map(chunk, range(0, len(origins), per)))
    b = np.clip(total / rays, 0.0, 1.0)
    out[:, 0] = b[:n_leaf]
    out[:, 1] = b[n_leaf:]
    return out


def hit_light(leaves: Mesh, ao_front: np.ndarray, ao_back: np.ndarray) -> np.ndarray:
    """The light each leaf face receives: the mean over its vertices of both sides' AO luminance.

    Parameters
    ----------
    leaves : Mesh
    ao_front, ao_back : (n_leaf, 3) float

    Returns
    -------
    (n_faces,) float64
    """
    light = 0.5 * (np.asarray(ao_front, np.float64) @ LUMA + np.asarray(ao_back, np.float64) @ LUMA)
    faces = np.asarray(leaves.faces, np.int64).reshape(-1, 3)
    return light[faces].mean(axis=1)


def bounce_from_hits(leaves: Mesh, ao_front: np.ndarray, ao_back: np.ndarray, hits: np.ndarray) -> np.ndarray:
    """``b`` of points whose cosine-distributed rays' first hits were recorded (the AO's rays).

    Parameters
    ----------
    leaves : Mesh
    ao_front, ao_back : (n_leaf, 3) float
        The leaves' baked AO.
    hits : (m, k) int32
        Per point, the leaf face each of its ``k`` rays met first (-1: bark or nothing; -2: a
        ray not recorded, left out of the mean).

    Returns
    -------
    (m,) float64
        The mean over each point's recorded rays of ``[leaf hit] * A_hit``, in [0, 1] (0 for
        a point with none).
    """
    hits = np.asarray(hits)
    if hits.size == 0:
        return np.zeros(len(hits))
    light = np.append(hit_light(leaves, ao_front, ao_back), [0.0, 0.0])  # -1: nothing gathered, -2: no ray
    out = np.empty(len(hits))
    n = np.empty(len(hits))
    per = _CHUNK // hits.shape[1] + 1
    for a in range(0, len(hits), per):  # bounded temporaries
        h = hits[a:a + per]
        out[a:a + per] = light[h].sum(axis=1)
        n[a:a + per] = (h != -2).sum(axis=1)
    return np.clip(out / np.maximum(n, 1.0), 0.0, 1.0)
