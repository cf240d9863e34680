"""HL2 inputs estimated from a user's own leaf texture (colour + alpha, or colour + opacity).

A generator ships a leaf as a colour image with an alpha cutout; the HL2 bake
(:func:`vegbake.bake.leafset._assemble`) also needs a thickness map, both sides' normals and
heights and a translucency colour.  Where the user gives no thickness or normal map, they are
estimated from the image (docs/translucency.md, "Leaves from the user's texture"):

- **Mask**: alpha > 0.5 (or the opacity map), resampled with the colour to ``size`` x
  ``size`` texels over the image's whole UV square (glTF samples every map of a material in
  the same UV space, so an atlas of several leaves works as one image).
- **Lamina thickness** falls toward the margin: with ``D`` the distance to the outline
  (Euclidean distance transform) and ``D_max`` its largest value in that leaf (connected
  component), ``u = 1 - D / D_max`` is 0 on the leaf's medial line and 1 at the margin and
  ``d_lam = d_ref (0.85 + 0.15 (1 - u^2))``: the profile of the procedural leaf
  (:func:`~vegbake.bake.leafset.procedural_leaf_maps`), at the PROSPECT reference thickness
  ``d_ref`` (0.2 mm, a typical dicot blade of 0.1-0.3 mm).
- **Veins from luminance**: veins hold less chlorophyll, so they are lighter than the lamina
  around them (the procedural leaf colours them from PROSPECT with a third of the
  chlorophyll).  ``v = clip((Y - <Y>_1mm) / q99, 0, 1)``, the positive part of the linear
  luminance above its 1 mm neighbourhood mean inside the leaf (a normalised convolution, so
  the outline does not count), over its 99th percentile; veins add ``0.25 v`` mm
  (the procedural midrib adds 0.42 mm at the base, secondary veins 0.13 mm).
- **Heights and normals**: as the procedural leaf, front ``0.5 d_lam - 0.2 vein`` and back
  ``0.5 d_lam + 1.2 vein`` (veins stand out on the underside), normals by central
  differences; a given normal map replaces the front's (the back mirrors it).
- **Translucency colour from the albedo through PROSPECT-D**: the leaf pigments (chlorophyll
  a+b, carotenoids, brown pigments) are fitted so that PROSPECT's reflectance colour has the
  chromaticity of the texture's mean linear albedo inside the leaf; that leaf's
  transmittance-to-reflectance ratio per channel then turns each texel's albedo into its
  transmitted colour, ``t(x) = albedo(x) T_rgb / R_rgb``, so the transmitted and reflected
  colours come from one leaf.  The same pigments give the slab's optical coefficients.

Given maps always win over these estimates (:func:`estimate_leaf_bake` ``normal=``,
``thickness=``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import BakeError
from .optics import LeafBiochemistry, REFERENCE_THICKNESS, srgb_to_linear

__all__ = ["resample_square", "estimate_thickness", "vein_map", "fit_pigments",
           "estimate_leaf_inputs", "estimate_leaf_bake", "leaf_extent_mm", "ESTIMATE_METHOD"]

_Y = np.array([0.2126, 0.7152, 0.0722])
#: One line per estimated map, for ``leaf.json`` and ``--json``.
ESTIMATE_METHOD = {
    "mask": "alpha > 0.5 of the colour texture (or its opacity map)",
    "thickness": "d_ref (0.85 + 0.15 (1 - u^2)) + 0.25 mm x veins; u = 1 - D / D_max (distance "
                 "transform to the outline, per leaf); veins = luminance above its 1 mm mean / q99",
    "height": "front 0.5 d_lam - 0.2 vein, back 0.5 d_lam + 1.2 vein (mm)",
    "normal": "central differences of the height estimate",
    "translucency": "albedo x T_rgb / R_rgb of PROSPECT-D with pigments fitted to the albedo's "
                    "chromaticity",
}


def _box_matrix(n_out: int, n_in: int) -> np.ndarray:
    """(n_out, n_in) area-average weights resampling ``n_in`` samples to ``n_out`` (rows sum to 1)."""
    edges = np.linspace(0.0, n_in, n_out + 1)
    lo, hi = edges[:-1, None], edges[1:, None]
    j = np.arange(n_in)[None, :]
    w = np.clip(np.minimum(hi, j + 1) - np.maximum(lo, j), 0.0, None)
    return w / w.sum(axis=1, keepdims=True)


def resample_square(image, size: int, alpha=None):
    """Area-average an (H, W[, C]) image to ``size`` x ``size`` (the UV square).

    With ``alpha`` (H, W), colour is averaged weighted by coverage (no dark fringe from the
    empty texels around a cutout) and the alpha itself is returned too.
    """
    a = np.asarray(image, np.float32)  # float32 throughout: a 4096^2 RGBA map is 256 MB
    flat = a.ndim == 2
    if flat:
        a = a[..., None]
    wy = _box_matrix(size, a.shape[0]).astype(np.float32)
    wx = _box_matrix(size, a.shape[1]).astype(np.float32)

    def rs(x):
        h, w = x.shape[:2]
        if h % size == 0 and w % size == 0:  # whole blocks (1024 -> 64): a block mean
            return x.reshape(size, h // size, size, w // size, -1).mean(axis=(1, 3))
        return np.einsum("ij,jkc,lk->ilc", wy, x, wx, optimize=True)

    if alpha is None:
        out = rs(a)
        return (out[..., 0] if flat else out).astype(np.float32)
    al = np.asarray(alpha, np.float32)[..., None]
    cov = rs(al)
    col = rs(a * al) / np.maximum(cov, 1e-6)
    col = np.where(cov > 1e-6, col, rs(a))
    return (col[..., 0] if flat else col).astype(np.float32), cov[..., 0].astype(np.float32)


def _blur_inside(values, mask, sigma_px):
    from scipy.ndimage import gaussian_filter

    m = mask.astype(np.float64)
    num = gaussian_filter(values * m, sigma_px, mode="constant")
    den = gaussian_filter(m, sigma_px, mode="constant")
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)


def vein_map(albedo_lin, mask, texel_mm: float):
    """(N, N) float32 in [0, 1]: where the leaf is lighter than its 1 mm neighbourhood."""
    y = np.asarray(albedo_lin, np.float64)[..., :3] @ _Y
    local = _blur_inside(y, mask, max(1.0 / texel_mm, 0.5))
    resid = np.where(mask, y - local, 0.0)
    pos = resid[mask & (resid > 0)]
    if pos.size < 16:
        return np.zeros_like(y, np.float32)
    q = float(np.quantile(pos, 0.99))
    return np.clip(resid / max(q, 1e-9), 0.0, 1.0).astype(np.float32) * mask


def estimate_thickness(mask, texel_mm: float, vein=None, *, d_ref: float = REFERENCE_THICKNESS):
    """Lamina thickness falling toward each leaf's margin, plus veins (module notes).

    Returns
    -------
    thickness, lamina : (N, N) float32
        mm, 0 outside the mask.
    """
    from scipy.ndimage import distance_transform_edt, label, maximum

    mask = np.asarray(mask, bool)
    dist = distance_transform_edt(mask)
    lab, n = label(mask)
    if n == 0:
        raise BakeError("the leaf covers no texel (alpha <= 0.5 everywhere)", stage="leaf",
                        fix="check the leaf texture's alpha channel or opacity map")
    dmax = np.asarray(maximum(dist, lab, index=np.arange(1, n + 1)), np.float64)
    peak = np.ones(n + 1)
    peak[1:] = np.maximum(dmax, 1.0)
    u = np.clip(1.0 - dist / peak[lab], 0.0, 1.0)
    lamina = np.where(mask, d_ref * (0.85 + 0.15 * (1.0 - u * u)), 0.0)
    extra = 0.0 if vein is None else 0.25 * np.asarray(vein, np.float64)
    thick = np.where(mask, lamina + extra, 0.0)
    return thick.astype(np.float32), lamina.astype(np.float32)


def _rgb_matrix():
    """(3, 381) matrix: a 400-780 nm spectrum in 1 nm steps -> linear sRGB (D65, CIE 1931 2°),
    the linear map :func:`vegbake.bake.optics.spectrum_to_linear_srgb` applies."""
    from ..quiet import import_colour

    colour = import_colour()
    shape = colour.SpectralShape(400.0, 780.0, 1.0)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape).values
    s = colour.SDS_ILLUMINANTS["D65"].copy().align(shape).values
    k = 1.0 / float(np.sum(s * cmfs[:, 1]))
    xyz = (cmfs * s[:, None]).T * k                     # (3, 381)
    m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
    return m @ xyz


def fit_pigments(albedo_mean, base: LeafBiochemistry = LeafBiochemistry()):
    """PROSPECT-D pigments whose reflectance colour has the chromaticity of ``albedo_mean``.

    Fits chlorophyll a+b, carotenoids and brown pigments (log-space least squares on the
    log chromaticity, 24 PROSPECT runs at most); the structure, water and dry matter stay.

    Returns
    -------
    biochemistry : LeafBiochemistry
    reflectance_rgb, transmittance_rgb : (3,) float
        Linear sRGB of the fitted leaf.
    residual : float
        RMS of the log-chromaticity misfit.
    """
    from scipy.optimize import least_squares

    from .optics import prospect_spectra

    target = np.clip(np.asarray(albedo_mean, np.float64), 1e-4, None)
    target = np.log(target / target.sum())
    m = _rgb_matrix()
    cache = {}

    def colours(x):
        key = tuple(np.round(x, 9))
        if key not in cache:
            b = replace(base, cab=float(np.exp(x[0])), car=float(np.exp(x[1])),
                        cbrown=float(np.clip(x[2], 0.0, 1.0)))
            wl, r, t = prospect_spectra(b)
            keep = (wl >= 400.0) & (wl <= 780.0)
            cache[key] = (b, m @ r[keep], m @ t[keep])
        return cache[key]

    def resid(x):
        _, r, _ = colours(x)
        r = np.clip(r, 1e-4, None)
        return np.log(r / r.sum()) - target

    x0 = np.array([math.log(max(base.cab, 1.0)), math.log(max(base.car, 0.5)), base.cbrown])
    lo = np.array([math.log(1.0), math.log(0.5), 0.0])
    hi = np.array([math.log(120.0), math.log(40.0), 1.0])
    sol = least_squares(resid, np.clip(x0, lo, hi), bounds=(lo, hi), max_nfev=24,
                        diff_step=1e-2, x_scale=np.array([1.0, 1.0, 0.3]))
    b, r, t = colours(sol.x)
    return b, np.asarray(r), np.asarray(t), float(np.sqrt(np.mean(sol.fun ** 2)))


def leaf_extent_mm(leaves, face_mask=None) -> float:
    """Millimetres that the UV square's side spans on the leaf cards (median over triangles of
    sqrt(world area / UV area)); NaN when the leaves have no UV area."""
    f = leaves.faces if face_mask is None else leaves.faces[face_mask]
    p = leaves.positions[f]
    uv = leaves.uvs[f]
    world = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    uva = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    ok = (uva > 1e-12) & (world > 0)
    if not ok.any():
        return float("nan")
    return float(np.median(np.sqrt(world[ok] / uva[ok]))) * 1000.0


def estimate_leaf_inputs(rgba, *, size: int, extent_mm: float, opacity=None, normal=None,
                         thickness=None, biochemistry: LeafBiochemistry = LeafBiochemistry()):
    """Everything the HL2 bake needs, from a colour(+alpha) image (module notes).

    Parameters
    ----------
    rgba : (H, W, 3 or 4) float
        sRGB-encoded colour, straight alpha.
    size : int
        Texels per side of the baked maps.
    extent_mm : float
        Millimetres the image's width spans on the leaf.
    opacity : (H, W) float, optional
        A separate cutout (wins over the colour's alpha).
    normal, thickness : arrays, optional
        Given maps (encoded normal (H, W, 3) in [0, 1]; thickness (H, W) mm) win over the
        estimates.

    Returns
    -------
    dict
        ``alpha``, ``thickness``, ``front_normal``, ``back_normal`` (unit), ``front_height``,
        ``back_height``, ``albedo`` (linear), ``translucency`` (linear), ``texel_mm``,
        ``biochemistry``, ``fit`` (pigments, residual, R and T colours), ``method``.
    """
    from .hl2 import decode_normals, height_from_normals, normals_from_height

    img = np.asarray(rgba, np.float32)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    if img.shape[-1] < 3:
        img = np.concatenate([np.repeat(img[..., :1], 3, -1), img[..., 1:]], -1)
    if opacity is not None:
        a = np.asarray(opacity, np.float32)
        a = a[..., 0] if a.ndim == 3 else a
        if a.shape != img.shape[:2]:
            a = resample_square(a, img.shape[0]) if a.shape[0] == a.shape[1] == img.shape[0] \
                else _resize(a, img.shape[:2])
    elif img.shape[-1] == 4:
        a = img[..., 3]
    else:
        raise BakeError("the leaf texture has no alpha and no opacity map is given", stage="leaf",
                        fix="pass a colour image with an alpha cutout, or an opacity map")
    colour, alpha = resample_square(img[..., :3], size, alpha=a)
    mask = alpha > 0.5
    if not mask.any():
        raise BakeError("the leaf covers no texel (alpha <= 0.5 everywhere)", stage="leaf",
                        fix="check the leaf texture's alpha channel or opacity map")
    tex = float(extent_mm) / size
    albedo = srgb_to_linear(np.clip(colour, 0, 1)).astype(np.float32)
    vein = vein_map(albedo, mask, tex)
    est_thick, lamina = estimate_thickness(mask, tex, vein)
    veins_mm = est_thick - lamina
    method = dict(ESTIMATE_METHOD)
    if thickness is not None:
        th = resample_square(np.asarray(thickness, np.float32), size)
        th = np.where(mask, np.maximum(th, 1e-3), 0.0).astype(np.float32)
        method["thickness"] = "given"
    else:
        th = est_thick
    front_h = np.where(mask, 0.5 * lamina - 0.2 * veins_mm, 0.0).astype(np.float32)
    back_h = np.where(mask, 0.5 * lamina + 1.2 * veins_mm, 0.0).astype(np.float32)
    if normal is not None:
        fn = decode_normals(resample_square(np.asarray(normal, np.float32)[..., :3], size))
        bn = fn * np.array([-1.0, -1.0, 1.0], np.float32)
        front_h = height_from_normals(fn, tex)
        back_h = height_from_normals(bn, tex)
        method["normal"] = method["height"] = "given normal map (back mirrored; heights "\
                                              "integrated, Frankot-Chellappa)"
    else:
        fn = normals_from_height(front_h, tex)
        bn = normals_from_height(back_h, tex)
    mean = albedo[mask].mean(axis=0)
    bio, r_rgb, t_rgb, res = fit_pigments(mean, biochemistry)
    ratio = np.clip(t_rgb, 0.0, None) / np.maximum(r_rgb, 1e-4)
    trans = np.clip(albedo * ratio.astype(np.float32), 0.0, 1.0)
    return {"alpha": alpha, "thickness": th, "front_normal": fn, "back_normal": bn,
            "front_height": front_h, "back_height": back_h, "albedo": albedo,
            "translucency": trans, "texel_mm": tex, "biochemistry": bio,
            "fit": {"cab": bio.cab, "car": bio.car, "cbrown": bio.cbrown, "residual": res,
                    "albedo_mean": [float(x) for x in mean],
                    "reflectance_rgb": [float(x) for x in r_rgb],
                    "transmittance_rgb": [float(x) for x in t_rgb]},
            "method": method}


def _resize(a, shape):
    wy, wx = _box_matrix(shape[0], a.shape[0]), _box_matrix(shape[1], a.shape[1])
    return (wy @ np.asarray(a, np.float64) @ wx.T).astype(np.float32)


def conserve_energy(translucency, albedo, thickness, inside, optics, reference_thickness):
    """The translucency colour held to ``rho + tau <= 1`` per texel and channel.

    ``t(x) = albedo(x) T_rgb / R_rgb`` keeps the texture's albedo as the reflectance, so a
    texture brighter than the fitted PROSPECT-D leaf (Aspen Small's yellow: red reflectance
    0.571 where the fit's is lower) transmitted as well as reflected nearly all of the red
    (rho + tau 1.02 in the viewer's maps): a leaf that absorbs none of it, whose light scattered
    between leaves then builds up without bound.  The transmittance the maps carry at normal
    incidence is ``t(x) T_tot(d(x)) / T_tot(d_ref)`` (the tint times the gain times the
    slab's transmittance at the texel's thickness, leafset._assemble), so ``t`` is capped at
    ``(1 - albedo(x)) T_tot(d_ref) / T_tot(d(x))``.

    Parameters
    ----------
    translucency, albedo : (s, s, 3) float32
        Linear translucency colour and reflectance (the one albedo both sides share).
    thickness : (s, s) float32
        mm.
    inside : (s, s) bool
    optics : LeafOptics
    reference_thickness : float
        mm (``T_tot(d_ref)``, the gain's reference).

    Returns
    -------
    ((s, s, 3) float32, float): the capped colour and the share of leaf texel channels capped.
    """
    from .multipole import total_transmittance

    n = len(optics.wavelengths)
    d = np.where(inside, thickness, reference_thickness).astype(np.float64)
    t_ref = np.array([total_transmittance(optics.sigma_a[i], optics.sigma_s[i],
                                          reference_thickness, optics.eta[i]) for i in range(n)])
    t_d = np.stack([total_transmittance(optics.sigma_a[i], optics.sigma_s[i], d, optics.eta[i])
                    for i in range(n)], axis=-1)                       # (s, s, n): n is 1 or 3
    cap = np.clip(1.0 - np.asarray(albedo, np.float64), 0.0, 1.0) * t_ref / np.maximum(t_d, 1e-9)
    out = np.minimum(np.asarray(translucency, np.float64), cap)
    capped = (out < translucency) & inside[..., None]
    share = float(capped.sum() / max(3 * int(inside.sum()), 1))
    return np.where(capped, out, translucency).astype(np.float32), share


def estimate_leaf_bake(rgba, *, size: int = 512, extent_mm: float = 96.0, opacity=None,
                       normal=None, thickness=None, options=None, report=None, name: str = ""):
    """A :class:`~vegbake.bake.leafset.LeafBake` from a user's leaf texture (module notes).

    ``options`` (:class:`~vegbake.bake.leafset.LeafOptions`) gives the wavelength, RGB mode
    and HL2 grid; its biochemistry is the fit's starting point and is replaced by the fit.
    """
    from .leafset import LeafOptions, _assemble, _optics_for

    options = options if options is not None else LeafOptions()
    est = estimate_leaf_inputs(rgba, size=size, extent_mm=extent_mm, opacity=opacity,
                               normal=normal, thickness=thickness,
                               biochemistry=options.biochemistry)
    opts = replace(options, biochemistry=est["biochemistry"], extent_mm=float(extent_mm))
    optics = _optics_for(opts)
    lmin = 1.0 / (min(optics.sigma_a) + min(optics.sigma_s))
    th = est["thickness"]
    inside = est["alpha"] > 0
    th = np.where(inside, np.maximum(th, 1.2 * lmin), 0.0).astype(np.float32)
    trans, capped = conserve_energy(est["translucency"], est["albedo"], th, inside, optics,
                                    opts.reference_thickness)
    est["method"]["energy"] = ("translucency capped so that reflectance + transmittance <= 1 "
                               f"per texel and channel ({100 * capped:.1f} % of the leaf's "
                               "texel channels)")
    return _assemble(alpha=est["alpha"], thickness=th, front_normal=est["front_normal"],
                     back_normal=est["back_normal"], front_height=est["front_height"],
                     back_height=est["back_height"], front_albedo=est["albedo"],
                     back_albedo=est["albedo"], translucency_lin=trans,
                     texel_mm=est["texel_mm"], optics=optics, options=opts,
                     extra_params={"procedural": False, "estimated_from": name,
                                   "estimate": est["method"], "pigment_fit": est["fit"],
                                   "extent_mm": float(extent_mm)},
                     report=report)
