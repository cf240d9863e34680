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
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from ..errors import BakeError, OptionsError
from .multipole import total_transmittance, transmittance_enclosed, transmittance_profile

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

_S3, _S6, _S2 = np.sqrt(3.0), np.sqrt(6.0), np.sqrt(2.0)

#: The HL2 basis, rows b0, b1, b2 in tangent space (z = surface normal);
#: ValveSoftware/source-sdk-2013 ``src/public/mathlib/bumpvects.h``.
HL2_BASIS = np.array([
    [np.sqrt(2.0 / 3.0), 0.0, 1.0 / _S3],
    [-1.0 / _S6, 1.0 / _S2, 1.0 / _S3],
    [-1.0 / _S6, -1.0 / _S2, 1.0 / _S3],
])
#: The basis mirrored into the back hemisphere (z -> -z): use it with a light
#: direction in the *viewed* side's frame, where light from behind has l_z < 0.
HL2_BASIS_BACK = HL2_BASIS * np.array([1.0, 1.0, -1.0])

#: Ways of representing the thickness dependence of the kernel.
KERNEL_METHODS = ("svd", "levels")


@dataclass(frozen=True)
class SlabOptics:
    """The slab's optical coefficients at one wavelength.

    Attributes
    ----------
    sigma_a, sigma_s : float
        Absorption and reduced scattering coefficients, 1/mm.
    eta : float
        Relative refractive index.
    """

    sigma_a: float
    sigma_s: float
    eta: float


@dataclass(frozen=True)
class HL2Options:
    """Options of the HL2 bake (defaults: see docs/accuracy.md for why).

    Attributes
    ----------
    n_azimuth, n_elevation : int
        Fit-direction grid over the lit hemisphere: azimuths x equal-solid-angle bands.
    kernel_rank : int
        Number of kernel components (SVD rank or thickness levels).
    kernel_method : str
        ``"svd"`` or ``"levels"`` (:data:`KERNEL_METHODS`).
    shadows : bool
        Horizon self-shadowing from the lit side's height field.
    horizon_steps : int
        Samples per azimuth when marching the horizon (geometric spacing).
    horizon_distance : float
        How far the horizon is searched, mm.
    shadow_softness : float
        Slope (tan) below the sampled horizon over which the light fades out.
    kernel_tolerance : float
        Fraction of ``T_tot`` allowed outside the kernel window (it is renormalised).
    supersample : int
        Sub-samples per texel side when integrating the profile over a texel.
    workers : int
        Threads for scipy.fft (-1: all).
    """

    n_azimuth: int = 8
    n_elevation: int = 4
    kernel_rank: int = 4
    kernel_method: str = "svd"
    shadows: bool = True
    horizon_steps: int = 6
    horizon_distance: float = 1.0
    shadow_softness: float = 0.05
    kernel_tolerance: float = 1e-4
    supersample: int = 5
    workers: int = -1

    def __post_init__(self):
        if self.kernel_method not in KERNEL_METHODS:
            raise OptionsError(f"kernel method {self.kernel_method!r} is invalid, it must be one of "
                               f"{', '.join(KERNEL_METHODS)}", stage="hl2")
        for name in ("n_azimuth", "n_elevation", "kernel_rank", "horizon_steps", "supersample"):
            if int(getattr(self, name)) < 1:
                raise OptionsError(f"{name} must be >= 1, got {getattr(self, name)}", stage="hl2")
        if self.n_azimuth < 3:
            raise OptionsError(f"n_azimuth must be >= 3 to fit 3 coefficients, got {self.n_azimuth}",
                               stage="hl2")
        if not (self.horizon_distance > 0 and self.shadow_softness > 0 and 0 < self.kernel_tolerance < 0.5):
            raise OptionsError("horizon_distance, shadow_softness must be > 0 and kernel_tolerance "
                               "in (0, 0.5)", stage="hl2")


# --------------------------------------------------------------------------- directions

def hemisphere_directions(n_azimuth: int, n_elevation: int):
    """A grid of directions over the upper hemisphere with equal solid angles.

    Bands equal in ``cos(theta)`` (centres ``mu_j = (j + 1/2)/n_elevation``) times
    ``n_azimuth`` azimuths ``phi_k = 2 pi k / n_azimuth`` (azimuth 0 along +x,
    counter-clockwise toward +y).

    Parameters
    ----------
    n_azimuth, n_elevation : int

    Returns
    -------
    dirs : (n, 3) float
        Unit vectors, ``n = n_azimuth n_elevation``, azimuth fastest.
    weights : (n,) float
        Solid angle of each, summing to ``2 pi``.
    azimuth_index : (n,) int
        Which azimuth each direction has.
    """
    mu = (np.arange(n_elevation) + 0.5) / n_elevation
    phi = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m * m)
    dirs = np.stack([s * np.cos(p), s * np.sin(p), m], axis=-1).reshape(-1, 3)
    weights = np.full(len(dirs), 2.0 * np.pi / len(dirs))
    azimuth_index = np.tile(np.arange(n_azimuth), n_elevation)
    return dirs, weights, azimuth_index


def hl2_projection_matrix(dirs, weights):
    """Weighted least-squares map from per-direction values to HL2 coefficients.

    ``c = P f`` minimises ``sum_j w_j (f_j - sum_i c_i (l_j . b_i))^2``.

    Parameters
    ----------
    dirs : (n, 3) float
        Lit-side directions.
    weights : (n,) float

    Returns
    -------
    (3, n) float
    """
    b = np.asarray(dirs, np.float64) @ HL2_BASIS.T
    w = np.asarray(weights, np.float64)
    gram = (b * w[:, None]).T @ b
    return np.linalg.solve(gram, (b * w[:, None]).T)


# --------------------------------------------------------------------------- normals

def normals_from_height(height, texel_mm: float):
    """Unit tangent-space normals of a height field (central differences).

    Parameters
    ----------
    height : (H, W) float
        Height along the side's outward normal, mm.
    texel_mm : float
        Texel size, mm.

    Returns
    -------
    (H, W, 3) float32
        x right, y toward the top of the image, z out of the surface.
    """
    h = np.asarray(height, dtype=np.float32)
    g_row, g_col = np.gradient(h, float(texel_mm))
    n = np.stack([-g_col, g_row, np.ones_like(h)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n


def height_from_normals(normals, texel_mm: float):
    """Integrate a normal map into a height field (Frankot & Chellappa 1988, FFT).

    Parameters
    ----------
    normals : (H, W, 3) float
        Unit normals, the convention of :func:`normals_from_height`.
    texel_mm : float

    Returns
    -------
    (H, W) float32
        Height in mm, zero mean (periodic boundary assumed).
    """
    n = np.asarray(normals, dtype=np.float64)
    nz = np.maximum(n[..., 2], 0.05)
    gx = -n[..., 0] / nz              # dh/dx (x = column)
    g_row = n[..., 1] / nz            # dh/d(row) = -dh/dy
    h_, w_ = gx.shape
    wx = 2.0 * np.pi * sfft.fftfreq(w_)[None, :]
    wy = 2.0 * np.pi * sfft.fftfreq(h_)[:, None]
    denom = wx * wx + wy * wy
    denom[0, 0] = 1.0
    f = (-1j * wx * sfft.fft2(gx) - 1j * wy * sfft.fft2(g_row)) / denom
    f[0, 0] = 0.0
    return (np.real(sfft.ifft2(f)) * float(texel_mm)).astype(np.float32)


def encode_normals(normals):
    """Unit normals ``(..., 3)`` -> texture values in [0, 1]: ``(n + 1)/2``."""
    return np.clip((np.asarray(normals, np.float32) + 1.0) * 0.5, 0.0, 1.0)


def decode_normals(encoded):
    """Texture values ``(..., 3)`` in [0, 1] -> unit normals (renormalised)."""
    n = np.asarray(encoded, np.float32) * 2.0 - 1.0
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    if np.any(norm < 1e-6):
        raise BakeError("normal map has zero-length normals", stage="hl2",
                        fix="pass a tangent-space normal map (flat = RGB 128, 128, 255)")
    return n / norm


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
