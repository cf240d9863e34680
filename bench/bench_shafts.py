"""Frame time with and without the light shafts, interleaved (issue #22: <= 1.1x).

    python bench/bench_shafts.py [--glb tree.glb] [--size 512x384] [--rounds 20]

Without --glb the paper preset is built.  Each round renders one frame with the shafts and
one without, alternating which goes first; prints the median of each and their ratio.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--glb", type=Path)
    ap.add_argument("--size", default="512x384")
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args(argv)
    from bench_glow import build_tree
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    tmp = tempfile.TemporaryDirectory()
    glb = args.glb or build_tree("paper", Path(tmp.name))
    w, h = (int(x) for x in args.size.split("x"))
    r = Renderer(load_scene(glb), RenderOptions(width=w, height=h, sun_elevation=20.0,
                                                sun_azimuth=200.0, time=1.0))
    cam = r.camera
    cam.azimuth = 20.0
    cam.elevation = math.degrees(math.asin((1.6 - cam.target[1]) / cam.distance))
    times = {True: [], False: []}
    for i in range(args.rounds + 2):
        for on in ((True, False) if i % 2 else (False, True)):
            r.set_options(light_shafts=on)
            r.render()                                 # the exposure pass of set_options
            t0 = time.perf_counter()
            r.render()                                 # waits: it reads the frame back
            if i >= 2:
                times[on].append(time.perf_counter() - t0)
    on, off = np.median(times[True]) * 1e3, np.median(times[False]) * 1e3
    print(f"{args.size}: with shafts {on:.1f} ms, without {off:.1f} ms, ratio {on / off:.3f} "
          f"(median of {args.rounds} interleaved frames each)")


if __name__ == "__main__":
    main()
