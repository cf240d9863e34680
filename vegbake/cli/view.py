"""``vegbake view tree.glb``: the bundled wgpu viewer (window, or offscreen screenshots)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import click

from .common import Real, require_built
import numpy as np

from ..errors import GPUUnavailableError, OptionsError

__all__ = ["view", "parse_size"]

STAGE = "view"


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise OptionsError(f"size {text!r} is invalid, expected WxH like 1024x768", stage=STAGE,
                           fix="pass --size 1024x768") from None
    return w, h


def _keys_epilog() -> str:
    from ..viewer.app import KEYS

    width = max(len(k) for k in KEYS)
    lines = ["Keys in the window:"] + [f"  {k.ljust(width)}  {v}" for k, v in KEYS.items()]
    lines += ["Mouse: left drag orbits, right (or shift + left) drag pans, wheel zooms."]
    return "\b\n" + "\n".join(lines)


def _level(text: str, scene, glb) -> int:
    try:
        k = int(text)
    except ValueError:
        k = -1
    n = max(len(scene.lods), 1)
    if not 0 <= k < n:
        raise OptionsError(f"--lod {text!r} is invalid: the file has levels 0..{n - 1}",
                           stage=STAGE, path=str(glb),
                           fix="pass --lod auto or --lod 0" + (f" .. --lod {n - 1}" if n > 1 else ""))
    return k


def _with_label(img, text: str):
    """The label over the top-left corner (alpha blended), as the window draws it."""
    import numpy as np

    from ..viewer.overlay import label_image

    lab = label_image(text).astype(np.float32)
    h = min(lab.shape[0], img.shape[0] - 8)
    w = min(lab.shape[1], img.shape[1] - 8)
    if h <= 0 or w <= 0:
        return img
    a = lab[:h, :w, 3:4] / 255.0
    out = img.copy()
    region = out[8:8 + h, 8:8 + w, :3].astype(np.float32)
    out[8:8 + h, 8:8 + w, :3] = np.round(lab[:h, :w, :3] * a + region * (1 - a)).astype(np.uint8)
    return out


#: Accepted ranges of the view options: name -> (low, high, flag).
VIEW_RANGES = {
    "time": (0.0, 1e7, "--time"), "sun_elevation": (-90.0, 90.0, "--sun-elevation"),
    "sun_azimuth": (-3600.0, 3600.0, "--sun-azimuth"), "turbidity": (2.0, 10.0, "--turbidity"),
    "camera_azimuth": (-3600.0, 3600.0, "--camera-azimuth"),
    "camera_elevation": (-89.0, 89.0, "--camera-elevation"),
    "camera_height": (-1e6, 1e6, "--camera-height"), "zoom": (1e-3, 1e3, "--zoom"),
    "haze": (0.0, 1.0, "--haze"), "key": (1e-3, 10.0, "--key"),
}


def _check_view_options(**values) -> None:
    """Finite values inside :data:`VIEW_RANGES`, or a one-line OptionsError naming the flag."""
    import math

    for name, v in values.items():
        if v is None:
            continue
        lo, hi, flag = VIEW_RANGES[name]
        if not (math.isfinite(v) and lo <= v <= hi):
            raise OptionsError(f"{flag} {v:g} is out of range, it must be in {lo:g}..{hi:g}",
                               stage=STAGE, fix=f"pass {flag} within {lo:g}..{hi:g}")


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or os.name == "nt" \
        or os.uname().sysname == "Darwin"


def camera_height_elevation(cam, scene, height: float | None) -> float:
    """The orbit elevation (degrees) that puts the eye ``height`` metres above the tree's base
    (None: a person's eye height scaled to the tree, :func:`vegbake.viewer.render.eye_height`)."""
    return cam.elevation_for_eye(scene, height)


@click.command("view", epilog=_keys_epilog())
@click.argument("glb", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--screenshot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Render one frame offscreen to this PNG (no display needed) and exit.  "
                   "[default: open a window]")
@click.option("--time", "time_s", type=Real("--time"), default=0.0, show_default=True,
              help="Animation time in seconds (of the screenshot, or where the window starts).")
@click.option("--size", default="1024x768", show_default=True, help="Frame size WxH.")
@click.option("--sun-elevation", type=Real("--sun-elevation"), default=35.0, show_default=True,
              help="Degrees (the defaults of camera and sun give the README image).")
@click.option("--sun-azimuth", type=Real("--sun-azimuth"), default=110.0, show_default=True,
              help="Degrees about +Y (0 along +X, 90 along -Z).")
@click.option("--turbidity", type=Real("--turbidity"), default=3.0, show_default=True,
              help="Preetham sky turbidity (2 clear .. 10 hazy).")
@click.option("--camera-azimuth", type=Real("--camera-azimuth"), default=20.0, show_default=True, help="Degrees.")
@click.option("--camera-elevation", type=Real("--camera-elevation"), default=None,
              help="Degrees above the horizon.  [default: from --camera-height]")
@click.option("--camera-height", type=Real("--camera-height"), default=None,
              help="Eye height above the tree's base in metres (sets the elevation; e.g. 1.6 to "
                   "stand on the ground; unused with --camera-elevation).  [default: 0.32 of "
                   "the tree's height, a person's eye before a 5 m tree scaled to this one: "
                   "3.0 m for the README's 9.45 m tree]")
@click.option("--zoom", type=Real("--zoom"), default=1.0, show_default=True,
              help="Camera distance divided by this (2 = twice as close).")
@click.option("--shadow-size", type=int, default=4096, show_default=True,
              help="Side of the directional shadow map.")
@click.option("--layer-size", type=int, default=1024, show_default=True,
              help="Side of the leaf-layer map (the leaves' translucent shadow).")
@click.option("--haze", type=Real("--haze"), default=1.5e-3, show_default=True,
              help="Aerial-perspective extinction per metre (0: none).")
@click.option("--key", type=Real("--key"), default=None,
              help="Tone-mapping key (Reinhard's a): higher is brighter.  [default: automatic, "
                   "from the scene's log-average luminance in cd/m^2 (Krawczyk et al. 2005)]")
@click.option("--no-light-shafts", is_flag=True,
              help="Leave out the light shafts (radial blur of the sky around the sun).")
@click.option("--no-sun-disc", is_flag=True, help="Do not draw the sun's disc in the sky.")
@click.option("--ids", "ids_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="With --screenshot: also write the id target as an 8-bit PNG "
                   "(0 sky, 85 ground, 170 bark, 255 leaves).  [default: none]")
@click.option("--no-translucency", is_flag=True, help="Leave out the HL2 translucency term.")
@click.option("--no-shadows", is_flag=True, help="Leave out the shadow map.")
@click.option("--no-wind", is_flag=True, help="Render the rest pose.")
@click.option("--no-ground", is_flag=True, help="No ground disc.")
@click.option("--wind-path", type=click.Choice(["compute", "vertex"]), default="compute",
              show_default=True,
              help="Wind once per frame in a compute pass, or in the vertex shader of every pass.")
@click.option("--config", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Start from the [wind] table of this TOML file.  [default: the file's parameters]")
@click.option("--save-config", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where the 's' key writes the parameters.  [default: GLB with .wind.toml]")
@click.option("--force", is_flag=True,
              help="Let --screenshot/--ids overwrite existing files vegbake did not write.")
@click.option("--lod", "lod", default="auto", show_default=True,
              help="Level of detail of an MSFT_lod file: auto (chosen by the camera distance) "
                   "or a level number.")
@click.option("--label", is_flag=True, help="Draw the level-of-detail label on the screenshot.")
@click.option("--show", type=click.Choice(["shaded", "motion"]), default="shaded",
              show_default=True,
              help="What to draw: the shaded tree, or the wind's motion vectors (grey = still, "
                   "red/green = motion along +x/+y between the previous frame and this one).")
@click.option("-q", "--quiet", is_flag=True, help="Print only errors.")
def view(glb, screenshot, time_s, size, sun_elevation, sun_azimuth, turbidity, camera_azimuth,
         camera_elevation, camera_height, zoom, shadow_size, layer_size, haze, key, no_sun_disc,
         ids_path, no_light_shafts, no_translucency, no_shadows, no_wind, no_ground, wind_path, config,
         save_config, lod, label, quiet, show="shaded", force=False):
    """View GLB (written by `vegbake build`): a window where a display exists, or one frame
    offscreen with --screenshot out.png --time T --size WxH."""
    require_built(glb, "view", "vegbake view {glb}")
    from ..viewer.gltf import load_scene
    from ..viewer.render import Camera, RenderOptions

    _check_view_options(time=time_s, sun_elevation=sun_elevation, sun_azimuth=sun_azimuth,
                        turbidity=turbidity, camera_azimuth=camera_azimuth,
                        camera_elevation=camera_elevation, camera_height=camera_height, zoom=zoom,
                        haze=haze, key=key)
    if screenshot is not None or ids_path is not None:
        from ..io.outputs import check_outputs

        shots = [p for p in (screenshot, ids_path) if p is not None]
        for p in shots:
            if p.suffix.lower() != ".png":
                raise OptionsError(f"{p.name!r} must end in .png", stage=STAGE, path=str(p),
                                   fix=f"pass --screenshot {p.with_suffix('.png').name}")
        check_outputs(shots, [glb] + ([config] if config is not None else []), force=force,
                      output=screenshot, stage=STAGE)
    w, h = parse_size(size)
    options = RenderOptions(width=w, height=h, time=time_s, sun_elevation=sun_elevation,
                            sun_azimuth=sun_azimuth, turbidity=turbidity,
                            translucency=not no_translucency, shadows=not no_shadows,
                            wind=not no_wind, wind_path=wind_path, shadow_size=shadow_size,
                            ground=not no_ground, layer_size=layer_size, haze=haze, key=key,
                            sun_disc=not no_sun_disc, light_shafts=not no_light_shafts)
    if ids_path is not None and screenshot is None:
        raise OptionsError("--ids needs --screenshot", stage=STAGE,
                           fix="pass --screenshot out.png --ids ids.png")
    scene = load_scene(glb)
    if config is not None:
        if scene.wind is None:
            raise OptionsError("the file has no VEGBAKE_wind extension to animate", stage=STAGE,
                               path=str(glb), fix="re-export with `vegbake build`")
        from ..wind.params import read_config

        scene.wind.params = read_config(config).resolved(
            scene.height, level_length=scene.wind.params.get("levelLength")).to_extension()
    if screenshot is None and not _has_display():
        raise GPUUnavailableError("no display for a window", stage=STAGE,
                                  fix="pass --screenshot out.png to render offscreen")
    if screenshot is not None:
        from ..io.images import oiio_png_bytes
        from ..viewer.render import Renderer

        t0 = time.perf_counter()
        from ..viewer.app import ViewerState, lod_label, shown_level
        from ..wind.params import WindParams

        cam = Camera.fit(scene, azimuth=camera_azimuth,
                         elevation=camera_elevation if camera_elevation is not None else 8.0,
                         aspect=w / h)
        cam.distance /= max(zoom, 1e-3)
        if camera_elevation is None:  # the default: an eye camera_height above the base
            cam.elevation = camera_height_elevation(cam, scene, camera_height)
        p = WindParams()
        state = ViewerState(params=p, original=p, lods=len(scene.lods),
                            frozen=None if lod == "auto" else _level(lod, scene, glb))
        level = shown_level(scene, state, cam, h)
        from ..io.files import atomic_write_files
        from ..quiet import quiet_c_stderr

        with quiet_c_stderr():  # the Vulkan loader's own lines (XDG_RUNTIME_DIR...) stay off stderr
            renderer = Renderer(scene.level(level), options)
            if show == "motion":
                from ..viewer.motion import MotionView

                img, motion_px = MotionView(renderer).render(camera=cam)
                ids = None
            else:
                img = renderer.render(camera=cam)
                ids = renderer.ids() if ids_path is not None else None
        if label and scene.lods:
            img = _with_label(img, lod_label(scene, state, level, cam, h))
        files = {screenshot: oiio_png_bytes(img[..., :3])}
        if ids is not None:
            files[ids_path] = oiio_png_bytes((ids * 85).astype("uint8"))
        atomic_write_files(files, stage=STAGE)
        if not quiet:
            extra = ""
            if show == "motion":
                extra = (f", motion vectors up to "
                         f"{float(np.linalg.norm(motion_px, axis=-1).max()):.2f} px per frame")
            click.echo(f"{STAGE}: wrote {screenshot} ({w}x{h}, t = {time_s:g} s{extra}) in "
                       f"{time.perf_counter() - t0:.2f} s")
        return
    from ..viewer.app import run_window

    out = save_config or glb.with_suffix(".wind.toml")
    run_window(scene, options, title=f"vegbake view {glb.name}", config_out=out,
               echo=(lambda m: None) if quiet else click.echo, show=show)
