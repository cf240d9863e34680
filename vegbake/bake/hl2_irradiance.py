"""Irradiance of the lit leaf side: horizon self-shadowing from its height field, and the
projection of ``E(x, l)`` onto the HL2 basis per texel (the fast path of
:mod:`vegbake.bake.hl2`)."""

from __future__ import annotations

import numpy as np

from .hl2_basis import HL2_BASIS

# --------------------------------------------------------------------------- shadows

def _shifted(padded, pad, dr, dc, shape):
    h, w = shape
    return padded[pad + dr:pad + dr + h, pad + dc:pad + dc + w]


def horizon_tangents(height, texel_mm: float, n_azimuth: int, *, steps: int = 6,
                     distance: float = 1.0):
    """Horizon slope ``tan(elevation)`` per texel and azimuth, by marching the height field.

    Samples at geometrically spaced distances up to ``distance`` mm (nearest texel),
    each azimuth ``phi_k = 2 pi k / n_azimuth``; at least 0 (the tangent plane).

    Parameters
    ----------
    height : (H, W) float
        mm, along the lit side's outward normal.
    texel_mm : float
    n_azimuth : int
    steps : int, optional
    distance : float, optional
        mm.

    Returns
    -------
    (n_azimuth, H, W) float32
    """
    h = np.asarray(height, dtype=np.float32)
    max_px = max(1.0, float(distance) / float(texel_mm))
    radii = np.unique(np.round(np.geomspace(1.0, max_px, int(steps))).astype(int))
    pad = int(radii[-1]) + 1
    padded = np.pad(h, pad, mode="edge")
    out = np.zeros((n_azimuth,) + h.shape, dtype=np.float32)
    for k in range(n_azimuth):
        phi = 2.0 * np.pi * k / n_azimuth
        seen = set()
        for r in radii:
            dc = int(np.round(r * np.cos(phi)))
            dr = -int(np.round(r * np.sin(phi)))      # +y is toward the top (row - 1)
            if (dr, dc) in seen or (dr, dc) == (0, 0):
                continue
            seen.add((dr, dc))
            dist = np.hypot(dr, dc) * float(texel_mm)
            slope = (_shifted(padded, pad, dr, dc, h.shape) - h) * np.float32(1.0 / dist)
            np.maximum(out[k], slope, out=out[k])
    return out


def horizon_shadow(tan_elevation, tan_horizon, softness: float):
    """Light visibility from the horizon: 1 above it, fading to 0 ``softness`` below.

    Parameters
    ----------
    tan_elevation : (...) float
        Slope of the light direction above the tangent plane.
    tan_horizon : (...) float
        Horizon slope in the light's azimuth.
    softness : float

    Returns
    -------
    (...) float
    """
    return np.clip(1.0 + (tan_elevation - tan_horizon) / softness, 0.0, 1.0)


def irradiance(normals, dirs, *, tan_horizon=None, azimuth_index=None, softness=0.05, mask=None):
    """Per-direction irradiance ``alpha max(0, n.l) s`` on the lit surface.

    Parameters
    ----------
    normals : (H, W, 3) float
    dirs : (n, 3) float
    tan_horizon : (K, H, W) float, optional
        From :func:`horizon_tangents`; no shadows when omitted.
    azimuth_index : (n,) int, optional
        Horizon azimuth of each direction (required with ``tan_horizon``).
    softness : float, optional
    mask : (H, W) float, optional
        Leaf coverage (alpha).

    Returns
    -------
    (n, H, W) float32
    """
    dirs = np.asarray(dirs, np.float32)
    e = np.einsum("hwc,nc->nhw", np.asarray(normals, np.float32), dirs)
    np.maximum(e, 0.0, out=e)
    if tan_horizon is not None:
        tan_el = dirs[:, 2] / np.maximum(np.hypot(dirs[:, 0], dirs[:, 1]), 1e-9)
        e *= horizon_shadow(tan_el[:, None, None], tan_horizon[np.asarray(azimuth_index)], softness)
    if mask is not None:
        e *= np.asarray(mask, np.float32)
    return e


def project_irradiance(normals, *, tan_horizon=None, mask=None, n_azimuth=8, n_elevation=4,
                       softness=0.05):
    """HL2 projection of the per-direction irradiance, ``e_i(x) = sum_j P_ij E(x, l_j)``.

    On the grid of :func:`hemisphere_directions` the normal matrix of the fit is
    ``H G H^T`` with ``G = sum_j w_j l_j l_j^T`` diagonal (uniform azimuths), so
    the projection is ``e = H G^-1 sum_j w_j E_j l_j``: three first moments of
    ``E``, accumulated one azimuth at a time with element-wise numpy (no skinny
    BLAS products, which thrash on a busy machine).  Texels whose irradiance is
    linear in ``l`` over the whole grid (``n`` tilted less than the lowest band,
    horizon below it) take the closed form ``e_i = n . b_i``.

    Parameters
    ----------
    normals : (H, W, 3) float
    tan_horizon : (n_azimuth, H, W) float, optional
    mask : (H, W) float, optional
    n_azimuth, n_elevation : int, optional
    softness : float, optional

    Returns
    -------
    e : (3, H, W) float32
    slow_fraction : float
        Fraction of texels that needed the per-direction sum.
    """
    n = np.asarray(normals, np.float32)
    h, w = n.shape[:2]
    nx, ny, nz = (np.ascontiguousarray(n[..., c]).reshape(-1) for c in range(3))
    basis = HL2_BASIS.astype(np.float32)
    e = np.empty((3, h * w), np.float32)
    for i in range(3):
        e[i] = basis[i, 0] * nx + basis[i, 1] * ny + basis[i, 2] * nz
    mu = (np.arange(n_elevation) + 0.5) / n_elevation
    sn = np.sqrt(1.0 - mu * mu)
    phi = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    weight = 2.0 * np.pi / (n_azimuth * n_elevation)
    mu0, s0 = mu[0], sn[0]
    slow = nz * np.float32(mu0) < np.hypot(nx, ny) * np.float32(s0)
    th = None
    if tan_horizon is not None:
        th = np.asarray(tan_horizon, np.float32).reshape(n_azimuth, -1)
        slow |= th.max(axis=0) > np.float32(mu0 / s0)
    if mask is not None:
        slow &= np.asarray(mask).reshape(-1) > 0
    idx = np.flatnonzero(slow)
    if idx.size:
        sx, sy, sz = nx[idx], ny[idx], nz[idx]
        mu32 = mu.astype(np.float32)[:, None]
        sn32 = sn.astype(np.float32)[:, None]
        tan_el = (mu / sn).astype(np.float32)[:, None]
        inv_soft = np.float32(1.0 / softness)
        zpart = mu32 * sz[None, :]                                   # (J, m)
        m0 = np.zeros((n_elevation, idx.size), np.float32)           # sum_k E
        mc = np.zeros_like(m0)                                       # sum_k E cos(phi_k)
        ms = np.zeros_like(m0)                                       # sum_k E sin(phi_k)
        ek = np.empty_like(m0)
        for k in range(n_azimuth):
            c, s_ = np.float32(np.cos(phi[k])), np.float32(np.sin(phi[k]))
            np.multiply(sn32, c * sx + s_ * sy, out=ek)
            ek += zpart
            np.maximum(ek, 0.0, out=ek)
            if th is not None:
                sh = (tan_el - th[k, idx][None, :]) * inv_soft
                sh += 1.0
                np.clip(sh, 0.0, 1.0, out=sh)
                ek *= sh
            m0 += ek
            mc += c * ek
            ms += s_ * ek
        # first moments sum_j w E_j l_j, divided by the diagonal of G
        gx = weight * n_azimuth / 2.0 * np.sum(sn * sn)
        gz = weight * n_azimuth * np.sum(mu * mu)
        mom_x = (np.float32(weight / gx) * sn32 * mc).sum(axis=0)
        mom_y = (np.float32(weight / gx) * sn32 * ms).sum(axis=0)
        mom_z = (np.float32(weight / gz) * mu32 * m0).sum(axis=0)
        for i in range(3):
            e[i, idx] = basis[i, 0] * mom_x + basis[i, 1] * mom_y + basis[i, 2] * mom_z
    if mask is not None:
        e *= np.asarray(mask, np.float32).reshape(1, -1)
    return e.reshape(3, h, w), idx.size / max(1, h * w)
