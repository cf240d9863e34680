"""Leaf texture sets (Kusternig §3.2): albedo, normal, thickness, translucency and HL2 maps.

A :class:`LeafBake` holds, per side (``front``, ``back``), the four textures of the
paper plus the shared thickness map, the encoding of the HL2 coefficients and the
optical parameters.  It is made either procedurally (:func:`make_leaf_bake`: a
leaf outline with midrib, secondary and tertiary veins, so examples and tests need
no photographs) or from a user's maps (:func:`bake_leaf`), written as PNGs plus a
JSON manifest (:func:`write_leaf_bake`) and read back (:func:`read_leaf_bake`).

Conventions (see docs/translucency.md)
--------------------------------------
- Both sides share one UV layout: texel ``(i, j)`` of every map is the same point
  of the leaf.  Row 0 is the top of the image (glTF UV origin).  The leaf's tip
  points to the top, the petiole to the bottom.
- ``*_albedo`` (H, W, 4) and ``*_translucency`` (H, W, 3) hold **sRGB-encoded**
  values in [0, 1] (glTF colour-texture convention); alpha is linear coverage.
- ``*_normal`` (H, W, 3): tangent-space normals encoded ``(n + 1)/2``, x right,
  y toward the top of the image, z out of that side.  The back side's frame is
  the front's with ``z -> -z`` (a back face with the same UVs and MikkTSpace
  tangents), so a flat leaf has ``(0.5, 0.5, 1)`` on both sides.
- ``front_hl2`` is what the *front* shows when light comes from behind (it is
  baked from the back side's normals); ``back_hl2`` the converse.  Evaluate with
  the light direction in the viewed side's tangent frame (``l_z < 0``) and the
  mirrored basis :data:`vegbake.bake.hl2.HL2_BASIS_BACK`:
  ``t = sum_i c_i (l . b_i')``.  Raw floats; encoded as ``code = c * hl2_scale + hl2_bias``.
- Shaded translucency (linear RGB):
  ``t(l) * srgb_to_linear(translucency) * params["translucency_gain"]``.
- ``thickness`` (H, W): millimetres.
"""

from __future__ import annotations

import io
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.fft as sfft

from ..errors import BakeError, InputError, OptionsError
from .hl2 import (HL2Options, SlabOptics, bake_hl2, decode_normals, encode_normals,
                  height_from_normals, normals_from_height)
from .multipole import total_reflectance, total_transmittance
from .optics import (BOUSQUET_INDEX, BOUSQUET_ROUGHNESS, DEFAULT_WAVELENGTH, REFERENCE_THICKNESS,
                     RGB_WAVELENGTHS, LeafBiochemistry, LeafOptics, leaf_optics, linear_to_srgb,
                     srgb_to_linear)

__all__ = [
    "LeafOptions",
    "LeafBake",
    "IMAGE_KEYS",
    "MANIFEST_NAME",
    "procedural_leaf_maps",
    "procedural_hl2_inputs",
    "make_leaf_bake",
    "bake_leaf",
    "write_leaf_bake",
    "read_leaf_bake",
    "leaf_transmittance",
    "leaf_color",
]

#: The images every bake has.
IMAGE_KEYS = ("front_albedo", "front_normal", "front_translucency", "front_hl2",
              "back_albedo", "back_normal", "back_translucency", "back_hl2", "thickness")
MANIFEST_NAME = "leaf.json"
_FORMAT = "vegbake-leaf/1"
_REC709_Y = np.array([0.2126, 0.7152, 0.0722])
_STAGE = "leaf"


@dataclass(frozen=True)
class LeafOptions:
    """Options of a leaf bake.

    Attributes
    ----------
    biochemistry : LeafBiochemistry
        PROSPECT-D leaf parameters.
    wavelength : float
        nm, single-wavelength mode (Kusternig: 510 nm).
    rgb : bool
        Bake three HL2 maps at :data:`~vegbake.bake.optics.RGB_WAVELENGTHS` instead.
    reference_thickness : float
        mm, where the slab is fitted to PROSPECT.
    extent_mm : float
        Width of the whole image in mm (the texel size is ``extent_mm / size``);
        the procedural leaf is about 80 mm long and 44 mm wide in a 96 mm square.
    hl2 : HL2Options
    """

    biochemistry: LeafBiochemistry = field(default_factory=LeafBiochemistry)
    wavelength: float = DEFAULT_WAVELENGTH
    rgb: bool = False
    reference_thickness: float = REFERENCE_THICKNESS
    extent_mm: float = 96.0
    hl2: HL2Options = field(default_factory=HL2Options)

    def __post_init__(self):
        if not (np.isfinite(self.extent_mm) and self.extent_mm > 0):
            raise OptionsError(f"leaf extent must be > 0 mm, got {self.extent_mm}", stage=_STAGE,
                               fix="pass --extent-mm (the image width in millimetres)")


@dataclass(frozen=True)
class LeafBake:
    """A baked leaf texture set.

    Attributes
    ----------
    size : int
        Edge length of the (square) maps, texels.
    images : dict of str to ndarray
        :data:`IMAGE_KEYS` (see the module notes for each one's encoding); in RGB mode
        also ``front_hl2_r/g/b``, ``back_hl2_r/g/b`` (``*_hl2`` is then the green one).
    hl2_scale, hl2_bias : (3,) float
        Per-channel encoding of every HL2 map, ``code = c * scale + bias`` in [0, 1];
        decode ``c = (code - bias) / scale``.
    params : dict
        Optical parameters and provenance (JSON-ready).
    """

    size: int
    images: dict
    hl2_scale: np.ndarray
    hl2_bias: np.ndarray
    params: dict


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


# --------------------------------------------------------------------------- baking

def _optics_for(options: LeafOptions) -> LeafOptics:
    wl = RGB_WAVELENGTHS if options.rgb else (options.wavelength,)
    return leaf_optics(options.biochemistry, wavelengths=wl,
                       reference_thickness=options.reference_thickness)


def _hl2_encoding(maps):
    """Per-channel scale and bias mapping every map's range to [0, 1]."""
    stack = np.concatenate([m.reshape(-1, 3) for m in maps])
    lo = stack.min(axis=0).astype(np.float64)
    hi = stack.max(axis=0).astype(np.float64)
    span = np.maximum(hi - lo, 1e-12)
    scale = 1.0 / span
    bias = -lo * scale
    return scale, bias


def _assemble(*, alpha, thickness, front_normal, back_normal, front_height, back_height,
              front_albedo, back_albedo, translucency_lin, texel_mm, optics: LeafOptics,
              options: LeafOptions, extra_params, report, progress=None, done=0, total=0):
    size = alpha.shape[0]
    mask = alpha
    inside = mask > 0.5
    if not np.any(inside):
        raise BakeError("the leaf covers no texel (alpha <= 0.5 everywhere)", stage=_STAGE,
                        fix="check the albedo's alpha channel or the thickness map")
    t_in = thickness[mask > 0]
    if t_in.size == 0 or t_in.min() <= 0:
        raise BakeError(f"thickness inside the leaf must be > 0 mm (min {t_in.min():.4g} mm)",
                        stage=_STAGE, fix="check the thickness map and --thickness-range")
    hl2 = {}
    times = {}
    for i, wl in enumerate(optics.wavelengths):
        slab = SlabOptics(optics.sigma_a[i], optics.sigma_s[i], optics.eta[i])
        for side, lit_n, lit_h in (("front", back_normal, back_height),
                                   ("back", front_normal, front_height)):
            rep = {}
            t0 = time.perf_counter()
            hl2[(side, i)] = bake_hl2(lit_n, lit_h, thickness, mask, texel_mm, slab, options.hl2,
                                      report=rep)
            rep["total_s"] = time.perf_counter() - t0
            times[f"{side}_{wl:g}nm"] = rep
            done += 1
            if progress is not None:
                progress(done, total)
    main = 1 if options.rgb else 0
    scale, bias = _hl2_encoding(list(hl2.values()))

    # Translucency tint: linear RGB transmittance normalised by its maximum over the leaf.
    t_max = float(max(translucency_lin[inside].max(), 1e-6))
    tint = np.clip(translucency_lin / t_max, 0.0, 1.0)
    t_ref = np.array([total_transmittance(optics.sigma_a[i], optics.sigma_s[i],
                                          options.reference_thickness, optics.eta[i])
                      for i in range(len(optics.wavelengths))])
    gain = t_max / t_ref
    d_mean = float(thickness[inside].mean())
    i_main = main
    t_mean = float(total_transmittance(optics.sigma_a[i_main], optics.sigma_s[i_main], d_mean,
                                       optics.eta[i_main]))
    # Mean physical RGB transmittance at normal incidence: tint * gain * T_tot(d(x)).
    t_leaf = thickness[inside].astype(np.float64)
    d_tab = np.linspace(float(t_leaf.min()), float(t_leaf.max()) + 1e-9, 257)

    def t_tot_map(i):        # T_tot(d(x)) through a fine table (smooth in d)
        tab = total_transmittance(optics.sigma_a[i], optics.sigma_s[i], d_tab, optics.eta[i])
        return np.interp(t_leaf, d_tab, tab)

    if len(optics.wavelengths) == 3:
        t_maps = np.stack([t_tot_map(i) for i in range(3)], axis=-1)
    else:
        t_maps = t_tot_map(0)[:, None]
    rgb_mean = (tint[inside] * gain * t_maps).mean(axis=0)

    srgb_tint = linear_to_srgb(tint).astype(np.float32)
    images = {
        "front_albedo": np.concatenate([linear_to_srgb(front_albedo), alpha[..., None]], -1).astype(np.float32),
        "back_albedo": np.concatenate([linear_to_srgb(back_albedo), alpha[..., None]], -1).astype(np.float32),
        "front_normal": encode_normals(front_normal),
        "back_normal": encode_normals(back_normal),
        "front_translucency": srgb_tint,
        "back_translucency": srgb_tint.copy(),
        "front_hl2": hl2[("front", main)],
        "back_hl2": hl2[("back", main)],
        "thickness": np.asarray(thickness, np.float32),
    }
    if options.rgb:
        for side in ("front", "back"):
            for i, ch in enumerate("rgb"):
                images[f"{side}_hl2_{ch}"] = hl2[(side, i)]
    params = {
        "format": _FORMAT,
        "wavelength": float(optics.wavelengths[main]),
        "wavelengths": list(optics.wavelengths),
        "rgb": bool(options.rgb),
        "sigma_a": float(optics.sigma_a[main]),
        "sigma_s": float(optics.sigma_s[main]),
        "eta": float(optics.eta[main]),
        "sigma_a_all": list(optics.sigma_a),
        "sigma_s_all": list(optics.sigma_s),
        "eta_all": list(optics.eta),
        "prospect_r": list(optics.prospect_r),
        "prospect_t": list(optics.prospect_t),
        "reference_thickness": float(options.reference_thickness),
        "thickness_range": [float(t_in.min()), float(t_in.max())],
        "thickness_mean": d_mean,
        "T_tot_mean": t_mean,
        "T_tot": t_mean,
        "R_tot": float(total_reflectance(optics.sigma_a[i_main], optics.sigma_s[i_main], d_mean,
                                         optics.eta[i_main])),
        "texel_mm": float(texel_mm),
        "roughness": BOUSQUET_ROUGHNESS,
        "specular_ior": BOUSQUET_INDEX,
        "translucency_gain": [float(g) for g in gain],
        "translucency_color_mean": [float(v) for v in rgb_mean],
        "transmittance_rgb_prospect": list(optics.transmittance_rgb),
        "reflectance_rgb_prospect": list(optics.reflectance_rgb),
        "biochemistry": asdict(optics.biochemistry),
        "hl2_options": asdict(options.hl2),
        "hl2_basis": "lit-side frame HL2 basis; in the viewed side's frame use (bx, by, -bz), l_z < 0",
        "hl2_encoding": "code = c * hl2_scale + hl2_bias (per channel), 16-bit PNG; exact floats in .npy",
    }
    params.update(extra_params)
    if report is not None:
        report["hl2"] = times
    return LeafBake(size=int(size), images=images, hl2_scale=scale, hl2_bias=bias, params=params)


def procedural_hl2_inputs(size: int = 512, seed: int = 0, options: LeafOptions = LeafOptions(), *,
                          side: str = "front"):
    """What :func:`make_leaf_bake` feeds :func:`~vegbake.bake.hl2.bake_hl2` for one side.

    For tests and benchmarks.  ``side`` is the *viewed* side; its HL2 map is baked
    from the other side's normals and height.

    Returns
    -------
    dict
        ``normals`` (H, W, 3), ``height`` (H, W), ``thickness`` (H, W), ``mask`` (H, W),
        ``texel_mm`` float, ``slab`` SlabOptics (the main wavelength).
    """
    if side not in ("front", "back"):
        raise OptionsError(f"side {side!r} is invalid, it must be one of front, back", stage=_STAGE)
    optics = _optics_for(options)
    maps = procedural_leaf_maps(size, seed, extent_mm=options.extent_mm, optics=optics)
    lit = "back" if side == "front" else "front"
    tex = maps["texel_mm"]
    i = 1 if options.rgb else 0
    return {"normals": normals_from_height(maps[f"{lit}_height"], tex), "height": maps[f"{lit}_height"],
            "thickness": maps["thickness"], "mask": maps["alpha"], "texel_mm": tex,
            "slab": SlabOptics(optics.sigma_a[i], optics.sigma_s[i], optics.eta[i])}


def make_leaf_bake(size: int = 512, seed: int = 0, options: LeafOptions = LeafOptions(), *,
                   report=None, progress=None) -> LeafBake:
    """A procedural leaf texture set and its HL2 bake.

    Parameters
    ----------
    size : int, optional
        Texels per side.
    seed : int, optional
        Same seed and options, same arrays (and bytes once written).
    options : LeafOptions, optional
    report : dict, optional
        Filled with stage times (s).
    progress : callable, optional
        ``progress(done, total)`` after each step (optics, maps, one HL2 bake per side and
        wavelength, assembly): a live bar with ETA (``Context.step``).

    Returns
    -------
    LeafBake
    """
    t0 = time.perf_counter()
    optics = _optics_for(options)
    total = 3 + 2 * len(optics.wavelengths)

    def step(done):
        if progress is not None:
            progress(done, total)

    step(0)
    b = optics.biochemistry
    vein_optics = leaf_optics(replace(b, cab=b.cab / 3.0, car=b.car / 2.0),
                              wavelengths=optics.wavelengths[:1],
                              reference_thickness=options.reference_thickness)
    t1 = time.perf_counter()
    step(1)
    maps = procedural_leaf_maps(size, seed, extent_mm=options.extent_mm, optics=optics,
                                vein_optics=vein_optics)
    tex = maps["texel_mm"]
    fn = normals_from_height(maps["front_height"], tex)
    bn = normals_from_height(maps["back_height"], tex)
    t2 = time.perf_counter()
    step(2)
    bake = _assemble(alpha=maps["alpha"], thickness=maps["thickness"], front_normal=fn, back_normal=bn,
                     front_height=maps["front_height"], back_height=maps["back_height"],
                     front_albedo=maps["front_reflectance"], back_albedo=maps["back_reflectance"],
                     translucency_lin=maps["transmittance"], texel_mm=tex, optics=optics,
                     options=options, extra_params={"procedural": True, "seed": int(seed)},
                     report=report, progress=progress, done=2, total=total)
    step(total)
    if report is not None:
        report.update({"optics_s": t1 - t0, "maps_s": t2 - t1,
                       "bake_s": time.perf_counter() - t2, "total_s": time.perf_counter() - t0})
    return bake


def _square(name, a, size):
    if a.shape[0] != a.shape[1] or (size is not None and a.shape[:2] != (size, size)):
        raise BakeError(f"{name} map is {a.shape[1]}x{a.shape[0]}, expected square "
                        f"{size or a.shape[0]}x{size or a.shape[0]}", stage=_STAGE,
                        fix="resample every map to one square size (e.g. 1024x1024)")


def bake_leaf(thickness, front_normal, /, back_normal=None, *, front_albedo=None, back_albedo=None,
              front_translucency=None, back_translucency=None, front_height=None, back_height=None,
              options: LeafOptions = LeafOptions(), report=None) -> LeafBake:
    """Bake a user's leaf maps.

    Parameters
    ----------
    thickness : (N, N) float
        mm (> 0 inside the leaf).
    front_normal : (N, N, 3) float
        Encoded tangent-space normals in [0, 1] (glTF / OpenGL, green up).
    back_normal : (N, N, 3) float, optional
        The back side's normals in its frame (module notes); by default the front
        surface's normals mirrored to the back (a sheet of even thickness).
    front_albedo, back_albedo : (N, N, 4) or (N, N, 3) float, optional
        sRGB-encoded; alpha (the cutout) from the front albedo, else ``thickness > 0``.
        PROSPECT colours when omitted; a missing back albedo copies the front.
    front_translucency, back_translucency : (N, N, 3) float, optional
        sRGB-encoded transmitted colour; PROSPECT's transmittance colour when omitted.
    front_height, back_height : (N, N) float, optional
        mm, for self-shadowing; integrated from the normals when omitted.
    options : LeafOptions, optional
        ``extent_mm`` sets the texel size, ``extent_mm / N``.
    report : dict, optional

    Returns
    -------
    LeafBake
    """
    t0 = time.perf_counter()
    thickness = np.asarray(thickness, np.float32)
    if thickness.ndim == 3:
        thickness = thickness[..., 0]
    _square("thickness", thickness, None)
    size = thickness.shape[0]
    fn = decode_normals(np.asarray(front_normal, np.float32)[..., :3])
    _square("front normal", fn, size)
    if back_normal is None:
        bn = fn * np.array([-1.0, -1.0, 1.0], np.float32)
    else:
        bn = decode_normals(np.asarray(back_normal, np.float32)[..., :3])
        _square("back normal", bn, size)
    optics = _optics_for(options)
    if front_albedo is not None:
        fa = np.asarray(front_albedo, np.float32)
        _square("front albedo", fa, size)
        alpha = fa[..., 3] if fa.shape[-1] == 4 else (thickness > 0).astype(np.float32)
        fa_lin = srgb_to_linear(fa[..., :3])
    else:
        alpha = (thickness > 0).astype(np.float32)
        fa_lin = np.broadcast_to(np.clip(optics.reflectance_rgb, 0, 1), (size, size, 3))
    if back_albedo is not None:
        ba = np.asarray(back_albedo, np.float32)
        _square("back albedo", ba, size)
        ba_lin = srgb_to_linear(ba[..., :3])
    else:
        ba_lin = fa_lin
    if front_translucency is not None:
        tr = np.asarray(front_translucency, np.float32)
        _square("translucency", tr, size)
        tr_lin = srgb_to_linear(tr[..., :3])
    elif back_translucency is not None:
        tr_lin = srgb_to_linear(np.asarray(back_translucency, np.float32)[..., :3])
    else:
        tr_lin = np.broadcast_to(np.clip(optics.transmittance_rgb, 0, 1), (size, size, 3))
    tex = options.extent_mm / size
    fh = front_height if front_height is not None else height_from_normals(fn, tex)
    bh = back_height if back_height is not None else height_from_normals(bn, tex)
    bake = _assemble(alpha=np.asarray(alpha, np.float32), thickness=thickness, front_normal=fn,
                     back_normal=bn, front_height=fh, back_height=bh,
                     front_albedo=np.asarray(fa_lin, np.float32), back_albedo=np.asarray(ba_lin, np.float32),
                     translucency_lin=np.asarray(tr_lin, np.float32), texel_mm=tex, optics=optics,
                     options=options, extra_params={"procedural": False}, report=report)
    if report is not None:
        report["total_s"] = time.perf_counter() - t0
    return bake


# --------------------------------------------------------------------------- files

def _png_plan(bake: LeafBake):
    """key -> (file name, bits, array of [0, 1] codes)."""
    plan = {}
    for key in ("front_albedo", "back_albedo", "front_normal", "back_normal",
                "front_translucency", "back_translucency"):
        plan[key] = (f"{key}.png", 8, bake.images[key])
    for key, img in bake.images.items():
        if "_hl2" in key:
            plan[key] = (f"{key}.png", 16, img * bake.hl2_scale.astype(np.float32) + bake.hl2_bias.astype(np.float32))
    t = bake.images["thickness"]
    t_max = float(max(t.max(), 1e-6))
    plan["thickness"] = ("thickness.png", 16, t / t_max)
    return plan, t_max


def _npy_bytes(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def write_leaf_bake(bake: LeafBake, outdir) -> dict:
    """Write the bake: PNGs (glTF-ready), exact ``.npy`` floats and ``leaf.json``.

    The set is written into a hidden temporary folder beside (or, when OUTDIR exists, inside)
    OUTDIR and lands whole: a new OUTDIR is that folder renamed, an existing one gets its
    files renamed in with the interrupt signals held and the folder locked, ``leaf.json``
    last.  An error or an interrupt (Ctrl-C, SIGTERM) before then removes the temporary
    folder, so OUTDIR holds the previous set or nothing, never part of a set, and a re-run
    needs no ``--force``.

    Parameters
    ----------
    bake : LeafBake
    outdir : str or Path

    Returns
    -------
    dict
        The manifest written.
    """
    import os
    import shutil
    import tempfile

    from ..io.files import _signals_held, directory_lock
    from ..io.images import encode_png

    out = Path(outdir)
    fresh = not out.exists()
    where = out.parent if fresh else out
    try:
        where.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".leafset.", suffix=".tmp", dir=where))
    except OSError as exc:
        raise OptionsError(f"cannot write the leaf set ({exc.strerror or exc})", stage=_STAGE,
                           path=str(out), fix="choose a writable OUTDIR") from None
    try:
        plan, t_max = _png_plan(bake)
        files = {}
        names = []
        for key, (name, bits, codes) in plan.items():
            (tmp / name).write_bytes(encode_png(codes, bits))
            files[key] = {"png": name, "bits": bits}
            names.append(name)
        for key, img in bake.images.items():
            if "_hl2" in key or key == "thickness":
                name = f"{key}.npy"
                (tmp / name).write_bytes(_npy_bytes(np.asarray(img, np.float32)))
                files[key]["npy"] = name
                names.append(name)
        files["thickness"]["scale_mm"] = t_max
        manifest = {
            "format": _FORMAT,
            "size": int(bake.size),
            "hl2_scale": [float(v) for v in bake.hl2_scale],
            "hl2_bias": [float(v) for v in bake.hl2_bias],
            "files": files,
            "encodings": {
                "albedo": "sRGB-encoded RGB, linear alpha (cutout), 8-bit",
                "normal": "tangent space (n + 1)/2, x right, y up the image, z out of that side, 8-bit",
                "translucency": "sRGB-encoded tint; linear RGB = srgb_to_linear(tint) * translucency_gain * t(l)",
                "hl2": "16-bit, c = (code - hl2_bias) / hl2_scale per channel; exact float32 in .npy",
                "thickness": "16-bit, mm = code * scale_mm; exact float32 in .npy",
            },
            "params": bake.params,
        }
        text = json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n"
        (tmp / MANIFEST_NAME).write_text(text, encoding="utf-8")
        names.append(MANIFEST_NAME)
        umask = os.umask(0)
        os.umask(umask)
        for name in names:
            os.chmod(tmp / name, 0o666 & ~umask)
        with directory_lock([out / MANIFEST_NAME if not fresh else out]), _signals_held():
            if fresh and not out.exists():
                os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700
                os.rename(tmp, out)  # the whole set appears at once
                tmp = None
            else:
                for name in names:  # leaf.json last: a reader sees the old set or the new
                    os.replace(tmp / name, out / name)
    except OSError as exc:
        raise OptionsError(f"cannot write the leaf set ({exc.strerror or exc})", stage=_STAGE,
                           path=str(out), fix="choose a writable OUTDIR") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return manifest


def _manifest_error(key: str, problem: str, mpath) -> InputError:
    return InputError(f"leaf.json key {key!r} {problem}", stage=_STAGE, path=str(mpath),
                      fix="re-run `vegbake leaf make/bake`, or fix that key (docs/format.md, leaf sets)")


def _finite_list(value, n=None) -> bool:
    return (isinstance(value, list) and (n is None or len(value) == n) and len(value) > 0
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in value))


def read_manifest(mpath) -> dict:
    """The parsed and checked leaf.json at ``mpath`` (one-line :class:`InputError` otherwise)."""
    from ..io.source import read_bytes

    try:
        manifest = json.loads(read_bytes(mpath, stage=_STAGE).decode("utf-8"))
    except RecursionError:
        raise InputError("cannot parse the leaf manifest (JSON nested too deeply)", stage=_STAGE,
                         path=str(mpath), fix="re-run the leaf bake") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"cannot parse the leaf manifest ({' '.join(str(exc).split())})",
                         stage=_STAGE, path=str(mpath), fix="re-run the leaf bake") from None
    check_manifest(manifest, mpath)
    return manifest


def check_manifest(manifest, mpath="leaf.json") -> None:
    """Validate a leaf.json against its schema; the error names the key that is wrong.

    Raises
    ------
    InputError
        ``leaf.json key 'size' must be an integer in 16..8192, got 'big'`` and the like.
    """
    if not isinstance(manifest, dict):
        raise InputError(f"leaf.json must be a JSON object, got a {type(manifest).__name__}",
                         stage=_STAGE, path=str(mpath), fix="re-run `vegbake leaf make/bake`")
    for key in ("format", "size", "hl2_scale", "hl2_bias", "files", "params"):
        if key not in manifest:
            raise _manifest_error(key, "is missing", mpath)
    if manifest["format"] != _FORMAT:
        raise _manifest_error("format", f"is {manifest['format']!r}, expected {_FORMAT!r}", mpath)
    size = manifest["size"]
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 8192:
        raise _manifest_error("size", f"must be an integer in 16..8192, got {size!r}"[:120], mpath)
    for key in ("hl2_scale", "hl2_bias"):
        if not _finite_list(manifest[key], 3):
            raise _manifest_error(key, f"must be a list of 3 finite numbers, got "
                                       f"{manifest[key]!r}"[:160], mpath)
    if any(x == 0 for x in manifest["hl2_scale"]):
        raise _manifest_error("hl2_scale", "must not hold 0 (codes are divided by it)", mpath)
    files = manifest["files"]
    if not isinstance(files, dict):
        raise _manifest_error("files", "must be an object of {name: {png, bits[, npy]}}", mpath)
    missing = [k for k in IMAGE_KEYS if k not in files]
    if missing:
        raise _manifest_error(f"files.{missing[0]}", "is missing", mpath)
    for key, entry in files.items():
        if not isinstance(entry, dict):
            raise _manifest_error(f"files.{key}", "must be an object with 'png' (and 'npy')", mpath)
        if "png" not in entry and "npy" not in entry:
            raise _manifest_error(f"files.{key}", "names no 'png' or 'npy' file", mpath)
        for kind in ("png", "npy"):
            name = entry.get(kind)
            if kind in entry and (not isinstance(name, str) or not name or "/" in name
                                  or "\\" in name or name in (".", "..")):
                raise _manifest_error(f"files.{key}.{kind}", "must be a file name inside the leaf "
                                      f"directory, got {name!r}"[:120], mpath)
        bits = entry.get("bits", 8)
        if bits not in (8, 16) or isinstance(bits, bool):
            raise _manifest_error(f"files.{key}.bits", f"must be 8 or 16, got {bits!r}", mpath)
    params = manifest["params"]
    if not isinstance(params, dict):
        raise _manifest_error("params", "must be an object", mpath)
    if "translucency_color_mean" in params and not _finite_list(params["translucency_color_mean"], 3):
        raise _manifest_error("params.translucency_color_mean", "must be a list of 3 finite "
                              "numbers", mpath)
    for key in ("roughness", "translucency_gain"):
        v = params.get(key)
        if v is not None and not (_finite_list(v) or (isinstance(v, (int, float))
                                                       and not isinstance(v, bool)
                                                       and math.isfinite(v))):
            raise _manifest_error(f"params.{key}", f"must be a finite number, got {v!r}"[:120],
                                  mpath)


def read_leaf_bake(outdir) -> LeafBake:
    """Read a bake written by :func:`write_leaf_bake` (what ``vegbake build --leaf DIR`` reuses).

    Colour, normal maps come from the PNGs; HL2 and thickness from the exact ``.npy``.

    Parameters
    ----------
    outdir : str or Path

    Returns
    -------
    LeafBake
    """
    from ..io.images import read_image
    from .leafcheck import checked_map

    d = Path(outdir)
    mpath = d / MANIFEST_NAME
    if not mpath.is_file():
        raise InputError(f"no {MANIFEST_NAME} in the leaf directory", stage=_STAGE, path=str(d),
                         fix="run `vegbake leaf make DIR` or `vegbake leaf bake ... DIR` first")
    from ..io.source import check_regular_file, read_bytes

    manifest = read_manifest(mpath)
    size = int(manifest["size"])
    images = {}
    for key, entry in manifest["files"].items():
        for kind in ("npy", "png"):
            if kind in entry:
                check_regular_file(d / entry[kind], _STAGE, fix="re-run the leaf bake")
        if "npy" in entry:
            p = d / entry["npy"]
            try:
                arr = np.load(p, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise InputError(f"cannot read {entry['npy']} ({exc})", stage=_STAGE, path=str(p),
                                 fix="re-run the leaf bake") from None
        else:
            arr = read_image(d / entry["png"], stage=_STAGE)
            if key.endswith("normal") or key.endswith("translucency"):
                arr = arr[..., :3]
        expect = (size, size)
        if arr.ndim < 2 or arr.shape[:2] != expect:
            shown = "x".join(str(n) for n in arr.shape[1::-1]) if arr.ndim >= 2 else \
                f"{arr.ndim}-d {arr.shape}"
            raise InputError(f"{key} is {shown}, manifest says {size}x{size}",
                             stage=_STAGE, path=str(d), fix="re-run the leaf bake")
        images[key] = checked_map(key, arr, d / entry.get("npy", entry.get("png")))
    missing = [k for k in IMAGE_KEYS if k not in images]
    if missing:
        raise InputError(f"leaf set lacks {', '.join(missing)}", stage=_STAGE, path=str(d),
                         fix="re-run the leaf bake")
    return LeafBake(size=size, images=images, hl2_scale=np.asarray(manifest["hl2_scale"], np.float64),
                    hl2_bias=np.asarray(manifest["hl2_bias"], np.float64), params=manifest["params"])


# --------------------------------------------------------------------------- for the AO bake

def leaf_transmittance(bake: LeafBake) -> float:
    """Fraction of light one leaf layer transmits in its strongest channel (green).

    The maximum of ``params["translucency_color_mean"]``, the leaf's mean linear-RGB
    transmittance at normal incidence.  The RGB attenuation of one layer is
    ``leaf_transmittance(bake) * leaf_color(bake)`` (``leaf_color`` peaks at 1).

    Parameters
    ----------
    bake : LeafBake

    Returns
    -------
    float
    """
    rgb = np.clip(np.asarray(bake.params["translucency_color_mean"], np.float64), 0.0, 1.0)
    return float(rgb.max())


def leaf_color(bake: LeafBake):
    """Colour of the light a leaf transmits, normalised to a maximum of 1.

    Parameters
    ----------
    bake : LeafBake

    Returns
    -------
    (3,) float
        Linear RGB, ``translucency_color_mean / max(translucency_color_mean)``.
    """
    rgb = np.clip(np.asarray(bake.params["translucency_color_mean"], np.float64), 0.0, None)
    peak = float(rgb.max())
    if peak <= 0:
        return np.ones(3)
    return rgb / peak
