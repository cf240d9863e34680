"""Measured image error of each level: LOD k and LOD 0 rendered by the bundled viewer.

Both are rendered offscreen at the same time, camera and exposure, with the camera at the
level's switch distance (the tree ``switch_height`` pixels tall), supersampled and box
filtered down (what an engine's antialiasing shows; ``RenderOptions.resolve`` tells the
impostor the block, so that its alpha to coverage spreads its coverage over each output
pixel's samples as over MSAA's), and compared over the tree's pixels: pixels where either
image differs from the empty sky behind the tree.

Metrics (docs/lod.md):

* ``rmse``: root mean square of the sRGB 8-bit channel difference over the tree's pixels,
  in units of 1 (1/255 is one 8-bit step);
* ``delta_e``: mean and 95th percentile of CIEDE2000 (colour-science) between the two images
  over the same pixels; 1 is about a just-noticeable difference.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["level_camera", "measure_levels", "compare_images", "share_exposure", "Frame",
           "render_frame", "compare_frames", "flip_map", "measure_criteria", "LIMITS", "WIND_DT",
           "FLIP_PPD", "AZIMUTHS"]


def level_camera(scene, pixels: float, *, fov: float = 40.0, azimuth: float = 20.0,
                 elevation: float = 8.0, margin: float = 1.25, viewport: float | None = None):
    """A camera that shows the tree ``pixels`` tall, and the (square) image side in pixels.

    ``viewport`` None: the image is the whole view of a camera of field of view ``fov`` (the
    tree fills it, seen from close by); a height in pixels: the image is the crop around the
    tree of a ``viewport``-pixel-tall view of field of view ``fov``, the camera as far away as
    the tree is when it is ``pixels`` tall on that screen (what a player sees; an impostor's
    parallax depends on it)."""
    from ..viewer.render import Camera

    lo, hi = scene.bounds
    height = float(hi[1] - lo[1])
    side = int(math.ceil(pixels * margin)) + 4
    if viewport is not None:
        fov = math.degrees(2.0 * math.atan(math.tan(math.radians(fov) / 2) * side / viewport))
    distance = height * side / (2.0 * math.tan(math.radians(fov) / 2) * pixels)
    return Camera(target=(lo + hi) / 2, azimuth=azimuth, elevation=elevation,
                  distance=distance, fov=fov), side


def _decode_lut() -> np.ndarray:
    """(256,) float64: the linear value of each 8-bit sRGB code (the sRGB decode evaluated
    once per code: the same bits as evaluating it per pixel)."""
    x = np.arange(256, dtype=np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


_DECODE = _decode_lut()


def _linear8(img: np.ndarray) -> np.ndarray:
    """(h, w, 3) float64 linear colour of an (h, w, >= 3) uint8 sRGB image."""
    return _DECODE[img[..., :3]]


def _downsample(img: np.ndarray, s: int) -> np.ndarray:
    """Box filter of the linear colour, back to 8-bit sRGB values in [0, 1]."""
    lin = _linear8(img)
    h, w = lin.shape[0] // s, lin.shape[1] // s
    return _encode8(lin[: h * s, : w * s].reshape(h, s, w, s, 3).mean(axis=(1, 3)))


def _encode8(lin: np.ndarray) -> np.ndarray:
    """Linear colour to 8-bit sRGB values in [0, 1]."""
    srgb = np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)
    return np.round(np.clip(srgb, 0, 1) * 255) / 255


def compare_images(ref: np.ndarray, img: np.ndarray, background: np.ndarray) -> dict:
    """RMSE and CIEDE2000 of ``img`` against ``ref`` over the tree's pixels.

    Parameters
    ----------
    ref, img, background : (h, w, 3) float
        sRGB values in [0, 1]; ``background`` is the frame without the tree.

    Returns
    -------
    dict
        ``rmse``, ``max_abs``, ``delta_e_mean``, ``delta_e_p95``, ``tree_pixels``.
    """
    from ..quiet import import_colour

    colour = import_colour()

    eps = 0.5 / 255
    mask = (np.abs(ref - background).max(axis=2) > eps) | (np.abs(img - background).max(axis=2) > eps)
    n = int(mask.sum())
    if n == 0:
        return {"rmse": 0.0, "max_abs": 0.0, "delta_e_mean": 0.0, "delta_e_p95": 0.0,
                "tree_pixels": 0}
    d = (img - ref)[mask]
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(x[mask])) for x in (ref, img)]
    de = colour.delta_E(lab[0], lab[1], method="CIE 2000")
    return {"rmse": float(np.sqrt(np.mean(d ** 2))), "max_abs": float(np.abs(d).max()),
            "delta_e_mean": float(np.mean(de)), "delta_e_p95": float(np.percentile(de, 95)),
            "tree_pixels": n}


def share_exposure(src, dst) -> None:
    """Give renderer ``dst`` the exposure ``src`` measured (same device), so that two frames
    differ only where their scenes do."""
    device = src.device
    enc = device.create_command_encoder()
    enc.copy_buffer_to_buffer(src.stats_buf, 0, dst.stats_buf, 0, 16)
    device.queue.submit([enc.finish()])
    dst._stats_valid = True


def _away(scene):
    """The scene with its geometry far below the camera's view (the empty sky behind it)."""
    from ..viewer.gltf import Scene

    prims = [dataclasses.replace(p, positions=p.positions + np.float32([0, -1e5, 0]))
             for p in scene.primitives]
    return Scene(primitives=prims, wind=scene.wind, path=scene.path)


def measure_levels(scene, *, time: float = 2.0, supersample: int = 4, levels=None,
                   shadow_size: int = 2048, images: bool = False, **render) -> list[dict]:
    """Render every level (or ``levels``) and LOD 0 at that level's switch height.

    Parameters
    ----------
    scene : vegbake.viewer.gltf.Scene
        Read from a file with an ``MSFT_lod`` chain.
    time : float
        Animation time of both frames, seconds.
    supersample : int
        Rendered at this many times the final size, then box filtered.
    images : bool
        Also return the final (level, LOD 0) images, uint8.
    **render
        More :class:`vegbake.viewer.render.RenderOptions` (``shadows=False``...).

    Returns
    -------
    list of dict
        Per level: ``level``, ``pixels`` (switch height), ``size``, the metrics of
        :func:`compare_images`, ``seconds`` (render time of the level's frame).
    """
    import time as _time

    from ..viewer.gpu import get_device
    from ..viewer.render import Renderer, RenderOptions

    device = get_device()
    out = []
    chosen = range(1, len(scene.lods)) if levels is None else levels
    for k in chosen:
        pixels = float(scene.lod_heights[k])
        cam, side = level_camera(scene, pixels)
        big = side * supersample
        opts = RenderOptions(width=big, height=big, time=time, shadow_size=shadow_size,
                             ground=False, **{"resolve": supersample, **render})
        frames = {}
        r0 = None
        for name, sc in (("lod0", scene.level(0)), ("level", scene.level(k)), ("sky", _away(scene))):
            r = Renderer(sc, opts, device=device)
            if r0 is None:
                r0 = r
                r.render(camera=cam, time=time)        # fixes LOD 0's rest-pose exposure
            else:                                      # same exposure as LOD 0
                share_exposure(r0, r)
            t0 = _time.perf_counter()
            frames[name] = _downsample(r.render(camera=cam, time=time), supersample)
            if name == "level":
                seconds = _time.perf_counter() - t0
        m = compare_images(frames["lod0"], frames["level"], frames["sky"])
        m.update(level=int(k), pixels=pixels, size=side, seconds=seconds, supersample=supersample)
        if images:
            m["images"] = (np.round(frames["level"] * 255).astype(np.uint8),
                           np.round(frames["lod0"] * 255).astype(np.uint8))
        out.append(m)
    return out


# ------------------------------------------------------------------ criteria C1-C4 (#21)
#: Limits of the criteria (docs/lod.md, "The criterion").
LIMITS = {"c1": 0.05, "c2": 2.0, "c3": 0.15, "c4": 1.5}
#: Frame step of the wind's own change (C4's reference), seconds.
WIND_DT = 1.0 / 30.0
#: ꟻLIP's pixels per degree: its default, a 0.7 m view of a 24-inch 3840-pixel monitor.
FLIP_PPD = 67.0
#: Camera azimuths (degrees) every level is measured from.
AZIMUTHS = (20.0, 110.0)


@dataclasses.dataclass
class Frame:
    """One supersampled frame, box filtered: what the criteria compare.

    Attributes
    ----------
    srgb : (h, w, 3) float64
        8-bit sRGB values in [0, 1] (linear light box filtered).
    alpha : (h, w) float64
        The tree's coverage of each pixel (share of subsamples whose nearest surface is bark
        or leaves, from the renderer's id buffer: exact, no threshold against the sky).
    surface : (3,) float64
        Mean linear colour of the covered subsamples (the tree's surface, unmixed with sky).
    """

    srgb: np.ndarray
    alpha: np.ndarray
    surface: np.ndarray


def render_frame(renderer, camera, time: float, supersample: int) -> Frame:
    """Render and reduce one frame (see :class:`Frame`)."""
    from ..viewer.render import IDS

    img = renderer.render(camera=camera, time=time)
    ids = renderer.ids()
    s = supersample
    cov = (ids == IDS["bark"]) | (ids == IDS["leaves"])
    h, w = cov.shape[0] // s, cov.shape[1] // s
    alpha = cov[: h * s, : w * s].reshape(h, s, w, s).mean(axis=(1, 3))
    lin = _linear8(img)
    surface = lin[cov].mean(axis=0) if cov.any() else np.zeros(3)
    h, w = lin.shape[0] // s, lin.shape[1] // s
    box = lin[: h * s, : w * s].reshape(h, s, w, s, 3).mean(axis=(1, 3))
    return Frame(srgb=_encode8(box), alpha=alpha, surface=surface)


def _lab(linear_rgb):
    from ..quiet import import_colour

    colour = import_colour()
    return colour.XYZ_to_Lab(colour.RGB_to_XYZ(np.asarray(linear_rgb, np.float64), "sRGB",
                                               apply_cctf_decoding=False))


def _delta_e(a_lin, b_lin) -> float:
    from ..quiet import import_colour

    colour = import_colour()

    return float(colour.delta_E(_lab(a_lin), _lab(b_lin), method="CIE 2000"))


def flip_map(ref_srgb: np.ndarray, img_srgb: np.ndarray, ppd: float = FLIP_PPD) -> np.ndarray:
    """Per-pixel ꟻLIP (PyPI ``flip-evaluator``, LDR) of ``img`` against ``ref``, (h, w)."""
    import flip_evaluator

    err, _, _ = flip_evaluator.evaluate(np.ascontiguousarray(ref_srgb, np.float32),
                                        np.ascontiguousarray(img_srgb, np.float32), "LDR",
                                        applyMagma=False, computeMeanError=False,
                                        parameters={"ppd": float(ppd)})
    return np.asarray(err, np.float64).reshape(ref_srgb.shape[:2])


def compare_frames(ref: Frame, img: Frame, pixels: float, *, ppd: float = FLIP_PPD) -> dict:
    """C1-C3 and the mean ꟻLIP of ``img`` against ``ref`` (the tree ``pixels`` tall).

    Returns
    -------
    dict
        ``c1``: \\|Σα/Σα_ref − 1\\|; ``c2_pixels``: CIEDE2000 of the mean linear colour over the
        tree's pixels (either frame's α > 0); ``c2_surface``: of the mean surface colour;
        ``c2``: the larger; ``c3``: max \\|G_σ ∗ (α − α_ref)\\| with σ = pixels / 32;
        ``flip``: mean ꟻLIP over the tree's pixels; ``tree_pixels``.
    """
    from scipy.ndimage import gaussian_filter

    mask = (ref.alpha > 0) | (img.alpha > 0)
    n = int(mask.sum())
    if n == 0:
        return {"c1": 0.0, "c2_pixels": 0.0, "c2_surface": 0.0, "c2": 0.0, "c3": 0.0,
                "flip": 0.0, "tree_pixels": 0}
    c1 = abs(float(img.alpha.sum()) / max(float(ref.alpha.sum()), 1e-12) - 1.0)

    def lin(x):
        return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)

    c2p = _delta_e(lin(ref.srgb)[mask].mean(axis=0), lin(img.srgb)[mask].mean(axis=0))
    c2s = _delta_e(ref.surface, img.surface)
    sigma = float(pixels) / 32.0
    c3 = float(np.abs(gaussian_filter(img.alpha - ref.alpha, sigma, mode="constant")).max())
    flip = float(flip_map(ref.srgb, img.srgb, ppd)[mask].mean())
    return {"c1": c1, "c2_pixels": c2p, "c2_surface": c2s, "c2": max(c2p, c2s), "c3": c3,
            "flip": flip, "tree_pixels": n}


def measure_criteria(scene, levels=None, *, heights=None, azimuths=AZIMUTHS, time: float = 2.0,
                     supersample: int = 4, shadow_size: int = 2048, images: bool = False,
                     ppd: float = FLIP_PPD, viewport: float | None = None,
                     **render) -> list[dict]:
    """C1-C4 of each level against LOD 0 (docs/lod.md, "The criterion").

    For every level k (default: every coarser level of ``scene``) and height h (default: its
    switch height h_k and the next level's h_(k+1), or h_k / 2 for the last), from every
    azimuth: LOD k and LOD 0 at the same time ``time`` with the wind on, the same camera and
    LOD 0's rest-pose exposure, ``supersample`` x supersampled; and the wind's own floor,
    LOD 0 at ``time`` against LOD 0 at ``time + WIND_DT``.  C4 is the level's mean ꟻLIP over
    the floor's.

    Parameters
    ----------
    scene : vegbake.viewer.gltf.Scene
        With an ``MSFT_lod`` chain (level 0 alone measures only the floor).
    levels : iterable of int, optional
    heights : dict {level: list of float}, optional
        Heights (pixels) to measure each level at instead of the defaults.
    images : bool
        Keep the (level, LOD 0) sRGB uint8 frames of the first azimuth.
    viewport : float, optional
        Measure the crop of a ``viewport``-pixel-tall view (:func:`level_camera`): the camera
        as far away as the tree is at that height on such a screen.

    Returns
    -------
    list of dict
        One per (level, height): ``level``, ``pixels``, ``c1``..``c4`` (the worst azimuth),
        ``flip`` and ``floor`` (the wind's own C1-C3 and ꟻLIP), ``per_azimuth``, ``pass``.
    """
    from ..viewer.gpu import get_device
    from ..viewer.render import Renderer, RenderOptions

    device = get_device()
    n = max(len(scene.lods), 1)
    chosen = list(range(1, n)) if levels is None else [int(k) for k in levels]
    hs = scene.lod_heights if scene.lods else [float("inf")]
    plan = {}                                   # height -> levels measured there
    for k in chosen:
        if heights is not None and k in heights:
            at = [float(h) for h in heights[k]]
        else:
            at = [float(hs[k])] + ([float(hs[k + 1])] if k + 1 < len(hs) else [float(hs[k]) / 2])
        for h in at:
            plan.setdefault(h, []).append(k)
    found = {}
    for pixels in sorted(plan, reverse=True):
        rows = {k: [] for k in plan[pixels]}
        keep = {}
        for az in azimuths:
            cam, side = level_camera(scene, pixels, azimuth=float(az), viewport=viewport)
            opts = RenderOptions(width=side * supersample, height=side * supersample,
                                 time=time, shadow_size=shadow_size, ground=False,
                                 **{"resolve": supersample, **render})
            r0 = Renderer(scene.level(0), opts, device=device)
            r0.render(camera=cam, time=time)            # LOD 0's rest-pose exposure
            f0 = render_frame(r0, cam, time, supersample)
            floor = compare_frames(f0, render_frame(r0, cam, time + WIND_DT, supersample),
                                   pixels, ppd=ppd)
            for k in plan[pixels]:
                if k == 0:
                    fk = f0
                else:
                    rk = Renderer(scene.level(k), opts, device=device)
                    share_exposure(r0, rk)
                    fk = render_frame(rk, cam, time, supersample)
                m = compare_frames(f0, fk, pixels, ppd=ppd)
                m["c4"] = m["flip"] / max(floor["flip"], 1e-9)
                m["floor"] = floor
                m["azimuth"] = float(az)
                rows[k].append(m)
                if images and k not in keep:
                    keep[k] = tuple(np.round(f.srgb * 255).astype(np.uint8) for f in (fk, f0))
        for k, rs in rows.items():
            worst = {c: max(r[c] for r in rs)
                     for c in ("c1", "c2", "c2_pixels", "c2_surface", "c3", "c4", "flip")}
            fl = {c: max(r["floor"][c] for r in rs) for c in ("c1", "c2", "c3", "flip")}
            res = {"level": int(k), "pixels": float(pixels), **worst, "floor": fl,
                   "per_azimuth": rs, "size": side, "supersample": supersample, "ppd": ppd,
                   "pass": all(worst[c] <= LIMITS[c] for c in LIMITS)}
            if images:
                res["images"] = keep[k]
            found[(k, pixels)] = res
    out = [found[key] for key in sorted(found, key=lambda kp: (kp[0], -kp[1]))]
    return out
