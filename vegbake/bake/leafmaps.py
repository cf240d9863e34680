"""The procedural leaf (no photographs needed): outline, midrib and veins, thickness and
height fields, reflectance and transmittance from the leaf optics (:mod:`vegbake.bake.leafset`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.fft as sfft

from ..errors import OptionsError
from .optics import LeafOptics, leaf_optics
from .leaftypes import _REC709_Y, _STAGE

# --------------------------------------------------------------------------- procedural maps

def _noise(shape, beta, rng, *, texel_mm, band=None, cutoff=None):
    """Zero-mean, unit-std tiling noise over a physical grid.

    Spectrum ``1/f^beta`` (frequencies in cycles/mm), rolled off as
    ``exp(-(f/cutoff)^2)`` so the relief has no detail finer than about
    ``1/cutoff`` mm whatever the resolution; or a Gaussian band ``band=(f0, df)``.
    """
    h, w = shape
    fy = sfft.fftfreq(h, d=texel_mm).astype(np.float32)[:, None]
    fx = sfft.rfftfreq(w, d=texel_mm).astype(np.float32)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    spec = np.empty((h, w // 2 + 1), np.complex64)
    spec.real = rng.standard_normal((h, w // 2 + 1), dtype=np.float32)
    spec.imag = rng.standard_normal((h, w // 2 + 1), dtype=np.float32)
    if band is None:
        amp = f ** (-beta / 2.0)
        if cutoff is not None:
            amp = amp * np.exp(-(f / cutoff) ** 2)
    else:
        f0, df = band
        amp = np.exp(-0.5 * ((f - f0) / df) ** 2)
    amp[0, 0] = 0.0
    n = sfft.irfft2(spec * amp, s=shape)
    return (n / max(n.std(), 1e-12)).astype(np.float32)


def procedural_leaf_maps(size: int, seed: int = 0, *, extent_mm: float = 96.0,
                         optics: LeafOptics | None = None, vein_optics: LeafOptics | None = None):
    """Procedural leaf maps: outline, midrib, secondary and tertiary veins, relief.

    Parameters
    ----------
    size : int
        Texels per side (>= 16).
    seed : int, optional
    extent_mm : float, optional
        Image width in mm.
    optics, vein_optics : LeafOptics, optional
        Colours of the lamina and of the (chlorophyll-poorer) veins; PROSPECT-D
        defaults (veins with a third of the chlorophyll) when omitted.

    Returns
    -------
    dict
        ``alpha`` (H, W) coverage; ``thickness`` (H, W) mm; ``front_height``,
        ``back_height`` (H, W) mm along each side's outward normal;
        ``front_reflectance``, ``back_reflectance``, ``transmittance`` (H, W, 3)
        linear RGB; ``vein`` (H, W) in [0, 1]; ``texel_mm`` float.
    """
    size = int(size)
    if size < 16:
        raise OptionsError(f"leaf map size must be >= 16, got {size}", stage=_STAGE,
                           fix="pass --size 512 or 1024")
    if optics is None:
        optics = leaf_optics()
    if vein_optics is None:
        b = optics.biochemistry
        vein_optics = leaf_optics(replace(b, cab=b.cab / 3.0, car=b.car / 2.0),
                                  wavelengths=optics.wavelengths[:1])
    rng = np.random.default_rng([int(seed), 7219])
    tex = float(extent_mm) / size
    c = (np.arange(size, dtype=np.float32) + 0.5) * tex - 0.5 * extent_mm
    scale = float(extent_mm) / 96.0
    L = float(80.0 * scale * (1 + 0.04 * rng.uniform(-1, 1)))
    W = float(44.0 * scale * (1 + 0.06 * rng.uniform(-1, 1)))
    y0 = -38.0 * scale
    bend = float(0.04 * rng.uniform(-1, 1))
    # Work on the columns the leaf can reach; everything outside is empty.
    reach = 0.5 * W * 1.02 + abs(bend) * L + 2.0 * scale + 2.0 * tex
    c0, c1 = int(np.searchsorted(c, -reach)), int(np.searchsorted(c, reach))
    cols = slice(c0, c1)
    X = c[None, cols]                    # mm, right
    Y = -c[:, None]                      # mm, up (row 0 at the top)
    shape = (size, c1 - c0)
    t = np.broadcast_to((Y - y0) / L, shape)             # 0 at the base, 1 at the tip
    tc = np.clip(t, 0.0, 1.0)
    axis_x = (bend * L) * tc * tc
    dx = X - axis_x                                      # mm from the midrib
    a_, b_ = 0.62, 1.05
    fmax = (a_ / (a_ + b_)) ** a_ * (b_ / (a_ + b_)) ** b_
    half = (0.5 * W / fmax) * (tc ** a_ * (1.0 - tc) ** b_)
    teeth = 1.0 + 0.015 * np.sin((2 * np.pi * 38.0) * tc + float(rng.uniform(0, 2 * np.pi)))
    half = half * teeth
    u = np.abs(dx) / np.maximum(half, 1e-3)              # 0 on the midrib, 1 on the margin
    aa = max(tex, 1e-6)
    inside_t = (t >= 0) & (t <= 1)
    blade = np.clip(0.5 - (np.abs(dx) - half) / aa, 0.0, 1.0) * inside_t
    pet_half = 0.9 * scale
    pet_len = 9.0 * scale
    petiole = np.clip(0.5 - (np.abs(X) - pet_half) / aa, 0.0, 1.0) * np.clip(
        0.5 + (Y - (y0 - pet_len)) / aa, 0.0, 1.0) * (t < 0.02)
    alpha = np.maximum(blade, petiole).astype(np.float32)

    # Veins: extra thickness (mm).
    def ridge(dist, width, amp):
        wd = np.sqrt(width * width + np.float32((0.6 * tex) ** 2))
        return amp * (width / wd) * np.exp(-(dist / wd) ** 2)

    mid_w = (0.9 * scale) * (1.0 - 0.7 * tc) + 0.05
    vein = ridge(dx, mid_w, 0.42 * (1.0 - 0.65 * tc))
    n_sec = 9
    t_k = np.linspace(0.07, 0.82, n_sec) + 0.02 * rng.uniform(-1, 1, n_sec)
    sweep = 0.16 + 0.03 * rng.uniform(-1, 1, (2, n_sec))
    sec = np.zeros_like(vein)
    uc = np.clip(u, 0.0, 1.2)
    t_row = t[:, 0]
    margin = 2.0 / L                                     # 2 mm either side of a vein's rows
    for side in (0, 1):
        sgn = 1.0 if side == 0 else -1.0
        for k in range(n_sec):
            g = float(sweep[side, k])
            rows = np.flatnonzero((t_row > t_k[k] - margin) & (t_row < t_k[k] + g * 1.27 + margin))
            if rows.size == 0:
                continue
            sl = slice(rows[0], rows[-1] + 1)
            ucs, ts, hs = uc[sl], t[sl], half[sl]
            t_v = float(t_k[k]) + g * ucs ** 1.3
            slope = (g * L * 1.3) * np.maximum(ucs, 1e-3) ** 0.3 / np.maximum(hs, 1.0)
            dist = np.abs(ts - t_v) * L / np.sqrt(1.0 + slope * slope)
            fade = np.clip((1.0 - ucs) / 0.15, 0.0, 1.0)
            prof = ridge(dist, (0.4 * scale) * (1.0 - 0.6 * ucs) + 0.05, 0.13 * (1.0 - 0.6 * ucs)) * fade
            prof[(sgn * dx[sl]) <= 0] = 0.0
            np.maximum(sec[sl], prof, out=sec[sl])
    vein = np.maximum(vein, sec)
    f_tert = 0.6 / scale                                 # vein-net cells about 1.7 mm across
    band = _noise((size, size), 0, rng, texel_mm=tex, band=(f_tert, 0.25 * f_tert))[:, cols]
    # ridges along the zero set of band-passed noise: |grad| ~ 2 pi f0, so 0.45 noise
    # units is a line about 0.16 mm wide
    tert = ridge(band, 0.6, 0.02) * (1.0 - np.clip(vein / 0.05, 0, 1))
    vein_extra = (vein + tert).astype(np.float32)
    vein_mask = np.clip(vein_extra / 0.08, 0.0, 1.0)

    lam_noise = _noise((size, size), 3.0, rng, texel_mm=tex, cutoff=0.5 / scale)[:, cols]
    lamina = 0.18 * (1.0 + 0.05 * lam_noise) * (0.85 + 0.15 * (1.0 - np.clip(u, 0, 1) ** 2))
    pet_mask = petiole * (1 - blade)
    thickness = (lamina + vein_extra) * (1 - pet_mask) + 0.85 * pet_mask
    thickness = np.where(alpha > 0, thickness, 0.0).astype(np.float32)

    # Relief of the mid-surface: bulges between veins, a slight cupping.
    bulge = _noise((size, size), 3.0, rng, texel_mm=tex, cutoff=0.25 / scale)[:, cols]
    mid = (0.12 * bulge * (1.0 - vein_mask) + 0.0004 * dx * dx / scale) * (alpha > 0)
    front_height = (mid + 0.5 * lamina - 0.2 * vein_extra).astype(np.float32)
    back_height = (-mid + 0.5 * lamina + 1.2 * vein_extra).astype(np.float32)
    outside = alpha <= 0
    front_height[outside] = 0.0
    back_height[outside] = 0.0

    # Colours (linear RGB) from PROSPECT; veins chlorophyll-poorer, back lighter.
    var = 1.0 + 0.06 * _noise((size, size), 2.5, rng, texel_mm=tex, cutoff=1.0 / scale)[:, cols, None]
    r_leaf = np.clip(np.asarray(optics.reflectance_rgb), 0, 1)
    r_vein = np.clip(np.asarray(vein_optics.reflectance_rgb), 0, 1)
    vm = vein_mask[..., None]
    front_r = (r_leaf * (1 - vm) + r_vein * vm) * var
    grey = (front_r @ _REC709_Y)[..., None]
    back_r = 1.35 * (0.75 * front_r + 0.25 * grey)
    t_leaf = np.clip(np.asarray(optics.transmittance_rgb), 0, 1)
    t_vein = np.clip(np.asarray(vein_optics.transmittance_rgb), 0, 1)
    trans = (t_leaf * (1 - vm) + t_vein * vm) * var
    def full(a, fill=0.0):
        out = np.empty((size, size) + a.shape[2:], np.float32)
        out[...] = fill
        out[:, cols] = a
        return out

    return {
        "alpha": full(alpha),
        "thickness": full(thickness),
        "front_height": full(front_height),
        "back_height": full(back_height),
        "front_reflectance": full(np.clip(front_r, 0, 1), r_leaf),
        "back_reflectance": full(np.clip(back_r, 0, 1), np.clip(1.35 * r_leaf, 0, 1)),
        "transmittance": full(np.clip(trans, 0, 1), t_leaf),
        "vein": full(vein_mask),
        "texel_mm": tex,
    }
