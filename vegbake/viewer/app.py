"""The interactive window (rendercanvas + wgpu): orbit, zoom, pan, live wind parameters.

Mouse: left drag orbits, right (or shift + left) drag pans, the wheel zooms.
Keys are listed in :data:`KEYS` (printed by ``vegbake view --help`` and by ``?`` in the window).
``s`` writes the current parameters as the ``[wind]`` TOML table that ``vegbake build
--config`` reads.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..wind.params import WindParams, params_to_toml

__all__ = ["KEYS", "keys_help", "ViewerState", "apply_key", "run_window", "save_params",
           "screen_pixels", "shown_level", "lod_label"]

#: key -> description, in the order they are printed.
KEYS = {
    "+ / -": "wind strength x1.1 / /1.1",
    "[ / ]": "wind direction -15 / +15 degrees (azimuth about +Y)",
    "1 2 3 4": "select the hierarchy level that the amplitude keys change",
    "up / down": "amplitude of the selected level x1.25 / /1.25",
    "g / G": "gust -0.1 / +0.1",
    "f / F": "flutter -0.05 / +0.05",
    "l / L": "leaf turn -0.05 / +0.05 rad",
    "w": "wind on / off",
    "c": "wind path: compute pass / vertex shader",
    "t": "translucency on / off",
    "h": "shadows on / off",
    "k": "level of detail: freeze the next level / back to the one the distance selects",
    "space": "pause / resume time",
    "r": "reset the parameters to the file's",
    "s": "save the parameters as TOML ([wind] table, the schema of build --config)",
    "?": "print the parameters and this list",
    "q / escape": "quit",
}


def keys_help() -> str:
    width = max(len(k) for k in KEYS)
    return "\n".join(f"  {k.ljust(width)}  {v}" for k, v in KEYS.items())


@dataclass
class ViewerState:
    """What the keys change (pure data: :func:`apply_key` is testable without a window)."""

    params: WindParams
    original: WindParams
    level: int = 0
    wind: bool = True
    wind_path: str = "compute"
    translucency: bool = True
    shadows: bool = True
    paused: bool = False
    lods: int = 0                 # levels in the file's MSFT_lod chain (0: none)
    frozen: int | None = None     # level held by the k key (None: chosen by distance)
    shown: int = 0                # level drawn in the last frame
    quit: bool = False
    save: bool = False
    messages: list = field(default_factory=list)


def _replace(p: WindParams, **kw) -> WindParams:
    """``p`` with ``kw``, or ``p`` unchanged where that leaves a documented range (RANGES)."""
    from ..errors import OptionsError

    try:
        return dataclasses.replace(p, **kw)
    except OptionsError:
        return p


def apply_key(state: ViewerState, key: str) -> ViewerState:
    """Apply one key press; returns the (mutated) state.  Unknown keys are ignored."""
    p = state.params
    k = key
    lower = {"ArrowUp": "up", "ArrowDown": "down", "Escape": "escape", " ": "space"}.get(k, k)
    if lower in ("+", "="):
        state.params = _replace(p, strength=p.strength * 1.1)
    elif lower == "-":
        state.params = _replace(p, strength=p.strength / 1.1)
    elif lower == "[":
        state.params = _replace(p, direction=(p.direction - 15.0 + 180.0) % 360.0 - 180.0)
    elif lower == "]":
        state.params = _replace(p, direction=(p.direction + 15.0 + 180.0) % 360.0 - 180.0)
    elif lower in ("1", "2", "3", "4"):
        state.level = int(lower) - 1
    elif lower in ("up", "down"):
        f = 1.25 if lower == "up" else 1 / 1.25
        amp = list(p.amplitude)
        amp[state.level] *= f
        state.params = _replace(p, amplitude=tuple(amp))
    elif lower in ("g", "G"):
        state.params = _replace(p, gust=max(0.0, p.gust + (0.1 if lower == "G" else -0.1)))
    elif lower in ("f", "F"):
        state.params = _replace(p, flutter=max(0.0, p.flutter + (0.05 if lower == "F" else -0.05)))
    elif lower in ("l", "L"):
        state.params = _replace(p, leaf_turn=p.leaf_turn + (0.05 if lower == "L" else -0.05))
    elif lower == "w":
        state.wind = not state.wind
    elif lower == "c":
        state.wind_path = "vertex" if state.wind_path == "compute" else "compute"
    elif lower == "t":
        state.translucency = not state.translucency
    elif lower == "h":
        state.shadows = not state.shadows
    elif lower == "k":
        if state.lods > 1:
            state.frozen = 0 if state.frozen is None else state.frozen + 1
            if state.frozen >= state.lods:
                state.frozen = None
    elif lower == "space":
        state.paused = not state.paused
    elif lower == "r":
        state.params = state.original
    elif lower == "s":
        state.save = True
    elif lower in ("q", "escape"):
        state.quit = True
    elif lower == "?":
        state.messages.append(describe(state) + "\n" + keys_help())
        return state
    else:
        return state
    state.messages.append(describe(state))
    return state


def screen_pixels(scene, camera, viewport_height: int) -> float:
    """Height of the tree on screen, pixels, seen by ``camera`` in a viewport that tall."""
    return float(scene.height * viewport_height
                 / (2.0 * camera.distance * math.tan(math.radians(camera.fov) / 2)))


def shown_level(scene, state: ViewerState, camera, viewport_height: int) -> int:
    """The level to draw: the frozen one, else the one the camera distance selects."""
    if not scene.lods:
        return 0
    if state.frozen is not None:
        return min(state.frozen, len(scene.lods) - 1)
    return scene.select_level(screen_pixels(scene, camera, viewport_height))


def lod_label(scene, state: ViewerState, level: int, camera, viewport_height: int) -> str:
    """The on-screen label: level, how it was chosen, triangles and the tree's height."""
    tris = sum(len(p.indices) // 3 for p in scene.level(level).primitives)
    how = "frozen (k)" if state.frozen is not None else "auto"
    px = screen_pixels(scene, camera, viewport_height)
    return f"LOD {level}/{max(len(scene.lods), 1) - 1} {how}  {tris} tris  tree {px:.0f} px"


def describe(state: ViewerState) -> str:
    p = state.params
    amp = ", ".join(f"{a:.4g}" for a in p.amplitude)
    return (f"view: strength {p.strength:.3g}, direction {p.direction:.0f} deg, amplitude [{amp}] m "
            f"(level {state.level + 1} selected), gust {p.gust:.2g}, flutter {p.flutter:.2g}, "
            f"leaf turn {p.leaf_turn:.2g}; wind {'on' if state.wind else 'off'} "
            f"({state.wind_path}), translucency {'on' if state.translucency else 'off'}, "
            f"shadows {'on' if state.shadows else 'off'}"
            + ("" if state.lods < 2 else
               f", LOD {'auto' if state.frozen is None else state.frozen}"))


def save_params(params: WindParams, path) -> Path:
    """Write ``params`` as the ``[wind]`` TOML table (atomically)."""
    from ..io.files import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, params_to_toml(params).encode("utf-8"), stage="view")
    return path


def run_window(scene, options, *, title: str, config_out: Path, canvas_class=None,
               max_frames: int | None = None, echo=None, show: str = "shaded"):
    """Open a window (or any rendercanvas canvas class) and run until closed.

    ``echo`` receives the status lines (the CLI passes ``click.echo``); the exposure is
    re-measured on the rest pose whenever the camera stops moving.  ``show="motion"`` draws the
    wind's motion vectors (:class:`vegbake.viewer.motion.MotionView`) instead of the shaded tree.
    """
    echo = echo or (lambda message: None)
    from rendercanvas.auto import RenderCanvas, loop

    from .crossfade import fade_scene, fade_state
    from .gpu import get_device
    from .render import Renderer

    canvas_class = canvas_class or RenderCanvas
    canvas = canvas_class(title=title, size=(options.width, options.height), update_mode="continuous")
    device = get_device()
    context = canvas.get_context("wgpu")
    fmt = context.get_preferred_format(device.adapter)
    context.configure(device=device, format=fmt)
    from .overlay import Label

    renderers = {}
    motions = {}
    prev_now = [time.perf_counter()]

    def renderer_for(level):
        if level not in renderers:
            # a (finer, coarser) pair: both levels, cross-faded (viewer/crossfade.py)
            sc = fade_scene(scene, *level) if isinstance(level, tuple) else scene.level(level)
            r = Renderer(sc, options, device=device, output_format=fmt)
            if renderers:  # a level made later takes the window's current settings
                r.set_options(wind=state.wind, wind_path=state.wind_path,
                              translucency=state.translucency, shadows=state.shadows)
                r.set_params(state.params.to_extension())
            renderers[level] = r
        return renderers[level]

    renderer = renderer_for(0)
    label = Label(device, fmt)
    base = WindParams.from_extension(scene.wind.params) if scene.wind else WindParams().resolved(
        scene.height)
    state = ViewerState(params=base, original=base, wind=options.wind,
                        wind_path=options.wind_path, translucency=options.translucency,
                        shadows=options.shadows, lods=len(scene.lods))
    cam = renderer.camera
    clock = {"t": options.time, "last": time.perf_counter(), "frames": 0}
    drag = {"pos": None, "button": 0, "shift": False}

    def on_key(event):
        apply_key(state, event["key"])
        if state.save:
            state.save = False
            echo(f"view: wrote {save_params(state.params, config_out)}")
        for m in state.messages:
            echo(m)
        state.messages.clear()
        for r in renderers.values():
            r.set_options(wind=state.wind, wind_path=state.wind_path,
                          translucency=state.translucency, shadows=state.shadows)
            r.set_params(state.params.to_extension())
        if state.quit:
            canvas.close()

    def on_down(event):
        drag["pos"] = (event["x"], event["y"])
        drag["button"] = event["button"]
        drag["shift"] = "Shift" in event.get("modifiers", ())

    def on_up(event):
        drag["pos"] = None
        for r in renderers.values():
            r.invalidate_exposure()

    def on_move(event):
        if drag["pos"] is None:
            return
        dx = event["x"] - drag["pos"][0]
        dy = event["y"] - drag["pos"][1]
        drag["pos"] = (event["x"], event["y"])
        if drag["button"] == 1 and not drag["shift"]:
            cam.azimuth -= dx * 0.4
            cam.elevation = float(np.clip(cam.elevation + dy * 0.4, -85, 85))
        else:
            e, a = math.radians(cam.elevation), math.radians(cam.azimuth)
            fwd = -np.array([math.cos(e) * math.cos(a), math.sin(e), -math.cos(e) * math.sin(a)])
            right = np.cross(fwd, [0.0, 1.0, 0.0])
            right /= max(np.linalg.norm(right), 1e-9)
            up = np.cross(right, fwd)
            k = cam.distance * 0.0015
            cam.target = cam.target - right * dx * k + up * dy * k

    def on_wheel(event):
        cam.distance *= math.exp(event["dy"] * 0.001)
        for r in renderers.values():
            r.invalidate_exposure()

    canvas.add_event_handler(on_key, "key_down")
    canvas.add_event_handler(on_down, "pointer_down")
    canvas.add_event_handler(on_up, "pointer_up")
    canvas.add_event_handler(on_move, "pointer_move")
    canvas.add_event_handler(on_wheel, "wheel")

    def draw():
        now = time.perf_counter()
        if not state.paused:
            clock["t"] += now - clock["last"]
        clock["last"] = now
        w, h = canvas.get_physical_size()
        level = shown_level(scene, state, cam, int(h))
        fade = None
        if scene.lods and state.frozen is None and show != "motion":
            fade = fade_state(scene, screen_pixels(scene, cam, int(h)))
        renderer = renderer_for(level if fade is None else fade[:2])
        if fade is not None:
            renderer.set_lod_fade(fade[2])
        state.shown = level
        if w >= 8 and h >= 8 and (w, h) != renderer.size:
            renderer.set_options(width=int(w), height=int(h))
        tex = context.get_current_texture()
        view = tex.create_view()
        if show == "motion":
            if level not in motions:
                from .motion import MotionView

                motions[level] = MotionView(renderer)
            dt = 0.0 if state.paused else now - prev_now[0]     # paused: nothing moves
            motions[level].encode(view, camera=cam, time=clock["t"], dt=dt, size=(int(w), int(h)))
        else:
            renderer.encode_frame(view, camera=cam, time=clock["t"])
        prev_now[0] = now
        if scene.lods:
            label.set_text(lod_label(scene, state, level, cam, int(h)))
            enc = device.create_command_encoder()
            label.encode(enc, view, (int(w), int(h)))
            device.queue.submit([enc.finish()])
        if hasattr(canvas, "set_title") and scene.lods and clock["frames"] % 30 == 0:
            canvas.set_title(f"{title} - {label.text}")
        clock["frames"] += 1
        if max_frames is not None and clock["frames"] >= max_frames:
            canvas.close()

    canvas.request_draw(draw)
    echo(f"view: {title}\n{keys_help()}")
    if canvas_class is RenderCanvas:
        loop.run()
    return canvas, renderers[0], state
