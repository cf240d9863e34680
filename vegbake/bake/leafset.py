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

import time
from dataclasses import asdict, replace

import numpy as np

from ..errors import BakeError, OptionsError
from .hl2 import (SlabOptics, bake_hl2, decode_normals, encode_normals, height_from_normals,
                  normals_from_height)
from .multipole import total_reflectance, total_transmittance
from .optics import (BOUSQUET_INDEX, BOUSQUET_ROUGHNESS, RGB_WAVELENGTHS, LeafOptics, leaf_optics,
                     linear_to_srgb, srgb_to_linear)
from .leaffiles import check_manifest, read_leaf_bake, read_manifest, write_leaf_bake
from .leafmaps import procedural_leaf_maps
from .leaftypes import _FORMAT, _STAGE, IMAGE_KEYS, MANIFEST_NAME, LeafBake, LeafOptions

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
    "read_manifest",
    "check_manifest",
    "leaf_transmittance",
    "leaf_color",
]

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
