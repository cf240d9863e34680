"""Render the pictures in docs/screenshots/ (``make screenshots``).

    python tools/screenshots.py TREE.glb [--out docs/screenshots] [--presets DIR]

* ``tree.png``                 the tree in morning light (the README's picture);
* ``translucency_strip.png``   front-lit | backlit | backlit without translucency, sun in view;
* ``backlit.png``, ``backlit_no_translucency.png``   the strip's two backlit frames alone;
* ``leaf_closeup.png``         one leaf of the tree against the sun (its HL2 maps: veins, margin);
* ``wind_strip.png``           four frames of the wind, 0.4 s apart;
* with ``--presets DIR`` (holding PRESET.glb files): ``presets.png``, one frame per preset.

Every frame comes from the bundled viewer (``vegbake.viewer.render``) on whatever wgpu
adapter there is (lavapipe in CI, about a minute in all).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vegbake.viewer.gltf import Primitive, Scene, load_scene
from vegbake.viewer.render import Camera, Renderer, RenderOptions
from vegbake.viewer.sky import sun_direction

EYE = 1.6                  # metres: the camera stands on the ground
SUN_BACK = dict(sun_elevation=20.0, sun_azimuth=200.0)
SUN_FRONT = dict(sun_elevation=35.0, sun_azimuth=60.0)


def eye_camera(scene: Scene, *, azimuth: float, aspect: float, height: float | None = EYE,
               zoom: float = 1.0) -> Camera:
    """The eye ``height`` metres above the tree's base (None: the viewer's default, a
    person's eye height scaled to the tree)."""
    cam = Camera.fit(scene, azimuth=azimuth, aspect=aspect)
    cam.distance /= zoom
    cam.elevation = cam.elevation_for_eye(scene, height)
    return cam


def label(img: np.ndarray, text: str, size: int = 16) -> Image.Image:
    im = Image.fromarray(img[..., :3])
    draw = ImageDraw.Draw(im)
    font = ImageFont.load_default(size=size)
    x0, y0, x1, y1 = draw.textbbox((8, 6), text, font=font)
    draw.rectangle((x0 - 4, y0 - 3, x1 + 4, y1 + 3), fill=(0, 0, 0))
    draw.text((8, 6), text, fill=(255, 255, 255), font=font)
    return im


def strip(images: list[Image.Image], gap: int = 4) -> Image.Image:
    w = sum(i.width for i in images) + gap * (len(images) - 1)
    out = Image.new("RGB", (w, max(i.height for i in images)), (255, 255, 255))
    x = 0
    for im in images:
        out.paste(im, (x, 0))
        x += im.width + gap
    return out


def one_leaf(scene: Scene, sun: np.ndarray) -> Scene:
    """The outermost leaf on the sun's side that faces the sun, alone (4 vertices)."""
    leaves = next(p for p in scene.primitives if p.is_leaves)
    quads = leaves.positions.reshape(-1, 4, 3)
    normals = leaves.normals.reshape(-1, 4, 3).mean(axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    centre = quads.mean(axis=1)
    facing = np.abs(normals @ sun)
    height = centre[:, 1]
    score = facing + 2.0 * (height - height.min()) / np.ptp(height)
    k = int(np.argmax(np.where(facing > 0.9, score, -1.0)))
    sel = slice(4 * k, 4 * k + 4)

    def part(a):
        return None if a is None else a[sel].copy()

    leaf = Primitive(name="leaf", positions=part(leaves.positions), normals=part(leaves.normals),
                     uvs=part(leaves.uvs), indices=np.array([0, 1, 2, 0, 2, 3], np.uint32),
                     material=leaves.material, tangents=part(leaves.tangents),
                     colors=part(leaves.colors), colors_back=part(leaves.colors_back),
                     pivots=part(leaves.pivots))
    return Scene(primitives=[leaf], wind=None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/screenshots"))
    ap.add_argument("--presets", type=Path, default=None)
    ap.add_argument("--shadow-size", type=int, default=2048)
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    scene = load_scene(args.glb)

    def render(sc, w, h, camera, **opt):
        r = Renderer(sc, RenderOptions(width=w, height=h, shadow_size=args.shadow_size,
                                       time=2.0, **opt))
        return r.render(camera=camera)

    def save(im, name):
        path = out / name
        (im if isinstance(im, Image.Image) else Image.fromarray(im[..., :3])).save(path)
        print(f"wrote {path}")

    # the README's picture
    w, h = 1024, 768
    save(render(scene, w, h, eye_camera(scene, azimuth=20.0, aspect=w / h, height=None),
                sun_elevation=35.0, sun_azimuth=110.0), "tree.png")

    # translucency strip: one camera, every frame at the default (automatic) exposure
    w, h = 480, 400
    cam = eye_camera(scene, azimuth=24.0, aspect=w / h, zoom=1.6)
    front = render(scene, w, h, cam, sun_elevation=35.0, sun_azimuth=24.0 - 40.0)
    back = render(scene, w, h, cam, **SUN_BACK)
    back_off = render(scene, w, h, cam, translucency=False, **SUN_BACK)
    save(back, "backlit.png")
    save(back_off, "backlit_no_translucency.png")
    save(strip([label(front, "front-lit"), label(back, "backlit"),
                label(back_off, "backlit, no translucency")]),
         "translucency_strip.png")

    # one leaf against the sun
    sun = sun_direction(SUN_BACK["sun_elevation"], SUN_BACK["sun_azimuth"])
    leaf = one_leaf(scene, sun)
    w, h = 640, 480
    lo, hi = leaf.bounds
    size = float(np.linalg.norm(hi - lo))
    cam = Camera(target=(lo + hi) / 2, azimuth=SUN_BACK["sun_azimuth"] + 180.0 + 4.0,
                 elevation=-SUN_BACK["sun_elevation"] + 2.5, distance=size * 1.9, fov=30.0)
    save(label(render(leaf, w, h, cam, key=0.45, ground=False, shadows=False, bloom=0.05,
                      **SUN_BACK), "one leaf against the sun (HL2 translucency)"),
         "leaf_closeup.png")

    # wind: four frames 0.5 s apart at three times the file's strength, seen across the wind
    w, h = 300, 360
    wind_dir = (scene.wind.params.get("windDirection", [1.0, 0.0, 0.0]) if scene.wind
                else [1.0, 0.0, 0.0])
    across = math.degrees(math.atan2(wind_dir[0], wind_dir[2]))
    cam = eye_camera(scene, azimuth=across, aspect=w / h, height=3.0)
    r = Renderer(scene, RenderOptions(width=w, height=h, shadow_size=args.shadow_size,
                                      strength_scale=3.0, sun_elevation=35.0,
                                      sun_azimuth=across + 40.0))
    frames = [label(r.render(camera=cam, time=t), f"t = {t:.1f} s, wind x3", 14)
              for t in (1.0, 1.5, 2.0, 2.5)]
    save(strip(frames), "wind_strip.png")

    if args.presets is not None:
        w, h = 300, 360
        shots = []
        for glb in sorted(args.presets.glob("*.glb")):
            sc = load_scene(glb)
            cam = eye_camera(sc, azimuth=20.0, aspect=w / h,
                             height=min(EYE, 0.6 * float(sc.bounds[1][1] - sc.bounds[0][1])))
            shots.append(label(render(sc, w, h, cam, sun_elevation=35.0, sun_azimuth=110.0),
                               glb.stem, 14))
        save(strip(shots), "presets.png")


if __name__ == "__main__":
    main()
