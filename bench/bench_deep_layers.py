"""Frame time of the leaf-layer map per texel (deep opacity maps, docs/translucency.md §17),
of its full-resolution alpha test (§18) and of the first-leaf test (§22) against the
crown-wide slices: one renderer each, frames interleaved, the median of each.

    python bench/bench_deep_layers.py TREE.glb [--rounds 9] [--size 512x384]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

#: the renderers compared: the crown-wide slices as before §17, per texel with the implicit mip
#: level's alpha in the sun's passes (§17), per texel with the full-resolution alpha (§18), and
#: with the first-leaf test (§22, now; its first-leaf map 1024 texels, and 2048)
_BEFORE_22 = {"leaf_cover": False, "leaf_front_size": 1024}
VARIANTS = {"crown-wide": {"deep_layers": False, "layer_full_alpha": False, **_BEFORE_22},
            "per texel": {"deep_layers": True, "layer_full_alpha": False, **_BEFORE_22},
            "per texel, full alpha": {"deep_layers": True, "layer_full_alpha": True, **_BEFORE_22},
            "first-leaf test": {},
            "first-leaf test, 2048": {"leaf_front_size": 2048}}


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
    rs = {k: Renderer(scene, RenderOptions(width=w, height=h, **v)) for k, v in VARIANTS.items()}
    for r in rs.values():
        r.render()                                   # pipelines built, exposure measured
    names = list(rs)
    t = {k: [] for k in names}
    print("load", [round(x, 2) for x in os.getloadavg()], flush=True)
    for i in range(args.rounds):
        for k in names[i % len(names):] + names[:i % len(names)]:     # rotated each round
            t0 = time.perf_counter()
            rs[k].render()
            t[k].append(time.perf_counter() - t0)
    print("load", [round(x, 2) for x in os.getloadavg()])
    m = {k: 1000 * float(np.median(v)) for k, v in t.items()}
    base = m["crown-wide"]
    print(f"{args.glb}: " + ", ".join(f"{k} {v:.1f} ms ({v / base:.3f}x)" for k, v in m.items())
          + f" a frame (median of {args.rounds})")


if __name__ == "__main__":
    main()
