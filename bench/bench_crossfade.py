"""Frame time of the dithered LOD cross-fade (docs/lod.md "Transitions"): at each switch
height of a ``--lods`` file, the frame with the finer level alone, the coarser alone and both
cross-faded at share 0.5 (each pixel one of them), rendered offscreen by the bundled viewer,
interleaved, median of ``--frames`` frames each.

    python bench/bench_crossfade.py tree.glb [--frames 15] [--size 512]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb", type=Path)
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    import math

    from vegbake.viewer.camera import Camera
    from vegbake.viewer.crossfade import fade_scene
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    scene = load_scene(args.glb)
    rows = []
    for k in range(1, len(scene.lods)):
        h = float(scene.lod_heights[k])
        # the tree h pixels tall in a size x size frame (fov 40 degrees)
        lo, hi = scene.level(0).bounds
        dist = float(hi[1] - lo[1]) * args.size / (2 * math.tan(math.radians(20.0)) * h)
        cam = Camera(target=(lo + hi) / 2, azimuth=20.0, elevation=8.0, distance=dist, fov=40.0)
        opts = RenderOptions(width=args.size, height=args.size, ground=True)
        rs = {"finer": Renderer(scene.level(k - 1), opts), "coarser": Renderer(scene.level(k), opts),
              "fade": Renderer(fade_scene(scene, k - 1, k), opts)}
        rs["fade"].set_lod_fade(0.5)
        times = {n: [] for n in rs}
        for r in rs.values():
            r.render(camera=cam, time=1.0)                 # warm up, exposure
        for i in range(args.frames):
            for n, r in rs.items():
                t0 = time.perf_counter()
                r.render(camera=cam, time=1.0 + i / 30)
                times[n].append(time.perf_counter() - t0)
        med = {n: statistics.median(v) * 1000 for n, v in times.items()}
        rows.append({"level": k, "switchHeightPx": h, "ms": med,
                     "fade_over_finer": med["fade"] / med["finer"]})
        print(f"LOD {k - 1} -> {k} at {h:g} px: finer {med['finer']:.1f} ms, coarser "
              f"{med['coarser']:.1f} ms, cross-fade {med['fade']:.1f} ms "
              f"({med['fade'] / med['finer']:.2f}x the finer level)")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
