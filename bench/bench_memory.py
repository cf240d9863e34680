"""Memory of each stage against the size of the input: a long single branch at two sizes.

Run from the repository root::

    python bench/bench_memory.py [--quick]

One curved branch of R rings x S sides (a generator tube: the ring skeleton, R points;
and the same tube with both ends capped, which takes the geodesic skeleton), at
50 000 and 200 000 vertices (R x S = 200 x 250 and 400 x 500: 4x the vertices, 2x the
skeleton).  Every stage runs in-process (curve offsets on, AO at 8 rays, a 64-texel leaf
set, a 3-level LOD chain) and its peak of traced allocations (``tracemalloc``: numpy's
arrays included) is printed.  A stage whose memory is linear in the input grows about 4x;
a (vertices x skeleton) array grows 8x.  Writes ``bench/memory.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def long_branch(path: Path, rings: int, sides: int, capped: bool) -> int:
    """Write the branch as an OBJ; its vertex count."""
    t = np.linspace(0, 1, rings)
    c = np.stack([2.0 * t ** 2, 10 * t, np.zeros_like(t)], 1)
    tan = np.gradient(c, axis=0)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    u = np.cross(tan, [0, 0, 1.0])
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = np.cross(tan, u)
    r = 0.3 * (1 - 0.7 * t)
    a = 2 * np.pi * np.arange(sides) / sides
    v = (c[:, None] + r[:, None, None] * (np.cos(a)[None, :, None] * u[:, None]
                                          + np.sin(a)[None, :, None] * w[:, None])).reshape(-1, 3)
    i = np.arange(rings - 1)[:, None] * sides
    k = np.arange(sides)[None]
    a0, b0 = i + k, i + (k + 1) % sides
    f = [np.stack([a0, b0, b0 + sides], -1).reshape(-1, 3),
         np.stack([a0, b0 + sides, a0 + sides], -1).reshape(-1, 3)]
    if capped:
        n, k = len(v), np.arange(sides)
        v = np.concatenate([v, c[:1], c[-1:]])
        f += [np.stack([np.full(sides, n), (k + 1) % sides, k], 1),
              np.stack([np.full(sides, n + 1), (rings - 1) * sides + k,
                        (rings - 1) * sides + (k + 1) % sides], 1)]
    with open(path, "w") as fh:
        fh.write("o Trunk\n")
        np.savetxt(fh, v, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, np.concatenate(f) + 1, fmt="f %d %d %d")
    return len(v)


def stage_peaks(path: Path) -> dict:
    from vegbake.bake.stages import BakeOptions, ao_stage, bark_stage, leaf_stage
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.lod import LodOptions, lod_stage
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context()
    bake = BakeOptions(ao=True, hl2=True, leaf_size=64, ao_rays=8)
    steps = [("load", lambda t: load_tree(path, LoadOptions(), ctx)),
             ("hierarchy", lambda t: hierarchy(t, HierarchyOptions(), ctx)),
             ("wind", lambda t: wind(t, WindOptions(curve_offsets="on"), ctx)),
             ("leaf", lambda t: leaf_stage(t, bake, ctx)),
             ("bark", lambda t: bark_stage(t, bake, ctx)),
             ("ao", lambda t: ao_stage(t, bake, ctx)),
             ("lod", lambda t: lod_stage(t, LodOptions(levels=3), ctx)),
             ("export", lambda t: (write_glb_bytes(t), t)[1])]
    out, tree = {}, None
    tracemalloc.start()
    try:
        for name, fn in steps:
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            t0 = time.perf_counter()
            tree = fn(tree)
            out[name] = {"peak_mb": (tracemalloc.get_traced_memory()[1] - base) / 1e6,
                         "seconds": time.perf_counter() - t0}
    finally:
        tracemalloc.stop()
    out["skeleton_points"] = int(tree.branches.skeleton_s.shape[1])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the tube only")
    args = ap.parse_args()
    sizes = [(200, 250), (400, 500)]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for capped in ([False] if args.quick else [False, True]):
            for rings, sides in sizes:
                p = Path(tmp) / f"b{rings}_{sides}_{int(capped)}.obj"
                n = long_branch(p, rings, sides, capped)
                rec = {"capped": capped, "rings": rings, "sides": sides, "vertices": n,
                       "stages": stage_peaks(p)}
                results.append(rec)
                print(f"{'capped' if capped else 'tube':6s} {n:7d} vertices, skeleton "
                      f"{rec['stages']['skeleton_points']}: " + ", ".join(
                          f"{k} {v['peak_mb']:.0f} MB" for k, v in rec["stages"].items()
                          if isinstance(v, dict)), flush=True)
    for capped in sorted({r["capped"] for r in results}):
        small, big = [r for r in results if r["capped"] == capped]
        ratio = {k: big["stages"][k]["peak_mb"] / max(small["stages"][k]["peak_mb"], 1e-9)
                 for k in small["stages"] if isinstance(small["stages"][k], dict)
                 and small["stages"][k]["peak_mb"] > 1}
        print(f"{'capped' if capped else 'tube':6s} 4x the vertices: peak x " + ", ".join(
            f"{k} {v:.1f}" for k, v in ratio.items()))
    (ROOT / "bench" / "memory.json").write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
