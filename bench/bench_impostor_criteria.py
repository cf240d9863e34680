"""The impostor's C1-C4 (#21, docs/lod.md "Impostor") at its switch heights, with the floors
the physics sets, for bake variants side by side in one run.

    python bench/bench_impostor_criteria.py [--tree paper] [--tree eztree:oak_large] \\
        [--heights 32 22.6 16 11.3 8] [--variant rest] [--variant wind] \\
        [--out bench/impostor_criteria.json] [--strip docs/impostor_strip.png]

Per tree (default bakes) and height (a 1080-pixel viewport, the crop about the tree, 4x
supersampled, azimuths 20 and 110 degrees, lod/measure.py ``measure_criteria``):

* the floors: LOD 0 at t against t + 1/30 s (the wind's own frame-to-frame change, C4's
  reference), and LOD 0 at rest against LOD 0 under the wind (what any rest-pose image starts
  from: C1-C4 of the rest pose as if it were a level);
* per variant (``--variant``, a name of :data:`VARIANTS`): the impostor baked that way,
  drawn as the file holds it by today's viewer, C1-C4 against LOD 0 under the wind, and its
  bake seconds ("before": the bake of commit ``--before``, a file without level gains).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))

from strips import write_strip  # noqa: E402

#: Bake variants: keyword arguments of ``bake_impostor``; "before" is the bake of
#: ``--before`` (a commit's lod/impostor.py, bench_impostor.py ``old_module``).
VARIANTS = {
    "before": {},
    "rest": {"wind_phases": 0},
    "wind": {},
    "wind_horizon": {"gain_views": "horizon"},
}


def rest_floor(scene, heights, *, time: float = 2.0, supersample: int = 4, viewport=1080.0):
    """LOD 0 at rest against LOD 0 under the wind: C1-C4 per height (worst azimuth)."""
    from vegbake.lod.measure import (AZIMUTHS, WIND_DT, compare_frames, level_camera,
                                     render_frame, share_exposure)
    from vegbake.viewer.render import Renderer, RenderOptions

    out = {}
    lod0 = scene.level(0)
    for h in heights:
        rows = []
        for az in AZIMUTHS:
            cam, side = level_camera(scene, h, azimuth=float(az), viewport=viewport)
            opts = RenderOptions(width=side * supersample, height=side * supersample, time=time,
                                 shadow_size=2048, ground=False)
            r0 = Renderer(lod0, opts)
            r0.render(camera=cam, time=time)
            f0 = render_frame(r0, cam, time, supersample)
            floor = compare_frames(f0, render_frame(r0, cam, time + WIND_DT, supersample), h)
            rs = Renderer(lod0, dataclasses.replace(opts, wind=False))
            share_exposure(r0, rs)
            m = compare_frames(f0, render_frame(rs, cam, time, supersample), h)
            m["c4"] = m["flip"] / max(floor["flip"], 1e-9)
            m["floor_flip"] = floor["flip"]
            rows.append(m)
        out[h] = {c: max(r[c] for r in rows) for c in ("c1", "c2", "c2_pixels", "c2_surface",
                                                       "c3", "c4", "flip", "floor_flip")}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--heights", type=float, nargs="*", default=[32.0, 22.6, 16.0, 11.3, 8.0])
    ap.add_argument("--variant", action="append", default=None)
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--no-rest-floor", action="store_true")
    ap.add_argument("--before", default="b8ec63d")
    ap.add_argument("--out", type=Path, default=HERE / "impostor_criteria.json")
    ap.add_argument("--strip", type=Path, default=None)
    args = ap.parse_args(argv)

    from bench_lod_criteria import _obj
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod.chain import share_levels
    from vegbake.lod.impostor import bake_impostor
    from vegbake.lod.measure import LIMITS, measure_criteria
    from vegbake.pipeline import Context
    from vegbake.run import build_tree
    from vegbake.viewer.gltf import load_scene

    tmp = Path(tempfile.mkdtemp())
    out = {"load": os.getloadavg(), "heights": args.heights, "limits": LIMITS, "trees": {}}
    strips = []
    for name in args.tree or ["paper"]:
        ctx = Context(verbosity=0)
        tree = build_tree(_obj(name, tmp), ctx=ctx)
        glb0 = write_glb_bytes(tree)
        (lod0,) = share_levels(tree, (), ctx)
        res = {"variants": {}}
        for vname in args.variant or ["before", "rest", "wind"]:
            kw = dict(VARIANTS[vname])
            if args.tile is not None:
                kw["tile"] = args.tile
            bake = bake_impostor
            if vname == "before":
                from bench_impostor import old_module

                bake = old_module(args.before).bake_impostor
            t0 = time.perf_counter()
            imp = bake(tree, glb0, **kw)
            bake_s = time.perf_counter() - t0
            placed = dataclasses.replace(lod0, switch_height=1080.0)
            glb = tmp / f"{name.replace(':', '_')}_{vname}.glb"
            glb.write_bytes(write_glb_bytes(tree.replace(
                lods=(placed,), meta={**tree.meta, "impostor": imp})))
            scene = load_scene(glb)
            rows = measure_criteria(scene, levels=[1], heights={1: args.heights},
                                    viewport=1080.0, images=args.strip is not None)
            res["variants"][vname] = {"bakeSeconds": bake_s, "tile": imp.tile, "rows": [
                {k: v for k, v in r.items() if k not in ("images", "per_azimuth")} for r in rows]}
            print(f"{name} {vname}: bake {bake_s:.1f} s, tile {imp.tile}", flush=True)
            for r in rows:
                print(f"  {r['pixels']:5.1f} px  C1 {r['c1']:.3f}  C2 {r['c2_pixels']:.2f}/"
                      f"{r['c2_surface']:.2f}  C3 {r['c3']:.3f}  C4 {r['c4']:.2f}"
                      f"  (floor FLIP {r['floor']['flip']:.3f})  {'pass' if r['pass'] else ''}",
                      flush=True)
                if args.strip is not None:
                    strips.append((f"{name} {vname} {r['pixels']:g}", r["images"]))
        if not args.no_rest_floor:
            res["rest_floor"] = rest_floor(load_scene(glb), args.heights)
            print(f"{name} floor, LOD 0 at rest against under the wind:")
            for h, m in res["rest_floor"].items():
                print(f"  {h:5.1f} px  C1 {m['c1']:.3f}  C2 {m['c2_pixels']:.2f}/"
                      f"{m['c2_surface']:.2f}  C3 {m['c3']:.3f}  C4 {m['c4']:.2f}", flush=True)
        out["trees"][name] = res
        out["load_after"] = os.getloadavg()
        args.out.write_text(json.dumps(out, indent=1) + "\n")     # after every tree
    if args.strip is not None and strips:
        write_strip(args.strip, strips, "(top LOD 0, bottom the impostor)")


if __name__ == "__main__":
    main()
