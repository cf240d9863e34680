"""The impostor's views reduced to atlas tiles (docs/lod.md, "Impostor").

Each view is rendered ``supersample`` x the tile's resolution (lod/impostor_views.py); per
texel of its tile:

* colour: the radiance whose tone-mapped value is the mean tone-mapped value of the texel's
  covered subsamples (:func:`_display_mean`), under the exposure LOD 0's frame from that
  direction has; with wind phases, the coverage-weighted mean of that colour over the phases
  (the tree as it is lit while it moves: leaves turned away from their rest pose);
* coverage: the share of subsamples that show bark or leaves (the id buffer), its mean over the
  phases;
* normal and depth: of the crown's surface at rest (the depth buffer smoothed over 2 texels).

Empty texels take the values of the covered ones around them, so filtered lookups show no
dark fringe.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import octahedral

__all__ = ["reduce_views", "level_gains", "GAIN_FIRST_LOD"]

#: The first mip level of the coverage gains (a tile texel over 4 pixels: LOD 0 rendered at
#: 4x the tile's resolution, the bake's own).
GAIN_FIRST_LOD = -2
#: ... and the last (the quad 4 pixels wide for 32-texel tiles); the shader holds it beyond.
GAIN_LAST_LOD = 3
#: Views the gains are measured from (evenly spread over the grid): the gains are means over
#: views, and each render at a small resolution costs LOD 0's geometry once per view.
GAIN_VIEWS = 16
#: Calibrate the colour per level too (off: one gain for all views moved the colour the
#: wrong way, demo at 16 px surface dE00 6.5 -> 11.0, docs/lod.md).
COLOUR_GAIN = False
#: The per-view colour gains as ratios of radiance (the tone curve inverted under each
#: view's exposure), what the shader multiplies; display-value ratios under-correct where
#: the curve bends (ez-tree oak at 4-8 px, azimuth 110: the impostor's surface 0.86-0.88 of
#: LOD 0's, docs/lod.md "The impostor below 8 px").
RADIANCE_GAIN = True


def _masked_blur(values: np.ndarray, mask: np.ndarray, sigma: float):
    """Normalised convolution over each view: the mask-weighted Gaussian mean of ``values``
    (n, h, w, c) and the blurred mask (n, h, w)."""
    from scipy.ndimage import gaussian_filter

    sig = (0.0, sigma, sigma)
    m = gaussian_filter(mask.astype(np.float64), sig, mode="constant")
    v = np.stack([gaussian_filter(values[..., c] * mask, sig, mode="constant")
                  for c in range(values.shape[-1])], axis=-1)
    return v / np.maximum(m, 1e-12)[..., None], m


def _box(a: np.ndarray, s: int) -> np.ndarray:
    """Mean over ``s x s`` blocks of each view: (n, H, W, ...) -> (n, H / s, W / s, ...)."""
    n, h, w = a.shape[0], a.shape[1] // s, a.shape[2] // s
    return a[:, : h * s, : w * s].reshape(n, h, s, w, s, *a.shape[3:]).mean(axis=(2, 4))


_LUMA = np.array([0.2126, 0.7152, 0.0722])


def _display(hdr: np.ndarray, log_average, max_luminance):
    """The tone-mapped value (linear, [0, 1]) of each subsample of ``hdr`` (n, H, W, 3) under
    each view's exposure, and the exposure's (k, white^2), each (n, 1, 1)."""
    from ..viewer.exposure import exposure_scale

    k = np.asarray(exposure_scale(np.asarray(log_average, np.float64)), np.float64)
    k = k.reshape(-1, 1, 1)
    white2 = np.maximum(np.asarray(max_luminance, np.float64).reshape(-1, 1, 1) * k, 1e-3) ** 2
    y = np.maximum(hdr @ _LUMA, 1e-12)
    l = y * k
    ld = l * (1.0 + l / white2) / (1.0 + l)
    return np.clip(hdr * (ld / y)[..., None], 0.0, 1.0), k, white2


def _surface(stack, exposure) -> np.ndarray:
    """(3,) mean tone-mapped colour of the covered pixels of every view of ``stack``."""
    cov = _coverage(stack) > 0
    disp = _display(stack.hdr.astype(np.float64), *exposure)[0]
    return disp[cov].mean(axis=0) if cov.any() else np.ones(3)


def _view_surfaces(stack, exposure, radiance: bool = False) -> np.ndarray:
    """(n, 3) mean tone-mapped colour of the covered pixels of each view of ``stack`` (1
    where a view shows nothing); ``radiance``: the radiance whose tone-mapped value that
    mean is (:func:`_undisplay`, each view's exposure)."""
    cov = _coverage(stack)
    disp, k, white2 = _display(stack.hdr.astype(np.float64), *exposure)
    w = cov.sum(axis=(1, 2))
    m = (disp * cov[..., None]).sum(axis=(1, 2)) / np.maximum(w, 1)[:, None]
    if radiance:
        m = _undisplay(m, k[:, 0, 0], white2[:, 0, 0])
    return np.where((w > 0)[:, None], m, 1.0)


def _display_mean(hdr: np.ndarray, cov: np.ndarray, s: int, log_average: np.ndarray,
                  max_luminance: np.ndarray) -> np.ndarray:
    """Per texel, the radiance whose tone-mapped value is the mean tone-mapped value of its
    covered subsamples (the frame's exposure: Reinhard with white point, post.wgsl): a
    texel's plain mean radiance would be drawn brighter than its subsamples look, since the
    curve is concave (demo at a view's own direction: dE00 3.3 of the surface colour).

    Parameters
    ----------
    hdr : (n, H, W, 3) linear radiance; cov : (n, H, W) 0/1; s : int, subsamples per texel
    side; log_average, max_luminance : (n,) each view's exposure statistics.

    Returns
    -------
    (n, H / s, W / s, 3) float64
    """
    disp, k, white2 = _display(hdr, log_average, max_luminance)
    w = np.maximum(_box(cov, s), 1e-12)
    m = _box(disp * cov[..., None], s) / w[..., None]
    return _undisplay(m, k, white2)


def _undisplay(m: np.ndarray, k: np.ndarray, white2: np.ndarray) -> np.ndarray:
    """The radiance (..., 3) whose tone-mapped value (Reinhard with white point, exposure
    ``k``, white point squared ``white2``, each broadcastable to ``m[..., 0]``) is ``m``:
    the luminance inverted, the chromaticity kept."""
    ym = np.clip(m @ _LUMA, 0.0, 1.0 - 1e-6)
    # ld(l) = ym: l^2 / W^2 + l (1 - ym) - ym = 0
    b = 1.0 - ym
    lm = 2.0 * ym / (b + np.sqrt(b * b + 4.0 * ym / white2))
    return m * (lm / k / np.maximum(ym, 1e-12))[..., None]


def _coverage(stack) -> np.ndarray:
    """(n, B, B) float64: 1 where a subsample shows bark or leaves."""
    from ..viewer.render import IDS

    ids = stack.ids
    return ((ids == IDS["bark"]) | (ids == IDS["leaves"])).astype(np.float64)


def _fill(vals: np.ndarray, empty: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``vals`` (n, t, t, c) with its ``empty`` texels (n, t, t) set to the mean of the covered
    ones around them (Gaussian, 2 texels), then to the view's mean, then to ``fallback``
    (n, c) in a view with nothing covered."""
    fill, mk = _masked_blur(vals, ~empty, 2.0)
    count = (~empty).sum(axis=(1, 2))
    mean = (vals * (~empty)[..., None]).sum(axis=(1, 2)) / np.maximum(count, 1)[:, None]
    mean[count == 0] = fallback[count == 0]
    fill = np.where((mk < 1e-6)[..., None], mean[:, None, None, :], fill)
    return np.where(empty[..., None], fill, vals)


def reduce_views(rest, dirs: np.ndarray, big: int, supersample: int, radius: float,
                 distance: float, ground_radius: float, phases=(), phase_views=None):
    """The views reduced to tiles: (linear radiance (n, t, t, 3), coverage (n, t, t), world
    normal (n, t, t, 3), depth in radii (n, t, t)).

    Parameters
    ----------
    rest : vegbake.lod.impostor_views.ViewStack
        The views' frames at rest.  Each view's exposure is that of its own rest frame (the
        tree before the sky behind it, as LOD 0's frame from that direction sets it: the
        viewer's rest-pose exposure).
    dirs : (n, 3) float64
        Direction of each view (from the tree to its camera).
    phases : sequence of ViewStack
        The same views (or the views ``phase_views``) under the wind at several times:
        colour and coverage are their means (none: the rest frames').
    phase_views : (k,) int, optional
        The views the phases show.  Then each view's rest colour and coverage are scaled by
        the ratio of the phases' mean to the rest frames' (colour per channel, coverage-
        weighted; coverage as a sum) of those views, interpolated over the view directions
        (inverse squared distance, the 4 nearest): the wind's effect on the tile's mean,
        not on each texel, for a fraction of the renders.
    """
    s = supersample
    cov = _coverage(rest)
    ndc = rest.ndc_depth.astype(np.float64)
    near = max(distance * 0.01, 0.01)
    far = max(distance * 10 + 2000, ground_radius * 1.5)
    m22, m23 = far / (near - far), near * far / (near - far)
    dist = m23 / (ndc + m22)                             # -z_eye
    t = np.where(cov > 0, (distance - dist) / radius, 0.0)   # towards the camera, radii
    # the crown's surface: depth smoothed over 2 texels inside the covered subsamples
    ts = _masked_blur(t[..., None], cov, 2.0 * s)[0][..., 0]
    px = 2.0 / big                                       # radii per subsample
    gy, gx = np.gradient(ts, px, axis=(1, 2))
    right, up = octahedral.view_basis(dirs)
    n_world = (-gx[..., None] * right[:, None, None] + gy[..., None] * up[:, None, None]
               + dirs[:, None, None])                    # rows run down the image
    n_world /= np.linalg.norm(n_world, axis=-1, keepdims=True)
    a_rest = _box(cov, s)
    nrm = _box(n_world * cov[..., None], s)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-12)
    dep = _box(t * cov, s) / np.maximum(a_rest, 1e-12)
    exposure = (rest.log_average, rest.max_luminance)
    if phases and phase_views is not None:
        sub = np.asarray(phase_views, np.int64)
        a = a_rest
        col = _display_mean(rest.hdr.astype(np.float64), cov, s, *exposure)
        sub_exp = (rest.log_average[sub], rest.max_luminance[sub])
        cw = np.zeros((len(sub), 3))
        aw = np.zeros(len(sub))
        for st in phases:
            ck = _coverage(st)
            ak = _box(ck, s)
            cw += (_display_mean(st.hdr.astype(np.float64), ck, s, *sub_exp)
                   * ak[..., None]).sum(axis=(1, 2))
            aw += ak.sum(axis=(1, 2))
        ar = a_rest[sub].sum(axis=(1, 2))
        cr = (col[sub] * a_rest[sub][..., None]).sum(axis=(1, 2)) / np.maximum(ar, 1e-12)[:, None]
        f_col = cw / np.maximum(aw, 1e-12)[:, None] / np.maximum(cr, 1e-12)
        f_cov = aw / len(phases) / np.maximum(ar, 1e-12)
        f_col[ar <= 0] = 1.0
        f_cov[ar <= 0] = 1.0
        d2 = ((dirs[:, None, :] - dirs[sub][None, :, :]) ** 2).sum(axis=-1)   # (n, k)
        near = np.argsort(d2, axis=1, kind="stable")[:, :4]
        w = 1.0 / np.maximum(np.take_along_axis(d2, near, axis=1), 1e-9)
        w /= w.sum(axis=1, keepdims=True)
        col = col * (w[..., None] * f_col[near]).sum(axis=1)[:, None, None, :]
        a = np.clip(a_rest * (w * f_cov[near]).sum(axis=1)[:, None, None], 0.0, 1.0)
    elif phases:
        col = np.zeros(a_rest.shape + (3,))
        a = np.zeros(a_rest.shape)
        for st in phases:
            ck = _coverage(st)
            ak = _box(ck, s)
            col += _display_mean(st.hdr.astype(np.float64), ck, s, *exposure) * ak[..., None]
            a += ak
        col /= np.maximum(a, 1e-12)[..., None]
        a /= len(phases)
    else:
        a = a_rest
        col = _display_mean(rest.hdr.astype(np.float64), cov, s, *exposure)
    col = _fill(col, a <= 0, np.zeros((len(dirs), 3)))
    geo = _fill(np.concatenate([nrm, dep[..., None]], axis=-1), a_rest <= 0,
                np.concatenate([dirs, np.zeros((len(dirs), 1))], axis=1))
    nrm, dep = geo[..., :3], geo[..., 3]
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-12)
    return col, a, nrm, dep


def _solve_gain(a: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Per view (axis 0 of ``a`` (k, h, w)), the coverage gain ``g`` with
    ``sum min(g a, 1) = target sum a`` (``g = target`` where ``target <= 1``)."""
    total = a.sum(axis=(1, 2))
    g = np.asarray(target, np.float64).copy()
    up = (g > 1.0) & (total > 0)
    if up.any():
        lo_g, hi_g = np.ones(up.sum()), np.full(up.sum(), 64.0)
        au, want = a[up], (g * total)[up]
        for _ in range(40):
            mid = 0.5 * (lo_g + hi_g)
            low = np.minimum(au * mid[:, None, None], 1.0).sum(axis=(1, 2)) < want
            lo_g, hi_g = np.where(low, mid, lo_g), np.where(low, hi_g, mid)
        g[up] = hi_g
    return g


def _spread(dirs: np.ndarray, sub: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (k, ...) measured at the views ``sub`` interpolated to every view of
    ``dirs`` (n, 3): inverse squared distance over the 4 nearest (a measured view keeps its
    own value)."""
    d2 = ((dirs[:, None, :] - dirs[sub][None, :, :]) ** 2).sum(axis=-1)      # (n, k)
    near = np.argsort(d2, axis=1, kind="stable")[:, :4]
    w = 1.0 / np.maximum(np.take_along_axis(d2, near, axis=1), 1e-9)
    w /= w.sum(axis=1, keepdims=True)
    w = w.reshape(w.shape + (1,) * (values.ndim - 1))
    return (w * values[near]).sum(axis=1)


def level_gains(renderer, rest, alpha: np.ndarray, tile: int,
                first: int = GAIN_FIRST_LOD, views=None, dirs=None):
    """Per mip level of the atlas, factors on the drawn colour and coverage that give LOD 0's
    look at that resolution (docs/lod.md "Impostor", calibration per level).

    LOD 0 looks different as it is drawn smaller: its coverage grows (alpha-tested leaves at
    coarse mips, twigs a pixel wide: demo +53 % at 16 px against 32 px) and its surface colour
    moves, by the view (ez-tree oak from 16 to 8 px, blue x 2.1-2.7 backlit, x 1.03-1.18
    from the side: docs/lod.md), while the atlas's box-filtered mips keep both.  Level ``l``
    (``first`` .. log2(tile)) is drawn when one texel of the tile covers 2^l pixels, i.e. the
    quad is ``R = tile 2^-l`` pixels wide: LOD 0 is rendered from the views ``views`` at
    ``R`` pixels (``renderer``, a :class:`~vegbake.lod.impostor_views.ViewRenderer`), at
    rest, under each view's exposure of the bake.  The colour gain is the ratio of its
    mean tone-mapped surface colour to the bake's (per channel); the coverage gain ``g``
    solves ``sum min(g a_l, 1) = c(R) / c_bake sum a_l`` over what the pixels sample,
    ``a_l``: the tiles box filtered 2^l x 2^l and sampled half a texel off their centres,
    or below level 0 magnified bilinearly.

    Parameters
    ----------
    renderer : ViewRenderer
        Its views; resized here and back.
    rest : ViewStack
        The bake's rest frames (``renderer.big`` pixels).
    alpha : (n, tile, tile) float64
        The tiles' coverage.
    views : (k,) int, optional
        The views measured (default :data:`GAIN_VIEWS` spread over the grid).
    dirs : (n, 3) float64, optional
        Every view's direction: then also the gains per view (each measured view's own,
        interpolated over the others, :func:`_spread`).

    Returns
    -------
    gains : (min(log2(tile), GAIN_LAST_LOD) - first + 1, 4) float64
        Per level, for all views: colour gain (r, g, b; 1 unless :data:`COLOUR_GAIN`, one
        colour gain for all views moved it the wrong way) and coverage gain (pooled).
    per_view : (n, levels, 4) float64
        Only with ``dirs``: per view and level, colour and coverage gain of that view.
    """
    big0 = renderer.big
    n = len(alpha)
    sub = (np.unique(np.round(np.linspace(0, n - 1, min(n, GAIN_VIEWS))).astype(np.int64))
           if views is None else np.asarray(views, np.int64))
    exposure = (rest.log_average[sub], rest.max_luminance[sub])
    ref_stack = dataclasses.replace(rest, hdr=rest.hdr[sub], ids=rest.ids[sub],
                                    ndc_depth=rest.ndc_depth[sub])
    ref_cov = _coverage(ref_stack)
    reference = float(ref_cov.mean())
    ref_view = ref_cov.mean(axis=(1, 2))                            # (k,)
    surface = _surface(ref_stack, exposure)
    surf_view = _view_surfaces(ref_stack, exposure, RADIANCE_GAIN)  # (k, 3)
    alpha = alpha[sub]
    last = min(int(math.floor(math.log2(max(tile, 1)))), GAIN_LAST_LOD)
    gains, per_view = [], []
    for lvl in range(first, last + 1):
        side = int(round(tile * 2.0 ** -lvl))
        if side >= big0 or reference <= 0:
            gains.append([1.0, 1.0, 1.0, 1.0])
            per_view.append(np.ones((len(sub), 4)))
            continue
        renderer.resize(max(side, 1))
        st = renderer.render(views=sub)
        colour = np.ones(3)
        if COLOUR_GAIN:
            colour = _surface(st, exposure) / np.maximum(surface, 1e-6)
        cov_l = _coverage(st)
        target = float(cov_l.mean()) / reference
        if lvl < 0:
            # magnified: each pixel samples the tile bilinearly (smoother than its texels,
            # so less of it clips at 1)
            from scipy.ndimage import zoom

            a = np.clip(zoom(alpha, (1, 2.0 ** -lvl, 2.0 ** -lvl), order=1, mode="nearest",
                             grid_mode=True), 0.0, 1.0)
        else:
            # about one texel of the level per pixel, sampled bilinearly between texel
            # centres: on average half a texel off (a 2 x 2 mean of neighbours)
            a = _box(alpha, 2 ** lvl)
            if min(a.shape[1:]) > 1:
                a = 0.25 * (a[:, 1:, 1:] + a[:, :-1, 1:] + a[:, 1:, :-1] + a[:, :-1, :-1])
        g = float(_solve_gain(a.reshape(1, -1, 1), np.array([target]))[0])
        gains.append([*np.clip(colour, 0.25, 4.0), g])
        if dirs is not None:
            has = ref_view > 0
            t_view = np.where(has, cov_l.mean(axis=(1, 2)) / np.maximum(ref_view, 1e-12), 1.0)
            c_view = np.where(has[:, None], _view_surfaces(st, exposure, RADIANCE_GAIN)
                              / np.maximum(surf_view, 1e-6), 1.0)
            per_view.append(np.concatenate([np.clip(c_view, 0.25, 4.0),
                                            _solve_gain(a, t_view)[:, None]], axis=1))
    renderer.resize(big0)
    gains = np.asarray(gains, np.float64)
    if dirs is None:
        return gains
    pv = np.stack(per_view, axis=1)                                 # (k, levels, 4)
    return gains, _spread(np.asarray(dirs, np.float64), sub, pv)
