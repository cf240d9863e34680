"""Preetham, Shirley & Smits (1999) daylight in numpy: sun direction, sun colour, sky.

The same model drives the WGSL background (``shaders/wgsl/sky.wgsl`` evaluates the Perez
function per pixel with the coefficients computed here) and the lighting: the sun's colour
is the extraterrestrial sun attenuated by Rayleigh and aerosol (Angstrom, turbidity)
transmittance along the optical mass (Preetham's appendix A.2; ozone, water vapour and mixed
gases are left out), and the ambient is the mean sky radiance over the upper hemisphere.

Conventions: +Y up; azimuth about +Y, 0 along +X, 90 degrees along -Z (as the wind direction).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["sun_direction", "perez_coefficients", "zenith_values", "sky_radiance",
           "sun_color", "ambient_color", "sky_uniform_values", "XYZ_TO_SRGB",
           "SUN_ILLUMINANCE", "sky_irradiance", "sky_irradiance_fit", "ground_luminance",
           "GROUND_ALBEDO"]

#: Linear sRGB (D65) from CIE XYZ.
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])

#: Linear RGB mean albedo of the viewer's ground (``shaders/wgsl/ground.wgsl``: 80 % grass,
#: 20 % soil, each at its mid tufts): the ground that reflects light onto the leaves.
GROUND_ALBEDO = (0.070, 0.099, 0.031)

#: Sun illuminance at the ground for a clear sky and a high sun, klux (the sky's Y is in
#: kcd/m^2, so both are in the same thousands-of-units scale).
SUN_ILLUMINANCE = 100.0

# Perez coefficients, linear in turbidity: rows A..E, columns (slope, offset), PHYSICS §5.
_PEREZ = {
    "Y": [(0.1787, -1.4630), (-0.3554, 0.4275), (-0.0227, 5.3251), (0.1206, -2.5771),
          (-0.0670, 0.3703)],
    "x": [(-0.0193, -0.2592), (-0.0665, 0.0008), (-0.0004, 0.2125), (-0.0641, -0.8989),
          (-0.0033, 0.0452)],
    "y": [(-0.0167, -0.2608), (-0.0950, 0.0092), (-0.0079, 0.2102), (-0.0441, -1.6537),
          (-0.0109, 0.0529)],
}
_MX = np.array([[0.00166, -0.00375, 0.00209, 0.0], [-0.02903, 0.06377, -0.03202, 0.00394],
                [0.11693, -0.21196, 0.06052, 0.25886]])
_MY = np.array([[0.00275, -0.00610, 0.00317, 0.0], [-0.04214, 0.08970, -0.04153, 0.00516],
                [0.15346, -0.26756, 0.06670, 0.26688]])


def sun_direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector towards the sun. Returns (3,) float64."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(e) * math.cos(a), math.sin(e), -math.cos(e) * math.sin(a)])


def perez_coefficients(turbidity: float) -> np.ndarray:
    """(5, 3) float64: rows A..E, columns Y, x, y."""
    t = float(turbidity)
    return np.array([[s * t + o for s, o in _PEREZ[ch]] for ch in ("Y", "x", "y")]).T


def _perez(coef, cos_theta, gamma):
    a, b, c, d, e = coef
    return (1 + a * np.exp(b / np.maximum(cos_theta, 1e-2))) * (
        1 + c * np.exp(d * gamma) + e * np.cos(gamma) ** 2)


def zenith_values(turbidity: float, theta_s: float) -> np.ndarray:
    """Zenith (Y_z kcd/m^2, x_z, y_z) for sun zenith angle ``theta_s`` (radians)."""
    t = float(turbidity)
    chi = (4.0 / 9.0 - t / 120.0) * (math.pi - 2.0 * theta_s)
    yz = (4.0453 * t - 4.9710) * math.tan(chi) - 0.2155 * t + 2.4192
    tv = np.array([t * t, t, 1.0])
    th = np.array([theta_s ** 3, theta_s ** 2, theta_s, 1.0])
    return np.array([max(yz, 0.0), tv @ _MX @ th, tv @ _MY @ th])


def _xyy_to_srgb(yxy):
    big_y, x, y = yxy[..., 0], yxy[..., 1], np.maximum(yxy[..., 2], 1e-4)
    xyz = np.stack([x * big_y / y, big_y, (1 - x - y) * big_y / y], axis=-1)
    return np.maximum(xyz @ XYZ_TO_SRGB.T, 0.0)


def sky_radiance(directions: np.ndarray, sun: np.ndarray, turbidity: float) -> np.ndarray:
    """Linear sRGB sky radiance (kcd/m^2 scale) for unit ``directions`` (n, 3). Returns (n, 3)."""
    d = np.atleast_2d(np.asarray(directions, np.float64))
    theta_s = math.acos(min(max(sun[1], -1.0), 1.0))
    coef = perez_coefficients(turbidity)
    zen = zenith_values(turbidity, theta_s)
    cos_t = np.maximum(d[:, 1], 1e-3)
    gamma = np.arccos(np.clip(d @ sun, -1.0, 1.0))
    out = np.empty((len(d), 3))
    for i in range(3):
        out[:, i] = zen[i] * _perez(coef[:, i], cos_t, gamma) / _perez(coef[:, i], 1.0, theta_s)
    return _xyy_to_srgb(out)


def sun_color(sun: np.ndarray, turbidity: float) -> np.ndarray:
    """Sun irradiance at the ground in linear sRGB (klux scale) through Rayleigh and aerosol."""
    theta_s = math.acos(min(max(sun[1], 1e-3), 1.0))
    deg = math.degrees(theta_s)
    mass = 1.0 / (math.cos(theta_s) + 0.15 * (93.885 - deg) ** -1.253)
    lam = np.array([0.65, 0.55, 0.45])              # micrometres for R, G, B
    beta = 0.04608 * turbidity - 0.04586             # Angstrom turbidity coefficient
    tau = np.exp(-0.008735 * lam ** -4.08 * mass) * np.exp(-beta * lam ** -1.3 * mass)
    tau_zenith = np.exp(-0.008735 * lam ** -4.08) * np.exp(-beta * lam ** -1.3)
    rgb = tau / tau_zenith[1]
    return SUN_ILLUMINANCE * rgb * min(1.0, max(sun[1], 0.0) * 8.0)


def ambient_color(sun: np.ndarray, turbidity: float, samples: int = 24) -> np.ndarray:
    """Cosine-weighted mean sky radiance over the upper hemisphere (linear sRGB)."""
    u = (np.arange(samples) + 0.5) / samples
    cos_t = np.sqrt(1 - u)
    phi = 2 * math.pi * u
    ct, ph = np.meshgrid(cos_t, phi, indexing="ij")
    st = np.sqrt(1 - ct ** 2)
    dirs = np.stack([st * np.cos(ph), ct, st * np.sin(ph)], axis=-1).reshape(-1, 3)
    return sky_radiance(dirs, sun, turbidity).mean(axis=0)


def sky_uniform_values(sun: np.ndarray, turbidity: float):
    """(perez (5, 3), zenith / F(0, theta_s) (3,)) for the WGSL sky."""
    theta_s = math.acos(min(max(sun[1], -1.0), 1.0))
    coef = perez_coefficients(turbidity)
    zen = zenith_values(turbidity, theta_s)
    norm = np.array([_perez(coef[:, i], 1.0, theta_s) for i in range(3)])
    return coef, zen / norm


def _sky_dirs(samples: int):
    """(samples^2, 3) upper-hemisphere directions of equal solid angle, and that solid angle."""
    u = (np.arange(samples) + 0.5) / samples
    ct, ph = np.meshgrid(u, 2 * math.pi * u, indexing="ij")         # cos(theta) uniform
    st = np.sqrt(1 - ct ** 2)
    dirs = np.stack([st * np.cos(ph), ct, st * np.sin(ph)], axis=-1).reshape(-1, 3)
    return dirs, 2 * math.pi / len(dirs)


def sky_irradiance(normals: np.ndarray, sun: np.ndarray, turbidity: float,
                   samples: int = 32) -> np.ndarray:
    """Irradiance (klx) from the sky alone (no sun, no ground) on surfaces facing unit
    ``normals`` (m, 3): E(n) = int_sky Y(w) max(0, n . w) dw. Returns (m,) luminance."""
    dirs, dw = _sky_dirs(samples)
    y = sky_radiance(dirs, sun, turbidity) @ np.array([0.2126, 0.7152, 0.0722])
    cos = np.maximum(np.atleast_2d(normals) @ dirs.T, 0.0)
    return cos @ y * dw


def ground_luminance(sun: np.ndarray, turbidity: float, albedo: float) -> float:
    """Luminance (kcd/m^2) of an open Lambertian ground of luminance albedo ``albedo`` under
    the sun (:func:`sun_color`) and the whole sky: ``albedo (E_sun sin(elevation) + E_sky(up))
    / pi``."""
    e_sun = float(sun_color(sun, turbidity) @ np.array([0.2126, 0.7152, 0.0722])) * max(sun[1], 0.0)
    e_sky = float(sky_irradiance(np.array([[0.0, 1.0, 0.0]]), sun, turbidity)[0])
    return albedo * (e_sun + e_sky) / math.pi


def sky_irradiance_fit(sun: np.ndarray, turbidity: float, ground_albedo: float = 0.0) -> np.ndarray:
    """(5,) float64 ``(e0, e_x, e_y, e_z, q)``: the least-squares fit
    ``E(n) ~ e0 + e . n + q ((n . s)^2 - 1/3)`` (s the unit direction to the sun) of
    :func:`sky_irradiance` over 162 normals on the whole sphere: the light a leaf gets on the
    side facing ``n``.  The quadratic term is the circumsolar sky's, which a linear fit misses
    on both sides of the sun's axis: with it the fit is within 5 % of the quadrature for the
    viewer's 20-degree sun (linear only: 12 %, and 29 % low for a vertical leaf facing away from
    the sun; ``tests/test_glow.py``).  ``e0`` stays the mean over all orientations.

    With ``ground_albedo`` > 0 the light the ground reflects is added: an infinite
    Lambertian plane of luminance ``L_g`` (:func:`ground_luminance`) gives a surface facing
    ``n`` the irradiance ``pi L_g (1 - n_y) / 2``, linear in ``n``, so it is exact in this form
    (the tree's shadow on the ground is left out)."""
    k = np.arange(162) + 0.5
    z = 1 - 2 * k / 162
    r = np.sqrt(1 - z * z)
    phi = math.pi * (1 + 5 ** 0.5) * k
    n = np.stack([r * np.cos(phi), z, r * np.sin(phi)], axis=-1)
    e = sky_irradiance(n, sun, turbidity)
    s = np.asarray(sun, np.float64) / max(float(np.linalg.norm(sun)), 1e-12)
    a = np.concatenate([np.ones((len(n), 1)), n, (n @ s)[:, None] ** 2 - 1.0 / 3.0], axis=1)
    fit = np.linalg.lstsq(a, e, rcond=None)[0]
    if ground_albedo > 0.0:
        half = 0.5 * math.pi * ground_luminance(sun, turbidity, ground_albedo)
        fit[0] += half
        fit[2] -= half
    return fit
