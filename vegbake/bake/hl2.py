"""Half-Life 2 basis translucency maps for leaves (Kusternig §3.5, Habel et al. 2007).

For a light arriving from behind the viewed side, the light that comes out of a
texel ``x`` is the irradiance on the lit (far) surface -- ``max(0, n.l)`` from that
side's normal map times a horizon self-shadow term -- spread by the slab's multipole
transmittance profile ``T_d(r)`` for the local thickness ``d(x)``::

    t(x, l) = sum_x' K_d(x)(x - x') E(x', l),       E(x', l) = alpha(x') max(0, n(x').l) s(x', l)

It is stored as three coefficients per texel, ``t(x, l) ~ sum_i c_i(x) (l . b_i)``,
fitted by least squares over a grid of directions of the lit hemisphere.

Frames
------
Everything here is in the **lit side's** tangent frame: x along +u (image right),
y toward the top of the image (glTF / OpenGL normal maps, green up), z the lit
surface's outward normal, so the light has ``l_z > 0``.  The viewed side's frame is
the same with ``z -> -z`` (the back face of a mesh with the same UVs and MikkTSpace
tangents), so in the *viewed* side's frame the same coefficients are evaluated with
the mirrored basis ``(b_x, b_y, -b_z)`` and a light with ``l_z < 0`` (PHYSICS.md §1).

Fast path
---------
The fit is linear in ``E`` and the convolution is linear too, so ``E`` is projected
onto the basis per texel first and only three maps are convolved.  Texels whose
``E`` is exactly linear in ``l`` over the direction grid (no clamping, no shadow)
project in closed form, ``e_i = n . b_i``; only the others go through the per
direction sum.  The thickness-dependent kernel is written as
``K_d = T_tot(d) sum_r a_r(d) U_r`` (a rank-``r`` SVD of the normalised profiles
over the map's thickness range, or hat-function "levels"), so the convolution
is ``rank x 3`` FFT products.  See docs/translucency.md.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import BakeError
from .hl2_basis import (HL2_BASIS, HL2_BASIS_BACK, KERNEL_METHODS, HL2Options, SlabOptics,
                        hemisphere_directions, hl2_projection_matrix)
from .hl2_irradiance import horizon_shadow, horizon_tangents, irradiance, project_irradiance
from .hl2_kernels import (convolve_transmittance, kernel_basis, kernel_radius,
                          transmittance_kernels)
from .leafnormals import decode_normals, encode_normals, height_from_normals, normals_from_height

__all__ = [
    "HL2_BASIS",
    "HL2_BASIS_BACK",
    "HL2Options",
    "KERNEL_METHODS",
    "SlabOptics",
    "hemisphere_directions",
    "hl2_projection_matrix",
    "normals_from_height",
    "height_from_normals",
    "encode_normals",
    "decode_normals",
    "horizon_tangents",
    "horizon_shadow",
    "irradiance",
    "project_irradiance",
    "kernel_radius",
    "transmittance_kernels",
    "kernel_basis",
    "convolve_transmittance",
    "bake_hl2",
    "evaluate_hl2",
    "transmitted_reference",
    "transmitted_bruteforce",
    "hl2_relative_rms",
    "hl2_error",
]

# --------------------------------------------------------------------------- the bake

def _thickness_range(thickness, mask):
    t = np.asarray(thickness, np.float64)
    inside = t[np.asarray(mask) > 0] if mask is not None else t.reshape(-1)
    if inside.size == 0:
        raise BakeError("the leaf mask is empty (alpha is 0 everywhere)", stage="hl2",
                        fix="check the albedo's alpha channel")
    if not np.all(np.isfinite(inside)) or inside.min() <= 0:
        raise BakeError(f"thickness inside the leaf must be finite and > 0 mm (min {inside.min():.4g})",
                        stage="hl2", fix="check the thickness map and its --thickness-range")
    return float(inside.min()), float(inside.max())


def bake_hl2(normals, height, thickness, mask, texel_mm: float, slab: SlabOptics,
             options: HL2Options = HL2Options(), *, thickness_range=None, report=None):
    """HL2 transmission coefficients for light arriving through the lit side.

    Parameters
    ----------
    normals : (H, W, 3) float
        Unit normals of the lit side (its own frame, see the module notes).
    height : (H, W) float or None
        Height of the lit side along its outward normal (mm), for self-shadowing.
    thickness : (H, W) float
        mm.
    mask : (H, W) float
        Leaf coverage (alpha) in [0, 1].
    texel_mm : float
    slab : SlabOptics
    options : HL2Options, optional
    thickness_range : (float, float), optional
        Kernel thickness range; the map's range inside the mask by default.
    report : dict, optional
        Filled with timings and counts.

    Returns
    -------
    (H, W, 3) float32
        ``c_i``: ``t(l) = sum_i c_i (l_lit . b_i)``.
    """
    o = options
    normals = np.asarray(normals, np.float32)
    if normals.ndim != 3 or normals.shape[-1] != 3:
        raise BakeError(f"normals must be (H, W, 3), got {normals.shape}", stage="hl2")
    thickness = np.asarray(thickness, np.float32)
    mask = np.asarray(mask, np.float32)
    if thickness.shape != normals.shape[:2] or mask.shape != normals.shape[:2]:
        raise BakeError(f"map sizes differ: normals {normals.shape[:2]}, thickness {thickness.shape}, "
                        f"alpha {mask.shape}", stage="hl2", fix="resample the maps to one size")
    if not (np.isfinite(texel_mm) and texel_mm > 0):
        raise BakeError(f"texel size must be > 0 mm, got {texel_mm}", stage="hl2")
    lo, hi = thickness_range if thickness_range is not None else _thickness_range(thickness, mask)
    t0 = time.perf_counter()
    basis = kernel_basis(lo, hi, texel_mm, slab, rank=o.kernel_rank, method=o.kernel_method,
                         supersample=o.supersample, tolerance=o.kernel_tolerance,
                         thickness_values=thickness[mask > 0])
    # Work inside the leaf's bounding box, grown by the kernel and horizon reach:
    # outside it E = 0, so the result there is exactly 0 and inside it is unchanged.
    grow = int(basis["radius"]) + int(np.ceil(o.horizon_distance / texel_mm)) + 2
    rows = np.flatnonzero(mask.max(axis=1) > 0)
    cols = np.flatnonzero(mask.max(axis=0) > 0)
    r0, r1 = max(0, rows[0] - grow), min(mask.shape[0], rows[-1] + 1 + grow)
    c0, c1 = max(0, cols[0] - grow), min(mask.shape[1], cols[-1] + 1 + grow)
    box = (slice(r0, r1), slice(c0, c1))
    t1 = time.perf_counter()
    th = None
    if o.shadows and height is not None:
        th = horizon_tangents(np.asarray(height, np.float32)[box], texel_mm, o.n_azimuth,
                              steps=o.horizon_steps, distance=o.horizon_distance)
    t2 = time.perf_counter()
    e, slow = project_irradiance(normals[box], tan_horizon=th, mask=mask[box], n_azimuth=o.n_azimuth,
                                 n_elevation=o.n_elevation, softness=o.shadow_softness)
    t3 = time.perf_counter()
    c = np.zeros((3,) + mask.shape, np.float32)
    c[(slice(None),) + box] = convolve_transmittance(e, thickness[box], basis, slab, workers=o.workers)
    t4 = time.perf_counter()
    slow *= e[0].size / mask.size
    if report is not None:
        report.update({"kernels_s": t1 - t0, "horizon_s": t2 - t1, "project_s": t3 - t2,
                       "convolve_s": t4 - t3, "slow_fraction": slow,
                       "kernel_radius": int(basis["radius"]), "kernel_rank": len(basis["U"])})
    return np.ascontiguousarray(np.moveaxis(c, 0, -1))


def evaluate_hl2(coefficients, dirs):
    """Reconstruct ``t(x, l) = sum_i c_i(x) (l . b_i)`` for lit-side directions.

    Parameters
    ----------
    coefficients : (H, W, 3) float
    dirs : (n, 3) float

    Returns
    -------
    (n, H, W) float32
    """
    weights = np.asarray(dirs, np.float32) @ HL2_BASIS.T.astype(np.float32)   # (n, 3)
    return np.einsum("hwc,nc->nhw", np.asarray(coefficients, np.float32), weights)


def transmitted_reference(normals, height, thickness, mask, texel_mm, slab, dirs, azimuth_index,
                          n_azimuth, options: HL2Options = HL2Options(), *, rank=8, batch=16):
    """Per-direction transmitted light (no basis): the reference for the HL2 fit.

    Irradiance for each direction (clamp and shadow included), convolved with a
    rank-``rank`` SVD kernel basis over 65 thickness samples (within 0.05% of the
    brute-force per-texel convolution on the procedural leaf).

    Parameters
    ----------
    normals, height, thickness, mask, texel_mm, slab
        As :func:`bake_hl2`.
    dirs : (n, 3) float
        Test directions; their horizon azimuths are ``2 pi azimuth_index / n_azimuth``.
    azimuth_index : (n,) int
    n_azimuth : int
    options : HL2Options, optional
        Horizon settings.
    rank : int, optional
    batch : int, optional

    Returns
    -------
    (n, H, W) float32
    """
    mask = np.asarray(mask, np.float32)
    lo, hi = _thickness_range(thickness, mask)
    th = None
    if options.shadows and height is not None:
        th = horizon_tangents(height, texel_mm, n_azimuth, steps=options.horizon_steps,
                              distance=options.horizon_distance)
    basis = kernel_basis(lo, hi, texel_mm, slab, rank=rank, method="svd",
                         supersample=options.supersample, tolerance=options.kernel_tolerance,
                         samples=65, thickness_values=np.asarray(thickness)[mask > 0])
    out = []
    dirs = np.asarray(dirs)
    for s in range(0, len(dirs), batch):
        e = irradiance(normals, dirs[s:s + batch], tan_horizon=th,
                       azimuth_index=np.asarray(azimuth_index)[s:s + batch],
                       softness=options.shadow_softness, mask=mask)
        out.append(convolve_transmittance(e, thickness, basis, slab, workers=options.workers))
    return np.concatenate(out)


def transmitted_bruteforce(maps, thickness, texel_mm, slab: SlabOptics, radius, *, supersample=5):
    """Spatial convolution with the exact kernel of each texel's own thickness (slow oracle).

    Parameters
    ----------
    maps : (c, H, W) float
    thickness : (H, W) float
    texel_mm : float
    slab : SlabOptics
    radius : int
    supersample : int, optional

    Returns
    -------
    (c, H, W) float64
    """
    m = np.asarray(maps, np.float64)
    c, h, w = m.shape
    d = np.asarray(thickness, np.float64).reshape(-1)
    uniq, inv = np.unique(d, return_inverse=True)
    kern = transmittance_kernels(uniq, texel_mm, slab, radius, supersample=supersample)
    padded = np.pad(m, ((0, 0), (radius, radius), (radius, radius)))
    win = np.lib.stride_tricks.sliding_window_view(padded, (2 * radius + 1,) * 2, axis=(1, 2))
    win = win.reshape(c, h * w, -1)
    flipped = kern[:, ::-1, ::-1].reshape(len(uniq), -1)
    return np.einsum("cpk,pk->cp", win, flipped[inv]).reshape(c, h, w)


def hl2_relative_rms(reconstructed, reference, mask=None):
    """``sqrt(sum (rec - ref)^2 / sum ref^2)`` over texels (inside ``mask``) and directions.

    Parameters
    ----------
    reconstructed, reference : (n, H, W) float
    mask : (H, W) bool, optional

    Returns
    -------
    float
    """
    a = np.asarray(reconstructed, np.float64)
    b = np.asarray(reference, np.float64)
    if mask is not None:
        a, b = a[:, mask], b[:, mask]
    return float(np.sqrt(np.sum((a - b) ** 2) / np.sum(b * b)))


def hl2_error(normals, height, thickness, mask, texel_mm, slab: SlabOptics,
              options: HL2Options = HL2Options(), *, coefficients=None, n_azimuth=24,
              n_elevation=12, reference_rank=8):
    """Relative RMS error of the HL2 reconstruction against per-direction transmission.

    The reference convolves the full per-direction irradiance (clamp and shadow)
    with a rank-``reference_rank`` kernel basis, on a test grid of directions
    distinct from the fit grid; the error runs over texels with ``mask > 0.5``
    and all test directions (equal solid angles).

    Parameters
    ----------
    normals, height, thickness, mask, texel_mm, slab, options
        As :func:`bake_hl2`.
    coefficients : (H, W, 3) float, optional
        A bake to test; baked with ``options`` when omitted.
    n_azimuth, n_elevation : int, optional
        Test grid.
    reference_rank : int, optional

    Returns
    -------
    dict
        ``rms`` (relative), ``rms_abs``, ``max_abs``, ``mean_reference``.
    """
    if coefficients is None:
        coefficients = bake_hl2(normals, height, thickness, mask, texel_mm, slab, options)
    dirs, _, az = hemisphere_directions(n_azimuth, n_elevation)
    ref = transmitted_reference(normals, height, thickness, mask, texel_mm, slab, dirs, az,
                                n_azimuth, options, rank=reference_rank)
    rec = evaluate_hl2(coefficients, dirs)
    inside = np.asarray(mask) > 0.5
    diff = (rec - ref)[:, inside].astype(np.float64)
    r = ref[:, inside].astype(np.float64)
    return {"rms": float(np.sqrt(np.sum(diff ** 2) / np.sum(r ** 2))),
            "rms_abs": float(np.sqrt(np.mean(diff ** 2))),
            "max_abs": float(np.abs(diff).max()),
            "mean_reference": float(r.mean())}
