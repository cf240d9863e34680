"""The impostor's C1-C4 (#21, docs/lod.md "Impostor") at its switch heights, with the floors
the physics sets, for bake variants side by side in one run.

    python bench/bench_impostor_criteria.py [--tree paper] [--tree eztree:oak_large] \\
        [--heights 32 22.6 16 11.3 8] [--variant rest] [--variant wind] [--dither-shifts 8] \\
        [--out bench/impostor_criteria.json] [--strip docs/impostor_strip.png]

Per tree (default bakes) and height (a 1080-pixel viewport, the crop about the tree, 4x
supersampled, azimuths 20 and 110 degrees, lod/measure.py ``measure_criteria``):

* the floors: LOD 0 at t against t + 1/30 s (the wind's own frame-to-frame change, C4's
  reference), and LOD 0 at rest against LOD 0 under the wind (what any rest-pose image starts
  from: C1-C4 of the rest pose as if it were a level);
* per variant (``--variant``, a name of :data:`VARIANTS`): the impostor baked that way,
  drawn as the file holds it by today's viewer, C1-C4 against LOD 0 under the wind, and its
  bake seconds ("before": the bake of commit ``--before``, a file without level gains);
* ``--variant noise``: the default bake drawn with the alpha-test noise instead of the
  alpha to coverage over the frame's 4 x 4 resolve block (``RenderOptions.resolve``, which
  ``measure_criteria`` sets to its supersampling);
* ``--dither-shifts K``: the same impostor again with its coverage's alpha-test noise
  (impostor.wgsl ``ign``) shifted by the first K of :data:`SHIFTS` whole pixels of the
  supersampled frame, the file and the cameras unchanged: how much of C1-C4 is where the
  noise falls (``ditherShifts``: per height, the rows of each shift and how many pass).
"""

from __future__ import annotations

import argparse
import contextlib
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
    "pooled": {"view_gains": False},
    "phase_texels": {"phase_views": None, "wind_phases": 8},
    "parallax2": {},
    "subgrid": {"subset": "subgrid"},
    "views16": {"views": 16},
    "views16_subgrid": {"views": 16, "subset": "subgrid"},
    # the grid before this round's default (16 x 16 on a sub-grid, lod/impostor.py VIEWS)
    "views12": {"views": 12, "subset": "spread"},
    "views20_subgrid": {"views": 20, "subset": "subgrid"},
    "views24_subgrid": {"views": 24, "subset": "subgrid"},
    # the 20 x 20 bake drawn with 0 / 2 parallax steps (DRAW)
    "views20_parallax0": {"views": 20, "subset": "subgrid"},
    "views20_parallax2": {"views": 20, "subset": "subgrid"},
    # the default bake written swaying whatever its sway at the heights measured (the chain
    # writes it static where that sway is under half a pixel, STATIC_PX)
    "wind_sway": {},
    # the default bake drawn with the alpha-test noise in the criteria's frames too (the
    # draw before RenderOptions.resolve: no alpha to coverage over the 4 x 4 block)
    "noise": {},
}
#: Variants written swaying at every height.
SWAY = {"wind_sway"}
#: Draw variants: ImpostorDraw attributes while the variant is measured (the bake as "wind").
DRAW = {"parallax2": {"parallax": 2}, "views20_parallax0": {"parallax": 0},
        "views20_parallax2": {"parallax": 2}, "noise": {"coverage_block": 1}}
#: Whole-pixel offsets of the impostor's alpha-test noise (``--dither-shifts``); (0, 0) is the
#: shader as shipped.
SHIFTS = ((0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2), (2, 1), (1, 2))
#: The alpha test in impostor.wgsl whose noise the shifts move.
IGN_CALL = "ign(in.clip.xy)"


@contextlib.contextmanager
def shifted_noise(dx: int, dy: int):
    """New impostor pipelines read impostor.wgsl with its alpha-test noise looked up
    ``(dx, dy)`` pixels away while this is open (the ``shaders`` module vegbake/viewer/impostor.py
    loads it through is swapped for one whose ``load`` rewrites :data:`IGN_CALL`)."""
    import types

    from vegbake import shaders
    from vegbake.viewer import impostor as draw

    def load(name, *a, **kw):
        text = shaders.load(name, *a, **kw)
        if name == "impostor.wgsl":
            if text.count(IGN_CALL) != 1:
                raise SystemExit(f"impostor.wgsl: {IGN_CALL!r} not found exactly once")
            text = text.replace(IGN_CALL, f"ign(in.clip.xy + vec2<f32>({dx:d}.0, {dy:d}.0))")
        return text

    draw.shaders = types.SimpleNamespace(load=load)
    try:
        yield
    finally:
        draw.shaders = shaders


def _lod0_under_wind(scene, heights, *, time: float, supersample: int, viewport):
    """For each height and azimuth, LOD 0 under the wind at ``time`` as the criteria see it:
    yields ``(h, az, cam, opts, r0, f0, floor_flip)``, ``floor_flip`` the wind's own mean
    FLIP from ``time`` to ``time + WIND_DT`` (C4's denominator)."""
    from vegbake.lod.measure import AZIMUTHS, WIND_DT, compare_frames, level_camera, render_frame
    from vegbake.viewer.render import Renderer, RenderOptions

    lod0 = scene.level(0)
    for h in heights:
        for az in AZIMUTHS:
            cam, side = level_camera(scene, h, azimuth=float(az), viewport=viewport)
            opts = RenderOptions(width=side * supersample, height=side * supersample, time=time,
                                 shadow_size=2048, ground=False)
            r0 = Renderer(lod0, opts)
            r0.render(camera=cam, time=time)
            f0 = render_frame(r0, cam, time, supersample)
            floor = compare_frames(f0, render_frame(r0, cam, time + WIND_DT, supersample), h)
            yield h, az, cam, opts, r0, f0, floor["flip"]


def rest_floor(scene, heights, *, time: float = 2.0, supersample: int = 4, viewport=1080.0):
    """LOD 0 at rest against LOD 0 under the wind: C1-C4 per height (worst azimuth)."""
    from vegbake.lod.measure import compare_frames, render_frame, share_exposure
    from vegbake.viewer.render import Renderer

    rows: dict = {}
    for h, _, cam, opts, r0, f0, fl in _lod0_under_wind(scene, heights, time=time,
                                                        supersample=supersample, viewport=viewport):
        rs = Renderer(scene.level(0), dataclasses.replace(opts, wind=False))
        share_exposure(r0, rs)
        m = compare_frames(f0, render_frame(rs, cam, time, supersample), h)
        m["c4"] = m["flip"] / max(fl, 1e-9)
        m["floor_flip"] = fl
        rows.setdefault(h, []).append(m)
    return {h: {c: max(r[c] for r in rs_) for c in ("c1", "c2", "c2_pixels", "c2_surface",
                                                    "c3", "c4", "flip", "floor_flip")}
            for h, rs_ in rows.items()}


def motion_floors(scene, heights, *, time: float = 2.0, supersample: int = 4,
                  viewport=1080.0, degrees=(1.5, 3.0, 6.0), later=(1.0, 3.0), frames: int = 8):
    """What no image of LOD 0 that does not move its leaves can beat, per height (worst
    azimuth): C1, C2 (the worse of pixels and surface), C3 and C4 of LOD 0 under the wind at ``time`` against (a) itself ``later``
    seconds on, (b) the mean of ``frames`` frames spread over 10 s (the best static image:
    the per-pixel mean over the wind), and, wind off, LOD 0 at rest against itself seen
    ``degrees`` further round in azimuth (the impostor's views are up to half a grid step
    from any camera)."""
    import numpy as np

    from vegbake.bake.optics import linear_to_srgb, srgb_to_linear
    from vegbake.lod.measure import Frame, compare_frames, render_frame
    from vegbake.viewer.render import Renderer

    rows: dict = {}
    for h, az, cam, opts, r0, f0, fl in _lod0_under_wind(scene, heights, time=time,
                                                         supersample=supersample, viewport=viewport):
        m = {}
        for dt in later:
            c = compare_frames(f0, render_frame(r0, cam, time + dt, supersample), h)
            m[f"later_{dt:g}s"] = (c["c1"], c["c2"], c["c3"], c["flip"] / max(fl, 1e-9))
        fs = [render_frame(r0, cam, time + 0.37 + 10.0 * (k + 0.5) / frames, supersample)
              for k in range(frames)]
        lin = np.mean([srgb_to_linear(f.srgb) for f in fs], axis=0)
        mean = Frame(srgb=np.round(linear_to_srgb(lin) * 255) / 255,
                     alpha=np.mean([f.alpha for f in fs], axis=0),
                     surface=np.mean([f.surface for f in fs], axis=0))
        c = compare_frames(f0, mean, h)
        m["mean"] = (c["c1"], c["c2"], c["c3"], c["flip"] / max(fl, 1e-9))
        rs = Renderer(scene.level(0), dataclasses.replace(opts, wind=False))
        rs.render(camera=cam, time=time)
        g0 = render_frame(rs, cam, time, supersample)
        for deg in degrees:
            c = compare_frames(g0, render_frame(rs, dataclasses.replace(
                cam, azimuth=float(az) + deg), time, supersample), h)
            m[f"turned_{deg:g}deg"] = (c["c1"], c["c2"], c["c3"], c["flip"] / max(fl, 1e-9))
        rows.setdefault(h, []).append(m)
    return {h: {k: {c: max(r[k][i] for r in rs_) for i, c in enumerate(("c1", "c2", "c3", "c4"))}
                for k in rs_[0]} for h, rs_ in rows.items()}


def dither_rows(scene, heights, shifts, measure_criteria) -> dict:
    """Per height, the impostor (level 1 of ``scene``) measured with its alpha-test noise
    shifted by each of ``shifts``: ``{h: {"shifts", "rows" (C1-C4, pass), "passes"}}``."""
    out: dict = {}
    for dx, dy in shifts:
        with shifted_noise(dx, dy):
            rows = measure_criteria(scene, levels=[1], heights={1: heights}, viewport=1080.0)
        for r in rows:
            d = out.setdefault(float(r["pixels"]), {"shifts": [], "rows": [], "passes": 0})
            d["shifts"].append([dx, dy])
            d["rows"].append({c: float(r[c]) for c in ("c1", "c2", "c2_pixels", "c2_surface",
                                                       "c3", "c4")} | {"pass": bool(r["pass"])})
            d["passes"] += int(bool(r["pass"]))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--heights", type=float, nargs="*", default=[32.0, 22.6, 16.0, 11.3, 8.0])
    ap.add_argument("--variant", action="append", default=None)
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--no-rest-floor", action="store_true")
    ap.add_argument("--motion-floors", action="store_true",
                    help="also the floors of motion_floors (LOD 0 later, its mean, turned)")
    ap.add_argument("--dither-shifts", type=int, default=0,
                    help="also measure each variant with its alpha-test noise shifted by the "
                         "first K of SHIFTS (whole pixels)")
    ap.add_argument("--before", default="b8ec63d")
    ap.add_argument("--out", type=Path, default=HERE / "impostor_criteria.json")
    ap.add_argument("--strip", type=Path, default=None)
    args = ap.parse_args(argv)
    if not 0 <= args.dither_shifts <= len(SHIFTS):
        ap.error(f"--dither-shifts: 0 to {len(SHIFTS)}")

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
        baked = {}
        for vname in args.variant or ["before", "rest", "wind"]:
            kw = dict(VARIANTS[vname])
            if args.tile is not None:
                kw["tile"] = args.tile
            bake = bake_impostor
            if vname == "before":
                from bench_impostor import old_module

                bake = old_module(args.before).bake_impostor
            key = repr(sorted((k, v) for k, v in kw.items() if k != "view_gains")) + vname * (
                vname == "before")
            if key not in baked:
                t0 = time.perf_counter()
                baked[key] = (bake(tree, glb0, **{k: v for k, v in kw.items()
                                                  if k != "view_gains"}),
                              time.perf_counter() - t0)
            imp, bake_s = baked[key]
            if not kw.get("view_gains", True):
                # the same bake without its per-view gains (the pooled gains alone)
                imp = type(imp)(**{**imp.__dict__, "view_gain": None})
            # drawn from the largest height measured, as the chain would draw it from there:
            # it sways where its sway there is half a pixel or more (a bake's default switch
            # height, 16 px, wrote paper's impostor static, the chain's from 32 px sways)
            top = float(max(args.heights))
            if vname in SWAY:       # a switch height where its sway is over half a pixel
                top = max(top, 2.0 * imp.height / max(imp.sway_m, 1e-9))
            imp = type(imp)(**{**imp.__dict__, "switch_height": top})
            placed = dataclasses.replace(lod0, switch_height=1080.0)
            glb = tmp / f"{name.replace(':', '_')}_{vname}.glb"
            glb.write_bytes(write_glb_bytes(tree.replace(
                lods=(placed,), meta={**tree.meta, "impostor": imp})))
            scene = load_scene(glb)
            from test_export import read_glb

            doc, _ = read_glb(glb.read_bytes())
            atlas_bytes = sum(doc["bufferViews"][im["bufferView"]]["byteLength"]
                              for im in doc.get("images", [])
                              if str(im.get("name", "")).startswith("impostor"))
            from vegbake.viewer.impostor import ImpostorDraw

            saved = {k: getattr(ImpostorDraw, k) for k in DRAW.get(vname, {})}
            for k, v in DRAW.get(vname, {}).items():
                setattr(ImpostorDraw, k, v)
            try:
                rows = measure_criteria(scene, levels=[1], heights={1: args.heights},
                                        viewport=1080.0, images=args.strip is not None)
                shifted = dither_rows(scene, args.heights, SHIFTS[: args.dither_shifts],
                                      measure_criteria) if args.dither_shifts else None
            finally:
                for k, v in saved.items():
                    setattr(ImpostorDraw, k, v)
            res["variants"][vname] = {"bakeSeconds": bake_s, "tile": imp.tile,
                                      "views": imp.views, "atlasBytes": atlas_bytes,
                                      "sways": bool(imp.sways), "rows": [
                {k: v for k, v in r.items() if k not in ("images", "per_azimuth")} for r in rows]}
            if shifted is not None:
                res["variants"][vname]["ditherShifts"] = shifted
            print(f"{name} {vname}: bake {bake_s:.1f} s, {imp.views} x {imp.views} views of "
                  f"{imp.tile} texels, atlases {atlas_bytes} bytes, "
                  f"{'swaying' if imp.sways else 'static'}", flush=True)
            for h, d in res["variants"][vname].get("ditherShifts", {}).items():
                print(f"  {h:5.1f} px, noise shifted by {d['shifts']}: C1 "
                      + " ".join(f"{r['c1']:.3f}" for r in d["rows"]) + "  C2 "
                      + " ".join(f"{r['c2']:.2f}" for r in d["rows"]) + "  C3 "
                      + " ".join(f"{r['c3']:.3f}" for r in d["rows"]) + "  C4 "
                      + " ".join(f"{r['c4']:.2f}" for r in d["rows"])
                      + f"  pass {d['passes']} of {len(d['rows'])}", flush=True)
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
        if args.motion_floors:
            res["motion_floors"] = motion_floors(load_scene(glb), args.heights)
            print(f"{name} floors (C1 / C2 / C3 / C4 of LOD 0 against LOD 0 later, its mean "
                  "over the wind, turned):")
            for h, m in res["motion_floors"].items():
                print(f"  {h:5.1f} px  " + "  ".join(
                    f"{k} {v['c1']:.3f}/{v['c2']:.2f}/{v['c3']:.3f}/{v['c4']:.2f}"
                    for k, v in m.items()), flush=True)
        out["trees"][name] = res
        out["load_after"] = os.getloadavg()
        args.out.write_text(json.dumps(out, indent=1) + "\n")     # after every tree
    if args.strip is not None and strips:
        write_strip(args.strip, strips, "(top LOD 0, bottom the impostor)")


if __name__ == "__main__":
    main()
