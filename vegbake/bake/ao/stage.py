"""The AO stage: options, result, and :func:`bake_ao` (points -> scene -> rays -> slots).

Each baked slot (trunk vertex, leaf vertex front and back) integrates
cosine-weighted visibility over its hemisphere.  Bark blocks a ray; a leaf
passes it on tinted (:mod:`.cast`), so light that reaches the bark through
several leaf layers is dim and green (paper fig. 4).  The maths, sources and
measured defaults are in ``docs/ao.md`` and ``docs/accuracy.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import BakeError, OptionsError
from ...pipeline import Context
from ...tree import Mesh
from .cast import (DEFAULT_LEAF_COLOR, DEFAULT_LEAF_TRANSMITTANCE, TRANSMISSION_MODES, accessibility,
                   leaf_hit_transmittance)
from .fast import HitRecord, has_cast_hits
from . import pilot as _pilot
from .pilot import PILOT_RAYS, auto_rays, merged_hits, pilot_points, reusable, reused_points
from .points import bake_points, unit
from .sampling import SAMPLING_METHODS, SHIFTED_METHODS, invalid_sampling
from .gpu import DEVICES, resolve_device
from .scene import build_scene
from .smooth import SMOOTHING_NOISE_SIGMAS, SMOOTHING_NORMAL_POWER, smooth_vertex_values

__all__ = ["AOOptions", "AOResult", "bake_ao", "ray_lengths", "cone_accessibility",
           "MAX_DISTANCE_FRACTION", "BIAS_FRACTION"]

STAGE = "ao"

#: ``max_distance=None`` means this fraction of the diagonal of the bounding box
#: of trunk and leaves (a ray longer than the diagonal cannot hit the tree, so
#: 1.0 would be "unlimited").  Measured in docs/accuracy.md.
MAX_DISTANCE_FRACTION = 0.5

#: ``bias=None`` means this fraction of the bounding-box diagonal: ray origins
#: are moved this far along the normal, and re-cast rays this far past a leaf.
BIAS_FRACTION = 1e-5


def _int_at_least(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise OptionsError(f"{name} must be an integer >= {low}, got {value!r}", stage=STAGE)


@dataclass(frozen=True)
class AOOptions:
    """Options of the AO bake.

    Attributes
    ----------
    rays : int or None
        Rays per point (per side for leaves); the most per point with
        ``target_error``.  None (the default): as many as the tree needs for
        ``target_rms``, measured by a pilot (:func:`~vegbake.bake.ao.pilot.auto_rays`).
    target_rms : float
        With ``rays=None``: the RMS error (against a converged bake) the ray
        count is chosen for.  The default, 1.90 %, keeps the worst of 16 pilot
        seeds under the 2 % limit (docs/ao.md, "How many rays").
    max_distance : float or None
        Rays longer than this (metres) count as unoccluded (with the tint they
        gathered).  None: ``MAX_DISTANCE_FRACTION`` of the tree's bounding-box
        diagonal.
    sampling : str
        One of :data:`~vegbake.bake.ao.sampling.SAMPLING_METHODS`; "lattice"
        (default) measured the lowest error per ray.
    transmission : str
        Leaf model, one of :data:`~vegbake.bake.ao.cast.TRANSMISSION_MODES`:
        "stochastic" (default, Russian roulette: about one query per ray) or
        "product" (one query per leaf layer, less variance).
    target_error : float or None
        Adaptive sampling: cast ``min_rays`` first, then double a point's rays
        (up to ``rays``) while its standard error is above this.  None (the
        default): every point gets ``rays`` (measured: on the trees we bake,
        stopping early costs more than it saves; docs/accuracy.md).
    min_rays : int
        First round of the adaptive sampling.
    share_cards : bool
        Let the vertices of each small flat leaf card share one point at its
        centre (4x fewer leaf points).  Off by default: measured, the AO varies
        across a card where leaves overlap (docs/accuracy.md).
    smoothing : int
        Passes of noise-guarded 1-ring averaging after the bake
        (:func:`~vegbake.bake.ao.smooth.smooth_vertex_values`); 0 (default)
        disables it: it helps below ~32 rays and costs accuracy above.
    max_layers : int
        Leaf layers a ray may pass through; a ray that would need more counts as
        blocked (error at most ``tau ** max_layers`` per ray).
    bias : float or None
        Self-intersection offset in metres.  None: ``BIAS_FRACTION`` of the
        bounding-box diagonal.
    min_throughput : float
        "product": a ray whose brightest transmitted channel falls below this
        counts as blocked (1/256 is below one step of an 8-bit vertex colour).
    threads : int
        Casting threads (Embree's queries release the GIL); 0 (default): one
        per CPU core.  The result does not depend on it.
    device : str
        "cpu" (default: Embree), "gpu" (wgpu compute, :mod:`~vegbake.bake.ao.gpu`;
        any adapter, software included) or "auto" (the GPU where a hardware
        adapter exists, else the CPU).  Same estimator on both, equal within
        Monte Carlo noise, not bit for bit: the CPU default keeps one input's
        output the same on every machine.
    """

    rays: int | None = None
    target_rms: float = 0.019
    max_distance: float | None = None
    sampling: str = "lattice"
    transmission: str = "stochastic"
    target_error: float | None = None
    min_rays: int = 32
    share_cards: bool = False
    smoothing: int = 0
    max_layers: int = 8
    bias: float | None = None
    min_throughput: float = 1.0 / 256.0
    threads: int = 0
    device: str = "cpu"

    def __post_init__(self):
        if self.sampling not in SAMPLING_METHODS:
            raise invalid_sampling(self.sampling)
        if self.transmission not in TRANSMISSION_MODES:
            raise OptionsError(f"transmission {self.transmission!r} is invalid, it must be one of "
                               + ", ".join(repr(m) for m in TRANSMISSION_MODES), stage=STAGE)
        if self.rays is not None and (isinstance(self.rays, bool) or not isinstance(self.rays, (int, np.integer))
                                      or self.rays < 1):
            raise OptionsError(f"rays must be a positive integer or None (automatic), got {self.rays!r}",
                               stage=STAGE)
        if not (np.isfinite(self.target_rms) and 0 < self.target_rms < 1):
            raise OptionsError(f"target_rms must be in (0, 1), got {self.target_rms!r}", stage=STAGE)
        _int_at_least("min_rays", self.min_rays, 1)
        _int_at_least("smoothing", self.smoothing, 0)
        _int_at_least("max_layers", self.max_layers, 0)
        _int_at_least("threads", self.threads, 0)
        if self.target_error is not None and not (np.isfinite(self.target_error) and self.target_error > 0):
            raise OptionsError(f"target_error must be a positive number or None, got {self.target_error!r}",
                               stage=STAGE)
        if self.max_distance is not None and not (np.isfinite(self.max_distance) and self.max_distance > 0):
            raise OptionsError(
                f"max_distance must be a positive number of metres or None, got {self.max_distance!r}",
                stage=STAGE)
        if self.bias is not None and not (np.isfinite(self.bias) and self.bias >= 0):
            raise OptionsError(f"bias must be >= 0 metres or None, got {self.bias!r}", stage=STAGE)
        if self.device not in DEVICES:
            raise OptionsError(f"device {self.device!r} is invalid, it must be one of "
                               + ", ".join(repr(d) for d in DEVICES), stage=STAGE)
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
        Embree queries issued (each leaf layer a ray goes on through is one more).
    seconds : float
        Wall time of the bake.
    points : int
        Distinct points cast from (slots at one position and hemisphere share one).
    primary_rays : int
        Rays started from the points.
    rays : int
        Rays per point used (chosen by the pilot with ``rays=None``).
    pilot : dict or None
        With ``rays=None``: the pilot's estimates (:func:`~vegbake.bake.ao.pilot.auto_rays`).
    leaves_bounce : (n_leaf, 2) float32 or None
        The one-bounce transfer factor of the leaves' front and back side
        (:func:`~vegbake.bake.bounce.bake_bounce`), set by the build's AO stage.
    bounce_hits : (m, k) int32 or None
        With ``bounce_rays``: the leaf face each of ``k`` of a leaf point's AO rays met first
        (-1: bark or nothing), one row per leaf point
        (:func:`~vegbake.bake.bounce.bounce_from_hits`).
    bounce_rows : (n_leaf, 2) int64 or None
        The row of ``bounce_hits`` of each leaf vertex's front and back side.
    """

    trunk: np.ndarray
    leaves_front: np.ndarray
    leaves_back: np.ndarray
    rays_cast: int
    seconds: float
    points: int = 0
    primary_rays: int = 0
    rays: int = 0
    pilot: dict | None = None
    leaves_bounce: np.ndarray | None = None
    bounce_hits: np.ndarray | None = None
    bounce_rows: np.ndarray | None = None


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
            leaf_color=DEFAULT_LEAF_COLOR, bounce_rays: int = 0) -> AOResult:
    """Bake translucency-aware per-vertex ambient occlusion.

    Parameters
    ----------
    trunk : Mesh
        Bark: blocks rays.
    leaves : Mesh or None
        Two-sided translucent leaves: each layer a ray passes keeps
        :func:`~vegbake.bake.ao.cast.leaf_hit_transmittance` of its light.
    options : AOOptions
    ctx : Context
        ``ctx.rng("ao")`` seeds the samples (same inputs, same output);
        a live progress bar via ``ctx.progress_bar``; warnings via ``ctx.warn``.
    leaf_transmittance : float
        Transmitted fraction of the dominant colour channel per leaf layer.
    leaf_color : (3,) float
        Leaf translucency colour (normalised by its maximum).
    bounce_rays : int
        Record the first hits of about this many of each leaf point's AO rays
        for the inter-leaf bounce (every ``stride``-th, of which the roulette
        keeps ``1 - tau``: ``stride = rays (1 - tau) // bounce_rays``), where
        the compiled path casts the AO in one round with enough rays; the AO
        is the same bits.  0: none.

    Returns
    -------
    AOResult
        ``trunk`` (n_trunk, 3), ``leaves_front`` and ``leaves_back`` (n_leaf, 3),
        float32 in [0, 1]; ``bounce_hits`` and ``bounce_rows`` where recorded.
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
    leaves = leaves if n_leaf else None
    leaf_mesh: Mesh = leaves if leaves is not None else trunk  # read only where n_leaf > 0

    max_distance, bias = ray_lengths(trunk, leaves, options)
    bad = unit(np.asarray(trunk.normals, dtype=np.float64))[1]
    if n_leaf:
        bad += unit(np.asarray(leaf_mesh.normals, dtype=np.float64))[1]
    ctx.warn(STAGE, "vertices with a zero or non-finite normal were baked facing +Y", bad)

    pts = bake_points(trunk, leaves, bias, max_distance=max_distance, share_cards=options.share_cards)
    device = resolve_device(options.device, options.sampling)
    scene = build_scene(trunk, leaves, device=device)
    q = len(pts.origins)
    rng = ctx.rng(STAGE)
    cast_kw: dict[str, Any] = dict(sampling=options.sampling, max_distance=float(max_distance), bias=float(bias), transmit=transmit,
                   max_layers=int(options.max_layers), min_throughput=float(options.min_throughput),
                   mode=options.transmission, threads=int(options.threads))
    pilot: dict | None = None
    reuse: dict | None = None
    rays = options.rays
    # with the roulette, a 1 - tau share of the recorded rays stops at its first leaf and is kept
    kept = 1.0 - float(np.max(transmit)) if options.transmission == "stochastic" else 1.0

    def stride_of(n: int) -> int:
        return int(int(n) * kept // bounce_rays) if bounce_rays > 0 else 0

    want = None  # the points whose first hits the bounce can take (the compiled path, one round)
    if (bounce_rays > 0 and n_leaf and leaf_mesh.n_faces and has_cast_hits() and scene.fast is not None
            and getattr(scene, "gpu", None) is None and options.target_error is None
            and options.sampling in SHIFTED_METHODS):
        want = np.zeros(q, bool)
        want[pts.slot_point[n_trunk:]] = True
    n_lo, n_hi = pilot_points(len(pts.slot_point))
    pilot_max = 2 * (n_lo * PILOT_RAYS[0] + n_hi * PILOT_RAYS[1])
    with ctx.progress_bar(STAGE, pilot_max if rays is None else q * int(rays), unit="ray") as bar:
        if rays is None:
            # the pilot's estimates stand in for the bake's where they are as good (not with rounds)
            reuse = {} if options.target_error is None and _pilot.REUSE else None
            slots = np.arange(len(pts.slot_point))
            pilot = auto_rays(scene, pts.origins[pts.slot_point], pts.axes[pts.slot_point],
                              float(options.target_rms), rng=rng, progress=bar, reuse=reuse,
                              record=None if want is None else (slots >= n_trunk, stride_of), **cast_kw)
            rays = pilot["rays"]
            ctx.log(STAGE, f"pilot: {rays} rays per point for {100 * options.target_rms:.2f} % RMS (estimated "
                           f"{', '.join(f'{100 * v:.2f} % at {k}' for k, v in pilot['pilot_rms'].items())})",
                    level=2)
            if reuse is not None and not reusable(pilot, int(rays)):
                reuse = None
        stride = stride_of(int(rays))
        if want is not None and stride < 1:
            want = None
        if reuse is not None and want is not None and "hits" not in reuse:
            reuse = None
        if pilot is not None:
            pilot["reused_points"] = 0
        if reuse is None:
            record = None if want is None else HitRecord(want, stride)
            values, stderr, cast, n = accessibility(
                scene, pts.origins, pts.axes, rays=int(rays), rng=rng, min_rays=int(options.min_rays),
                target_error=options.target_error, progress=bar, record=record, **cast_kw)
            hits = None if record is None else record.hits
        else:
            assert pilot is not None  # the pilot's estimates are reused
            done, entry, rest = reused_points(reuse, pts.slot_point, q)
            pilot["reused_points"] = int(len(done))
            record = None if want is None else HitRecord(want[rest], stride)
            v, se, cast, n_rest = accessibility(
                scene, pts.origins[rest], pts.axes[rest], rays=int(rays), rng=rng, progress=bar, record=record,
                **cast_kw)
            values, stderr, n = np.empty((q, 3)), np.empty(q), np.empty(q, np.int64)
            values[rest], stderr[rest], n[rest] = v, se, n_rest
            values[done], stderr[done], n[done] = reuse["values"][entry], reuse["stderr"][entry], 2 * reuse["rays"]
            hits = None
            if record is not None:
                assert want is not None and record.hits is not None
                hits = merged_hits(reuse, want, pts.slot_point, done, entry, rest, record.hits)
            reuse = record = None  # the pilot's and the bake's own records are merged into hits
    if pilot is not None:
        cast += pilot["queries"]
    values, stderr = values[pts.slot_point], stderr[pts.slot_point]
    if options.smoothing > 0:
        axes = np.concatenate([unit(np.asarray(trunk.normals, dtype=np.float64))[0]]
                              + ([unit(np.asarray(leaf_mesh.normals, dtype=np.float64))[0]] * 2 if n_leaf else []))
        if n_leaf:
            axes[n_trunk + n_leaf:] *= -1.0
        parts: list[tuple[Mesh, slice]] = [(trunk, slice(0, n_trunk))]
        if n_leaf:
            parts += [(leaf_mesh, slice(n_trunk, n_trunk + n_leaf)),
                      (leaf_mesh, slice(n_trunk + n_leaf, None))]
        values = np.concatenate([
            smooth_vertex_values(mesh.positions, mesh.faces, values[sl], options.smoothing, normals=axes[sl],
                                 normal_power=SMOOTHING_NORMAL_POWER, stderr=stderr[sl],
                                 noise_sigmas=SMOOTHING_NOISE_SIGMAS, weld_tolerance=bias)
            for mesh, sl in parts])
    trunk_ao = values[:n_trunk]
    front = values[n_trunk:n_trunk + n_leaf] if n_leaf else np.zeros((0, 3))
    back = values[n_trunk + n_leaf:] if n_leaf else np.zeros((0, 3))
    seconds = time.perf_counter() - t0
    primary = int(n.sum())
    ctx.log(STAGE, f"{n_trunk + 2 * n_leaf} slots as {q} points on the {device.upper()} ({pts.shared_twins} twins, "
                   f"{pts.shared_cards} card vertices shared), {primary / max(q, 1):.0f} rays per point, "
                   f"{cast} queries in {seconds:.2f} s ({cast / max(seconds, 1e-9) / 1e6:.2f} M rays/s)", level=2)

    def f32(a):
        a = np.clip(a, 0.0, 1.0)
        return np.ascontiguousarray(np.where(a < 1e-30, 0.0, a), dtype=np.float32)  # no float32 denormals

    rows = None
    if hits is not None:
        assert want is not None  # hits are recorded for the wanted points only
        rank = np.cumsum(want) - 1
        rows = rank[pts.slot_point[n_trunk:].reshape(2, n_leaf).T]
    return AOResult(trunk=f32(trunk_ao), leaves_front=f32(front), leaves_back=f32(back),
                    rays_cast=int(cast), seconds=float(seconds), points=int(q), primary_rays=primary,
                    rays=int(rays), pilot=pilot, bounce_hits=hits,
                    bounce_rows=rows)
