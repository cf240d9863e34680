"""One leaf card's shadow on another against Blender Cycles (docs/translucency.md §21): how
much sun vegbake's leaf-layer map lets through a covered leaf.

The scene is ``tests/test_bounce.py``'s: two vertical 1 m cards of a bench tree's first leaf
material facing +X, the second 1.5 m behind the first along the sun's 20-degree ray, near the
top of a 40 m bark sliver; the camera 3 m away at azimuth 45 (15-degree field, 96 x 96) sees
the rear card only.  Direct light (0 bounces in Cycles; the viewer's bounce off and its leaf
layers opaque to the sun), specular off.  Printed: the rear card's mean luminance, vegbake /
Cycles, with the front card and without it, per leaf-layer map size.  With ``--visibility``
each renderer's sun's visibility on the rear card: its sun's part (the frame less a sky-only
one) behind the front card over the same part alone, pixel by pixel over the pixels both call
wholly leaf, its mean and histogram.  ``--option NAME=VALUE`` passes RenderOptions.

    python bench/bench_glow_shadow.py [oak|paper|ez:PRESET|sap:PRESET|FILE.glb]
        [--layer-size 1024 ...] [--images DIR] [--visibility] [--side METRES]
        [--option NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
import bench_glow_cycles as cmp  # noqa: E402
import glow_reference as ref  # noqa: E402
from bench_glow import build_tree  # noqa: E402


def rear_card(glb: Path, folder: Path, *, cards: int, layer_size: int, side: float = 0.0,
              **options) -> dict:
    """:func:`bench_glow_cycles.compare`'s figures for the rear card (``cards`` 2: with the
    front card casting its shadow on it, 1: alone), view ``sun`` (the sun at azimuth 0); the
    front card ``side`` metres across the sun's ray (0: every rear leaf right behind a front
    one); ``options`` go to RenderOptions."""
    import test_bounce as tb
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    leaf, bark = tb._leaf_and_bark(load_scene(glb))
    placements = [(1.5, side), (0.0, 0.0)][2 - cards:]
    scene = tb._cards_along_the_sun(leaf, bark, placements, height=30.0, trunk=40.0)
    r = Renderer(scene, RenderOptions(width=96, height=96, sun_elevation=20.0, specular=False,
                                      shadow_size=4096, layer_size=layer_size, bounce=False,
                                      layer_transmission=False,
                                      **{**cmp.COMPARE_OPTIONS, **options}))
    cam = r.camera
    cam.target, cam.azimuth, cam.elevation, cam.distance = (np.array([0.0, 30.0, 0.0]), 45.0,
                                                           0.0, 3.0)
    cam.fov = 15.0
    return cmp.compare((scene, r), folder, samples=64, bounces=0, views=(("sun", 0.0),))


def visibility(glb: Path, folder: Path, *, layer_size: int, side: float = 0.0,
               **options) -> dict:
    """Each renderer's sun's visibility on the rear card through the front card, per pixel
    wholly leaf in both: ``{"vegbake": (p,), "cycles": (p,)}``."""
    lum, ids = {}, {}
    for sky in (False, True):
        with cmp.sky_only() if sky else contextlib.nullcontext():
            for cards in (1, 2):
                res = rear_card(glb, folder / f"cycles_{cards}_{int(sky)}", cards=cards,
                                layer_size=layer_size, side=side, **options)
                f = res["_frames"]
                lum[sky, cards] = (f["vegbake"]["sun_off"]["hdr"] @ ref.LUMINANCE,
                                   f["cycles"]["sun_off"] @ ref.LUMINANCE)
                ids[sky, cards] = (f["vegbake"]["sun_off"]["ids"] == ref.LEAVES) & (
                    f["cycles_figure_ids"] == ref.LEAVES)
    both = ids[False, 1] & ids[False, 2]
    out = {}
    for i, who in enumerate(("vegbake", "cycles")):
        alone = lum[False, 1][i] - lum[True, 1][i]
        behind = lum[False, 2][i] - lum[True, 2][i]
        out[who] = behind[both] / np.maximum(alone[both], 1e-6)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tree", nargs="?", default="oak")
    ap.add_argument("--layer-size", type=int, action="append", default=None)
    ap.add_argument("--images", type=Path, default=None)
    ap.add_argument("--visibility", action="store_true")
    ap.add_argument("--side", type=float, default=0.0,
                    help="the front card this many metres across the sun's ray")
    ap.add_argument("--option", action="append", default=[])
    args = ap.parse_args(argv)
    options = cmp.parse_options(args.option)
    tmp = Path(tempfile.mkdtemp())
    glb = build_tree(args.tree, tmp)
    for size in args.layer_size or [256, 1024, 4096]:
        for cards in (1, 2):
            res = rear_card(glb, tmp / f"cycles_{glb.stem}_{cards}", cards=cards, layer_size=size,
                            side=args.side, **options)
            v, c = res["sun_off"]["vegbake"], res["sun_off"]["cycles"]
            print(f"{args.tree} layer map {size:5d}  {'behind a card' if cards == 2 else 'alone':13s}"
                  f"  rear card {v['leaf_mean']:.4f} / {c['leaf_mean']:.4f} kcd/m^2 "
                  f"({v['leaf_mean'] / c['leaf_mean']:.3f})", flush=True)
            if args.images is not None and cards == 2:
                from PIL import Image

                y = [res["_frames"]["vegbake"]["sun_off"]["hdr"] @ ref.LUMINANCE,
                     res["_frames"]["cycles"]["sun_off"] @ ref.LUMINANCE]
                img = np.concatenate(y, axis=1) / max(float(np.max(y)), 1e-9)
                args.images.mkdir(parents=True, exist_ok=True)
                Image.fromarray((255 * img ** (1 / 2.2)).astype(np.uint8)).resize(
                    (4 * img.shape[1], 4 * img.shape[0]), 0).save(
                    args.images / f"shadow_{glb.stem}_{size}.png")
        if args.visibility:
            vis = visibility(glb, tmp / f"vis_{size}", layer_size=size, side=args.side, **options)
            bins = [0.0, 0.05, 0.2, 0.5, 0.8, 0.95, np.inf]
            for who, v in vis.items():
                hist = np.histogram(np.clip(v, 0.0, 10.0), bins=bins)[0]
                print(f"{args.tree} layer map {size:5d}  sun's visibility behind the card, {who:7s}"
                      f" mean {v.mean():.3f} over {len(v)} px; pixels in [0, .05, .2, .5, .8, .95, "
                      f"inf): {hist.tolist()}", flush=True)


if __name__ == "__main__":
    main()
