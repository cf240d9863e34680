"""Donner & Jensen (2005) multipole diffusion for a thin slab (a leaf lamina).

Reflectance and transmittance profiles ``R(r)``, ``T(r)`` of a slab of thickness
``d`` lit by a pencil beam, and their plane integrals ``R_tot``, ``T_tot`` in closed
form.  Every function is vectorised: ``r`` and ``thickness`` (and the coefficients)
broadcast against each other; the dipole index is an internal trailing axis.

Units: lengths in millimetres, coefficients in 1/mm.

References
----------
- C. Donner and H. W. Jensen, "Light diffusion in multi-layered translucent
  materials", SIGGRAPH 2005, eqs. 7-12 (dipole pairs ``i = -n..n``).
- H. W. Jensen et al., "A practical model for subsurface light transport",
  SIGGRAPH 2001 (dipole profile and ``F_dr``).
- docs/translucency.md and PHYSICS.md section 2 (the formulas as used here).

Examples
--------
>>> round(float(total_transmittance(0.5, 10.0, 0.2, 1.4)), 6)
0.343668
"""

from __future__ import annotations

import numpy as np

from ..errors import BakeError

__all__ = [
    "DIPOLE_PAIRS",
    "diffuse_fresnel_reflectance",
    "boundary_coefficient",
    "extrapolation_distance",
    "dipole_depths",
    "reflectance_profile",
    "transmittance_profile",
    "total_reflectance",
    "total_transmittance",
    "transmittance_enclosed",
]

#: Default number of dipole pairs each side of the real source, ``i = -n..n``.
#: For leaf-like slabs (d ~ 0.1-0.6 mm) n >= 2 converges to ~1e-6; 5 is the reference.
DIPOLE_PAIRS = 5


def _as_float(a):
    return np.asarray(a, dtype=np.float64)


def _check_eta(eta):
    eta = _as_float(eta)
    if np.any(~np.isfinite(eta)) or np.any(eta < 1.0):
        raise BakeError(f"relative refractive index must be finite and >= 1, got {eta!r}",
                        stage="hl2", fix="pass eta >= 1 (leaves: about 1.4-1.5)")
    return eta


def _check_coefficients(sigma_a, sigma_s):
    sigma_a, sigma_s = _as_float(sigma_a), _as_float(sigma_s)
    if np.any(~(sigma_a > 0)) or np.any(~(sigma_s >= 0)) or np.any(~np.isfinite(sigma_s)):
        raise BakeError("need sigma_a > 0 and sigma_s' >= 0 (1/mm), got "
                        f"sigma_a={sigma_a!r}, sigma_s'={sigma_s!r}", stage="hl2",
                        fix="derive them with vegbake.bake.optics.fit_slab_coefficients")
    return sigma_a, sigma_s


def diffuse_fresnel_reflectance(eta):
    """Diffuse Fresnel reflectance ``F_dr`` of a boundary (rational fit, ``eta >= 1``).

    ``F_dr = -1.4399/eta^2 + 0.7099/eta + 0.6681 + 0.0636 eta`` (Jensen et al. 2001).

    Parameters
    ----------
    eta : (...) float
        Relative refractive index, inside over outside.

    Returns
    -------
    (...) float
    """
    eta = _check_eta(eta)
    return -1.4399 / eta**2 + 0.7099 / eta + 0.6681 + 0.0636 * eta


def boundary_coefficient(eta):
    """``A = (1 + F_dr) / (1 - F_dr)``, the internal-reflection boundary term.

    Parameters
    ----------
    eta : (...) float

    Returns
    -------
    (...) float
    """
    fdr = diffuse_fresnel_reflectance(eta)
    return (1.0 + fdr) / (1.0 - fdr)


def extrapolation_distance(sigma_a, sigma_s, eta):
    """Extrapolated-boundary distance ``z_b = 2 A D`` in mm, ``D = 1/(3 sigma_t')``.

    Parameters
    ----------
    sigma_a, sigma_s : (...) float
        Absorption and reduced scattering coefficients (1/mm).
    eta : (...) float

    Returns
    -------
    (...) float
    """
    sigma_a, sigma_s = _check_coefficients(sigma_a, sigma_s)
    return 2.0 * boundary_coefficient(eta) / (3.0 * (sigma_a + sigma_s))


def _slab_terms(sigma_a, sigma_s, thickness, eta, n):
    """alpha', sigma_tr, z_r, z_v (dipole index on a new trailing axis)."""
    sigma_a, sigma_s = _check_coefficients(sigma_a, sigma_s)
    d = _as_float(thickness)
    if np.any(~(d > 0)) or np.any(~np.isfinite(d)):
        raise BakeError("slab thickness must be finite and > 0 mm", stage="hl2",
                        fix="check the thickness map (millimetres, no zeros inside the leaf)")
    n = int(n)
    if n < 0:
        raise BakeError(f"dipole pairs must be >= 0, got {n}", stage="hl2")
    sigma_t = sigma_a + sigma_s
    alpha = sigma_s / sigma_t
    sigma_tr = np.sqrt(3.0 * sigma_a * sigma_t)
    ell = 1.0 / sigma_t
    if np.any(d <= ell):
        raise BakeError(f"slab thinner than its first-scattering depth 1/sigma_t' = {np.max(ell):.4g} mm "
                        f"(thinnest {np.min(d):.4g} mm): the multipole's real source would lie outside",
                        stage="hl2", fix="raise the thickness map's minimum or use denser optics")
    z_b = 2.0 * boundary_coefficient(eta) / (3.0 * sigma_t)
    i = np.arange(-n, n + 1, dtype=np.float64)
    period = 2.0 * (d + 2.0 * z_b)
    z_r = period[..., None] * i + ell[..., None]
    z_v = period[..., None] * i - ell[..., None] - 2.0 * z_b[..., None]
    return alpha, sigma_tr, z_r, z_v, d


def dipole_depths(sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """Depths of the real and virtual sources of the multipole.

    ``z_r,i = 2 i (d + 2 z_b) + l``, ``z_v,i = 2 i (d + 2 z_b) - l - 2 z_b``, ``l = 1/sigma_t'``.

    Parameters
    ----------
    sigma_a, sigma_s, thickness, eta : (...) float
        Broadcast together.
    n : int, optional
        Dipole pairs each side (``2 n + 1`` in all).

    Returns
    -------
    z_r, z_v : (..., 2 n + 1) float
    """
    _, _, z_r, z_v, _ = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    return z_r, z_v


def _profile(r, z_r, z_v, alpha, sigma_tr):
    r = _as_float(r)[..., None]
    st = np.asarray(sigma_tr)[..., None]
    d_r = np.sqrt(r * r + z_r * z_r)
    d_v = np.sqrt(r * r + z_v * z_v)
    term = (z_r * (1.0 + st * d_r) * np.exp(-st * d_r) / d_r**3
            - z_v * (1.0 + st * d_v) * np.exp(-st * d_v) / d_v**3)
    return alpha / (4.0 * np.pi) * term.sum(axis=-1)


def reflectance_profile(r, sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """Diffuse reflectance profile ``R(r)`` (1/mm^2) of the slab.

    Parameters
    ----------
    r : (...) float
        Distance from the point of incidence on the lit surface, mm.
    sigma_a, sigma_s, thickness, eta : (...) float
        Broadcast with ``r``.
    n : int, optional

    Returns
    -------
    (...) float
    """
    alpha, st, z_r, z_v, _ = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    return _profile(r, z_r, z_v, alpha, st)


def transmittance_profile(r, sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """Diffuse transmittance profile ``T(r)`` (1/mm^2): ``R(r)`` with ``z -> d - z``.

    Parameters
    ----------
    r : (...) float
        Distance on the far surface from the point opposite the incidence, mm.
    sigma_a, sigma_s, thickness, eta : (...) float
    n : int, optional

    Returns
    -------
    (...) float
    """
    alpha, st, z_r, z_v, d = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    return _profile(r, d[..., None] - z_r, d[..., None] - z_v, alpha, st)


def _total(z_r, z_v, alpha, sigma_tr):
    st = np.asarray(sigma_tr)[..., None]
    f = np.sign(z_r) * np.exp(-st * np.abs(z_r)) - np.sign(z_v) * np.exp(-st * np.abs(z_v))
    return 0.5 * alpha * f.sum(axis=-1)


def total_reflectance(sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """``R_tot = int R(r) 2 pi r dr = alpha'/2 sum_i [sgn(z_r) e^(-s|z_r|) - sgn(z_v) e^(-s|z_v|)]``.

    Parameters
    ----------
    sigma_a, sigma_s, thickness, eta : (...) float
    n : int, optional

    Returns
    -------
    (...) float
    """
    alpha, st, z_r, z_v, _ = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    return _total(z_r, z_v, alpha, st)


def total_transmittance(sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """``T_tot = int T(r) 2 pi r dr``: :func:`total_reflectance` with ``z -> d - z``.

    Parameters
    ----------
    sigma_a, sigma_s, thickness, eta : (...) float
    n : int, optional

    Returns
    -------
    (...) float
    """
    alpha, st, z_r, z_v, d = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    return _total(d[..., None] - z_r, d[..., None] - z_v, alpha, st)


def transmittance_enclosed(rho, sigma_a, sigma_s, thickness, eta, *, n=DIPOLE_PAIRS):
    """Transmitted power inside the disc ``r <= rho``: ``int_0^rho T(r) 2 pi r dr``.

    Closed form per source: ``alpha'/2 z (e^(-s|z|)/|z| - e^(-s u)/u)``, ``u = sqrt(rho^2 + z^2)``;
    it tends to :func:`total_transmittance` as ``rho -> inf``.

    Parameters
    ----------
    rho : (...) float
        Disc radius, mm (>= 0).
    sigma_a, sigma_s, thickness, eta : (...) float
    n : int, optional

    Returns
    -------
    (...) float
    """
    alpha, st, z_r, z_v, d = _slab_terms(sigma_a, sigma_s, thickness, eta, n)
    rho = _as_float(rho)[..., None]
    s = np.asarray(st)[..., None]

    def part(z):
        a = np.abs(z)
        u = np.sqrt(rho * rho + z * z)
        return z * (np.exp(-s * a) / a - np.exp(-s * u) / u)

    return 0.5 * alpha * (part(d[..., None] - z_r) - part(d[..., None] - z_v)).sum(axis=-1)
