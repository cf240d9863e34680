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
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from synthetic import long_branch  # noqa: E402  (tests/synthetic.py)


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
