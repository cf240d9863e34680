"""The thickness-dependent transmittance kernels of the HL2 bake (Donner & Jensen's
multipole profile, a low-rank basis over the map's thickness range) and the FFT
convolution of the projected irradiance with them."""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from ..errors import OptionsError
from .hl2_basis import KERNEL_METHODS, SlabOptics
from .multipole import total_transmittance, transmittance_enclosed, transmittance_profile

# --------------------------------------------------------------------------- kernels

def kernel_radius(thickness, texel_mm: float, slab: SlabOptics, *, tolerance=1e-4, max_radius=128):
    """Kernel half-width (texels) holding all but ``tolerance`` of ``T_tot`` at ``thickness``.

    Parameters
    ----------
    thickness : float
        The thickest slab that will be used, mm (its profile is the widest).
    texel_mm : float
    slab : SlabOptics
    tolerance : float, optional
    max_radius : int, optional

    Returns
    -------
    int
    """
    rho = np.arange(1, max_radius + 1) * float(texel_mm)
    inside = transmittance_enclosed(rho, slab.sigma_a, slab.sigma_s, thickness, slab.eta)
    total = total_transmittance(slab.sigma_a, slab.sigma_s, thickness, slab.eta)
    ok = np.flatnonzero(inside >= (1.0 - tolerance) * total)
    return int(ok[0] + 1) if ok.size else int(max_radius)


def transmittance_kernels(thickness, texel_mm: float, slab: SlabOptics, radius: int, *,
                          supersample: int = 5, normalize: bool = True):
    """Texel-integrated transmittance kernels, one per thickness.

    Each texel's weight is the profile averaged over ``supersample^2`` points in the
    texel, times its area; with ``normalize`` each kernel is scaled to sum to the
    analytic ``T_tot(d)`` (the tail outside the window is put back in proportion).

    Parameters
    ----------
    thickness : (L,) float
        mm.
    texel_mm : float
    slab : SlabOptics
    radius : int
        Half-width in texels; kernels are ``(2 radius + 1)`` square.
    supersample : int, optional
    normalize : bool, optional

    Returns
    -------
    (L, 2 radius + 1, 2 radius + 1) float64
    """
    d = np.atleast_1d(np.asarray(thickness, np.float64))
    s = int(supersample)
    sub = (np.arange(s) + 0.5) / s - 0.5
    offs = np.arange(-radius, radius + 1, dtype=np.float64)
    x = (offs[:, None] + sub[None, :]).reshape(-1) * texel_mm
    r = np.hypot(x[:, None], x[None, :])                              # (k s, k s)
    # The profile is smooth on the scale of the sub-samples: tabulate it along r
    # (1025 points to the window's corner; 5e-5 from 2049) and interpolate, instead of evaluating
    # 11 dipoles at every sub-sample.
    r_tab = np.linspace(0.0, float(r.max()), 1025)
    tab = np.concatenate([transmittance_profile(r_tab[None, :], slab.sigma_a, slab.sigma_s,
                                                d[i:i + 16, None], slab.eta)
                          for i in range(0, len(d), 16)])             # blocks stay in cache
    r_u, inv = np.unique(r, return_inverse=True)                     # 8-fold symmetry
    prof = np.stack([np.interp(r_u, r_tab, row) for row in tab])[:, inv.reshape(r.shape)]
    k = 2 * radius + 1
    kern = prof.reshape(len(d), k, s, k, s).mean(axis=(2, 4)) * texel_mm * texel_mm
    if normalize:
        total = total_transmittance(slab.sigma_a, slab.sigma_s, d, slab.eta)
        kern *= (total / kern.sum(axis=(1, 2)))[:, None, None]
    return kern


def kernel_basis(d_min: float, d_max: float, texel_mm: float, slab: SlabOptics, *, rank=3,
                 method="svd", radius=None, supersample=5, tolerance=1e-4, samples=33,
                 thickness_values=None):
    """Low-rank form of the thickness-dependent kernel, ``K_d = T_tot(d) sum_r a_r(d) U_r``.

    ``"svd"``: ``U`` are the leading singular components of the normalised kernels
    ``K_d / T_tot(d)`` at ``samples`` thicknesses over ``[d_min, d_max]``, each row
    weighted by ``T_tot(d) sqrt(p(d))`` (``p``: the share of ``thickness_values``
    near ``d``, floored at ``1/(4 samples)``), since the output error a component
    leaves is its shape error times ``T_tot(d)`` at the texels that have ``d``;
    ``a_r`` are the projections of each sample onto ``U``, interpolated linearly.  ``"levels"``: ``U`` are the
    normalised kernels at ``rank`` evenly spaced thicknesses, ``a_r`` hat functions.

    Parameters
    ----------
    d_min, d_max : float
        Thickness range of the map, mm.
    texel_mm : float
    slab : SlabOptics
    rank : int, optional
    method : str, optional
    radius : int, optional
        Kernel half-width; from :func:`kernel_radius` at ``d_max`` when omitted.
    supersample : int, optional
    tolerance : float, optional
    samples : int, optional
    thickness_values : (m,) float, optional
        The map's thicknesses inside the leaf (for the weights); uniform when omitted.

    Returns
    -------
    dict
        ``U`` (rank, k, k), ``grid`` (m,) thicknesses, ``coef`` (m, rank) the
        ``a_r`` at ``grid``, ``radius`` int.
    """
    if method not in KERNEL_METHODS:
        raise OptionsError(f"kernel method {method!r} is invalid, it must be one of "
                           f"{', '.join(KERNEL_METHODS)}", stage="hl2")
    d_min, d_max = float(d_min), float(d_max)
    if radius is None:
        radius = kernel_radius(d_max, texel_mm, slab, tolerance=tolerance)
    if d_max - d_min < 1e-9 * max(1.0, d_max):
        kern = transmittance_kernels([d_min], texel_mm, slab, radius, supersample=supersample)
        shape = kern[0] / kern[0].sum()
        return {"U": shape[None], "grid": np.array([d_min]), "coef": np.ones((1, 1)),
                "radius": radius}
    rank = int(rank)
    if method == "levels":
        grid = np.linspace(d_min, d_max, max(rank, 2)) if rank > 1 else np.array([0.5 * (d_min + d_max)])
        kern = transmittance_kernels(grid, texel_mm, slab, radius, supersample=supersample)
        u = kern / kern.sum(axis=(1, 2))[:, None, None]
        return {"U": u, "grid": grid, "coef": np.eye(len(grid)), "radius": radius}
    grid = np.linspace(d_min, d_max, int(samples))
    kern = transmittance_kernels(grid, texel_mm, slab, radius, supersample=supersample)
    shapes = (kern / kern.sum(axis=(1, 2))[:, None, None]).reshape(len(grid), -1)
    total = total_transmittance(slab.sigma_a, slab.sigma_s, grid, slab.eta)
    if thickness_values is not None and np.size(thickness_values):
        edges = np.concatenate([[-np.inf], 0.5 * (grid[1:] + grid[:-1]), [np.inf]])
        share = np.histogram(np.asarray(thickness_values, np.float64), bins=edges)[0] / np.size(thickness_values)
    else:
        share = np.full(len(grid), 1.0 / len(grid))
    wrow = total * np.sqrt(np.maximum(share, 0.25 / len(grid)))
    weighted = shapes * wrow[:, None]
    # Weighted SVD through the small Gram matrix (samples x samples).
    gram = weighted @ weighted.T
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1]
    evals, evecs = np.maximum(evals[order], 0.0), evecs[:, order]
    rank = int(min(rank, np.count_nonzero(evals > evals[0] * 1e-24)))
    sv = np.sqrt(evals[:rank])
    vt = (evecs[:, :rank].T @ weighted) / sv[:, None]
    coef = shapes @ vt.T                          # each sample's projection onto U
    # Sign convention for determinism: the largest entry of each component positive.
    sign = np.sign(vt[np.arange(rank), np.abs(vt).argmax(axis=1)])
    coef = coef * sign
    u = (vt * sign[:, None]).reshape(rank, 2 * radius + 1, 2 * radius + 1)
    return {"U": u, "grid": grid, "coef": coef, "radius": radius}


def _basis_weights(basis, thickness):
    """Per-texel ``a_r(d)``: (rank, H, W)."""
    grid, coef = basis["grid"], basis["coef"]
    d = np.asarray(thickness, np.float64)
    if len(grid) == 1:
        return np.ones((1,) + d.shape, np.float32)
    return np.stack([np.interp(d, grid, coef[:, r]) for r in range(coef.shape[1])]).astype(np.float32)


def _total_map(thickness, slab, grid_lo, grid_hi):
    d = np.asarray(thickness, np.float64)
    if grid_hi - grid_lo < 1e-9 * max(1.0, grid_hi):
        return np.full(d.shape, total_transmittance(slab.sigma_a, slab.sigma_s, grid_lo, slab.eta),
                       np.float32)
    table_d = np.linspace(grid_lo, grid_hi, 513)
    table = total_transmittance(slab.sigma_a, slab.sigma_s, table_d, slab.eta)
    return np.interp(d, table_d, table).astype(np.float32)


def convolve_transmittance(maps, thickness, basis, slab: SlabOptics, *, workers=-1):
    """Convolve maps with the thickness-dependent kernel of the destination texel.

    ``out(x) = T_tot(d(x)) sum_r a_r(d(x)) (U_r * m)(x)``: zero outside the image
    (linear, not circular, convolution through zero-padded real FFTs).

    Parameters
    ----------
    maps : (c, H, W) float
    thickness : (H, W) float
        mm, clamped to the basis' range.
    basis : dict
        From :func:`kernel_basis`.
    slab : SlabOptics
    workers : int, optional

    Returns
    -------
    (c, H, W) float32
    """
    m = np.asarray(maps, np.float32)
    c, h, w = m.shape
    u = np.asarray(basis["U"], np.float32)
    rad = int(basis["radius"])
    grid = basis["grid"]
    d = np.clip(np.asarray(thickness, np.float64), grid[0], grid[-1])
    shape = (sfft.next_fast_len(h + 2 * rad, real=True), sfft.next_fast_len(w + 2 * rad, real=True))
    fm = sfft.rfft2(m, s=shape, axes=(-2, -1), workers=workers)
    kpad = np.zeros((len(u),) + shape, np.float32)
    k = 2 * rad + 1
    kpad[:, :k, :k] = u
    fk = sfft.rfft2(kpad, axes=(-2, -1), workers=workers)
    weights = _basis_weights(basis, d)
    out = np.zeros((c, h, w), np.float32)
    for r in range(len(u)):
        conv = sfft.irfft2(fm * fk[r], s=shape, axes=(-2, -1), workers=workers)
        out += weights[r] * conv[:, rad:rad + h, rad:rad + w]
    out *= _total_map(d, slab, grid[0], grid[-1])
    return out
