"""Frame time of the leaf-layer map per texel (deep opacity maps, docs/translucency.md §17)
against the crown-wide slices: one renderer each, frames interleaved, the median of each.

    python bench/bench_deep_layers.py TREE.glb [--rounds 9] [--size 512x384]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--size", default="512x384")
    args = ap.parse_args(argv)
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    w, h = (int(v) for v in args.size.lower().split("x"))
    scene = load_scene(args.glb)
    rs = {d: Renderer(scene, RenderOptions(width=w, height=h, deep_layers=d)) for d in (False, True)}
    for r in rs.values():
        r.render()                                   # pipelines built, exposure measured
    t = {False: [], True: []}
    print("load", [round(x, 2) for x in os.getloadavg()], flush=True)
    for i in range(args.rounds):
        for d in ((False, True) if i % 2 == 0 else (True, False)):
            t0 = time.perf_counter()
            rs[d].render()
            t[d].append(time.perf_counter() - t0)
    print("load", [round(x, 2) for x in os.getloadavg()])
    m = {d: 1000 * float(np.median(v)) for d, v in t.items()}
    print(f"{args.glb}: crown-wide slices {m[False]:.1f} ms, per texel {m[True]:.1f} ms a frame "
          f"(median of {args.rounds}), ratio {m[True] / m[False]:.3f}")


if __name__ == "__main__":
    main()
