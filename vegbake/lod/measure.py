"""Measured image error of each level: LOD k and LOD 0 rendered by the bundled viewer.

Both are rendered offscreen at the same time, camera and exposure, with the camera at the
level's switch distance (the tree ``switch_height`` pixels tall), supersampled and box
filtered down (what an engine's antialiasing shows), and compared over the tree's pixels:
pixels where either image differs from the empty sky behind the tree.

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

__all__ = ["level_camera", "measure_levels", "compare_images", "share_exposure"]


def level_camera(scene, pixels: float, *, fov: float = 40.0, azimuth: float = 20.0,
                 elevation: float = 8.0, margin: float = 1.25):
    """A camera that shows the tree ``pixels`` tall, and the (square) image side in pixels."""
    from ..viewer.render import Camera

    lo, hi = scene.bounds
    height = float(hi[1] - lo[1])
    side = int(math.ceil(pixels * margin)) + 4
    distance = height * side / (2.0 * math.tan(math.radians(fov) / 2) * pixels)
    return Camera(target=(lo + hi) / 2, azimuth=azimuth, elevation=elevation,
                  distance=distance, fov=fov), side


def _downsample(img: np.ndarray, s: int) -> np.ndarray:
    """Box filter of the linear colour, back to 8-bit sRGB values in [0, 1]."""
    x = img[..., :3].astype(np.float64) / 255.0
    lin = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    h, w = lin.shape[0] // s, lin.shape[1] // s
    lin = lin[: h * s, : w * s].reshape(h, s, w, s, 3).mean(axis=(1, 3))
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
    import colour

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
                             ground=False, **render)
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
