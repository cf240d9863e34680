"""Numpy oracle of the shaders' lighting terms (``shaders/{wgsl,glsl}/lighting.*``).

The same formulas as the shaders, vectorised, so tests can hold the WGSL and GLSL code to
them (``tests/test_shading.py`` runs both through a compute pass) and check their physics
(energy of the specular lobe, the translucent shadow's layer count).  Maths and sources:
``docs/translucency.md`` §8.

All direction arguments are unit vectors in the last axis, ``(..., 3)``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fresnel", "ggx_d", "smith_g1", "cook_torrance", "hl2_transmission",
           "leaf_layers", "layer_coordinate", "layer_visibility", "HL2_BASIS"]

#: Half-Life 2 basis in tangent space, z along the normal (PHYSICS §1).
HL2_BASIS = np.array([[np.sqrt(2 / 3), 0.0, 1 / np.sqrt(3)],
                      [-1 / np.sqrt(6), 1 / np.sqrt(2), 1 / np.sqrt(3)],
                      [-1 / np.sqrt(6), -1 / np.sqrt(2), 1 / np.sqrt(3)]])


def _dot(a, b):
    return np.sum(np.asarray(a) * np.asarray(b), axis=-1)


def fresnel(c, eta):
    """Unpolarised Fresnel reflectance for ``c = V.H`` (Cook & Torrance 1982, PHYSICS §4)."""
    c = np.asarray(c, np.float64)
    g = np.sqrt(np.maximum(eta * eta + c * c - 1.0, 0.0))
    a = (g - c) / (g + c)
    b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    return 0.5 * a * a * (1.0 + b * b)


def ggx_d(nh, m):
    """Normalised GGX (Trowbridge-Reitz) distribution of width ``m``: the integral of
    D (N.H) over the hemisphere is 1 (Walter et al. 2007, eq. 33)."""
    nh = np.maximum(np.asarray(nh, np.float64), 1e-4)
    a2 = m * m
    q = nh * nh * (a2 - 1.0) + 1.0
    return a2 / (np.pi * q * q)


def smith_g1(cos_t, m):
    """Smith masking for GGX of width ``m`` (Walter et al. 2007, eq. 34)."""
    c = np.clip(np.asarray(cos_t, np.float64), 1e-4, 1.0)
    a2 = m * m
    return 2.0 * c / (c + np.sqrt(a2 + (1.0 - a2) * c * c))


def cook_torrance(n, v, l, m, eta):
    """Normalised microfacet specular times the cosine, ``f (N.L)``, with
    ``f = F D G / (4 (N.L)(N.V))``, D and G of GGX (the lobe of Cycles' GGX and of the glTF
    engines; 0 where N.L or N.V <= 0). Returns shape ``(...)``."""
    n, v, l = (np.asarray(x, np.float64) for x in (n, v, l))
    nl, nv = _dot(n, l), _dot(n, v)
    h = l + v
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)
    nh = np.maximum(_dot(n, h), 1e-4)
    vh = np.maximum(_dot(v, h), 1e-4)
    f = fresnel(vh, eta) * ggx_d(nh, m) * smith_g1(nl, m) * smith_g1(nv, m) / (
        4.0 * np.maximum(nv, 1e-12))
    return np.where((nl > 0) & (nv > 0), f, 0.0)


def hl2_transmission(coeffs, l_ts):
    """``max(0, sum_i c_i (l_ts . b_i'))`` with the basis mirrored to the back (z -> -z)."""
    mirror = HL2_BASIS * np.array([1.0, 1.0, -1.0])
    return np.maximum(np.einsum("...i,ij,...j->...", np.asarray(coeffs, np.float64), mirror,
                                np.asarray(l_ts, np.float64)), 0.0)


def leaf_layers(counts, s, own):
    """Leaf layers in front of a point from the leaf-layer map.

    Parameters
    ----------
    counts : (..., K) float
        Leaves per light-depth slice at the point's texel.
    s : (...) float
        The point's light depth in slices (slice j spans [j, j + 1)).
    own : (...) float
        1 for a leaf receiver (its own entry in its slice is left out), else 0.

    Returns
    -------
    (...) float: the slices in front count whole; the point's own slice is not counted for a
    leaf (``own`` 1: a sunlit leaf on the crown's surface has the rest of its slice behind it)
    and counts by the fraction of it in front for bark and ground (``own`` 0: its leaves taken
    as spread evenly over its depth).
    """
    counts = np.asarray(counts, np.float64)
    s = np.asarray(s, np.float64)[..., None]
    j = np.arange(counts.shape[-1], dtype=np.float64)
    own_w = np.asarray(own, np.float64)[..., None]
    in_front = np.where(s >= j + 1.0, 1.0, (1.0 - own_w) * np.clip(s - j, 0.0, 1.0))
    own_j = np.where((s >= j) & (s < j + 1.0), np.asarray(own, np.float64)[..., None], 0.0)
    return np.sum(np.maximum(counts - own_j, 0.0) * in_front, axis=-1)


def layer_coordinate(u, first, last, growth=1.0, texel_range=True, min_range=0.0625):
    """Where a point falls in the leaf-layer slices of its texel (lighting.vsl
    ``layer_coordinate``; docs/translucency.md §17: deep opacity maps).

    Parameters
    ----------
    u : (...) float
        The point's light depth over the leaves' range, (z - z0) / (z1 - z0).
    first, last : (...) float
        The first and last leaf's ``u`` at the point's texel.
    growth : float
        g: slice k spans [(k/8)^g, ((k+1)/8)^g] of the range.
    texel_range : bool
        The range is the texel's own, ``max(last - first, min_range)``; else 1.

    Returns
    -------
    (...) float: the slice coordinate (slice j spans [j, j + 1)) for :func:`leaf_layers`.
    """
    u, first, last = (np.asarray(a, np.float64) for a in (u, first, last))
    rng = np.maximum(last - first, min_range) if texel_range else 1.0
    t = np.maximum((u - first) / rng, 0.0)
    return 8.0 * (t if growth == 1.0 else np.maximum(t, 1e-12) ** (1.0 / growth))


def layer_visibility(layers, tint):
    """Sun through ``layers`` leaves of per-layer transmittance ``tint`` (rgb): tint^layers."""
    tint = np.maximum(np.asarray(tint, np.float64), 1e-6)
    return np.exp(np.asarray(layers, np.float64)[..., None] * np.log(tint))


def leaf_bounce(albedo, tau, b_near, b_far, sun, sky):
    """Light scattered between leaves that the viewed side of a leaf sends to the viewer
    (lighting.vsl ``vegbake_leaf_bounce``, docs/translucency.md §12).

    Parameters
    ----------
    albedo, tau : (..., 3) float
        The viewed side's reflectance and diffuse transmittance.
    b_near, b_far : (...) float
        ``_VEGBAKE_BOUNCE`` of the viewed side and of the far side.
    sun, sky : (3,) or (..., 3) float
        The sun's irradiance and the sky's mean irradiance E_sky0.

    Returns
    -------
    (..., 3) float: ``(rho b_near + tau b_far) (rho + tau) (sun / 4 + sky) / (pi (1 - (rho +
    tau) (b_near + b_far) / 2))``, the series' denominator held at 0.05 or more.
    """
    albedo, tau = np.asarray(albedo, np.float64), np.asarray(tau, np.float64)
    bn = np.asarray(b_near, np.float64)[..., None]
    bf = np.asarray(b_far, np.float64)[..., None]
    e_nb = (albedo + tau) * (0.25 * np.asarray(sun, np.float64) + np.asarray(sky, np.float64))
    series = 1.0 / np.maximum(1.0 - (albedo + tau) * (0.5 * (bn + bf)), 0.05)
    return (albedo * bn + tau * bf) * e_nb * series / np.pi
