"""One leaf card of a bench tree in the open against Blender Cycles, the sun at several angles
(docs/translucency.md §21): per view the leaf's mean luminance, vegbake / Cycles, with and
without translucency, and the translucency's part (on - off).  The card is
``glow_reference.card_scene`` (a 2 m card facing +X, the whole leaf texture on it, the first
leaf primitive's material), the camera 6 m away on +X, the sun 20 degrees up at azimuth
180 + d (behind the card, views ``b<d>``) or d (in front of it, ``f<d>``), specular off,
96 x 72 pixels, Cycles at 64 samples x 2 seeds.

    python bench/bench_glow_card.py [oak|paper|ez:PRESET|sap:PRESET|FILE.glb]
"""

from __future__ import annotations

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

BACK = (0, 30, 50, 65, 75)
FRONT = (30, 60, 75)


def card_views(glb: Path, folder: Path, size: int = 96) -> dict:
    """The comparison's figures for the views ``b<d>`` and ``f<d>`` of the first leaf card of
    ``glb`` (:func:`bench_glow_cycles.compare`)."""
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    import test_bounce as tb

    scene = ref.card_scene(*tb._leaf_and_bark(load_scene(glb)))
    r = Renderer(scene, RenderOptions(width=size, height=size * 3 // 4, shadow_size=256,
                                      layer_size=64, sun_elevation=20.0, specular=False,
                                      **cmp.COMPARE_OPTIONS))
    cam = r.camera
    cam.target, cam.azimuth, cam.elevation, cam.distance = (np.array([0.0, 5.0, 0.0]), 0.0,
                                                           0.0, 6.0)
    views = (tuple((f"b{d}", 180.0 + d) for d in BACK)
             + tuple((f"f{d}", float(d)) for d in FRONT))
    return cmp.compare((scene, r), folder, samples=64, views=views)


def main(argv=None):
    tree = (argv or sys.argv[1:] or ["oak"])[0]
    tmp = Path(tempfile.mkdtemp())
    glb = build_tree(tree, tmp)
    res = card_views(glb, tmp / f"cycles_{glb.stem}_card")
    for name in [f"b{d}" for d in BACK] + [f"f{d}" for d in FRONT]:
        on, off = res[f"{name}_on"], res[f"{name}_off"]
        v = on["vegbake"]["leaf_mean"] - off["vegbake"]["leaf_mean"]
        c = on["cycles"]["leaf_mean"] - off["cycles"]["leaf_mean"]
        print(f"{tree} {name:4s} vegbake / Cycles: on "
              f"{on['vegbake']['leaf_mean'] / on['cycles']['leaf_mean']:.3f}  off "
              f"{off['vegbake']['leaf_mean'] / off['cycles']['leaf_mean']:.3f}  translucency's "
              f"part {v:.4f} / {c:.4f} ({v / c:.3f})")


if __name__ == "__main__":
    main()
