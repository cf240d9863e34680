"""Issue #22's Cycles comparison: vegbake's viewer and Blender Cycles on the same tree, sun,
sky and camera (bench/glow_reference.py says what each gets), view by view.

    python bench/bench_glow_cycles.py [--tree paper|oak|ez:PRESET|FILE.glb ...]
        [--samples 32] [--size 256x192] [--out bench/glow_cycles.json] [--images DIR]
        [--option NAME=VALUE ...] [--cycles-cache DIR] [--sky-only] [--flat-leaves] [--build-arg ARG ...]
        [--supersample K [--centre]]

Views: backlit (sun 20 deg up behind the crown) and front-lit (behind the camera), each
with and without translucency, the camera at 1.6 m eye height (bench/bench_glow.py's
set-up).  Cycles renders each view twice (seeds 1, 2) at ``--samples`` each.  Printed per
tree and view: mean leaf luminance over the median sky luminance (the issue: within 25 %
of Cycles'), the top decile of leaf pixels over the sky, the translucency lift and its
colour's CIEDE2000 to Cycles' (within 5), the id images' agreement.  ``--option`` passes
viewer options (e.g. ``sky_transmission=1``) to vegbake's frames.  ``--cycles-cache DIR``
keeps each tree's Cycles frames in ``DIR/cycles_<tree>`` and renders them again only when what
Cycles is given changes (the sha256 of the exported scene.json and every array beside it), so
variants of vegbake's options are measured against the very same Cycles frames.
``--supersample K`` renders vegbake's frames at K x the size and measures them as Cycles' are
(each pixel its samples' mean, over the pixels at least 98 % one surface); with ``--centre`` (odd
K) each pixel is the one sample at its centre instead, a point sample as Cycles' pixels are
(docs/translucency.md §21).  Every run also prints leaf / sky over the same pixels in both.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import glow_reference as ref  # noqa: E402
from bench_glow import build_tree  # noqa: E402

CAMERA_AZIMUTH = 20.0
VIEWS = (("backlit", CAMERA_AZIMUTH + 180.0), ("front_lit", CAMERA_AZIMUTH))
#: what the comparison turns off in the viewer: what Cycles does not render
COMPARE_OPTIONS = {"bloom": 0.0, "light_shafts": False, "haze": 0.0, "sun_disc": False,
                   "wind": False}


def parse_options(pairs) -> dict:
    """``--option NAME=VALUE`` strings as RenderOptions keywords: 0/1/true/false/on/off as
    bools, digits as ints, anything else as a float."""
    options = {}
    for kv in pairs:
        k, v = kv.split("=", 1)
        options[k] = v.lower() in ("1", "true", "on") if v.lower() in (
            "0", "1", "true", "false", "on", "off") else int(v) if v.isdigit() else float(v)
    return options


@contextlib.contextmanager
def sky_only():
    """The sun's illuminance 0 in both renderers while the block runs (the viewer's
    ``sky.sun_color``, which the Cycles export reads too): the sky's light alone."""
    from vegbake.viewer import sky as skymodel

    sun_color = skymodel.sun_color
    skymodel.sun_color = lambda *a, **k: 0.0 * np.asarray(sun_color(*a, **k))
    try:
        yield
    finally:
        skymodel.sun_color = sun_color


def viewer(glb, size, sun_elevation=20.0, eye_height=1.6, **options):
    """The bench's renderer and camera (bench_glow.measure's set-up) with the comparison's
    options."""
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    scene = load_scene(glb)
    base = {"shadow_size": 1024, "layer_size": 512, "time": 0.0, **COMPARE_OPTIONS}
    r = Renderer(scene, RenderOptions(width=size[0], height=size[1], sun_elevation=sun_elevation,
                                      **{**base, **options}))
    cam = r.camera
    cam.azimuth = CAMERA_AZIMUTH
    cam.elevation = math.degrees(math.asin(np.clip((eye_height - cam.target[1]) / cam.distance,
                                                   -1, 1)))
    return scene, r


def compare(glb, folder: Path, *, size=(256, 192), samples=32, options=None,
            threads=2, bounces=8, views=VIEWS, sky_specular=True, normal_maps=True,
            supersample: int = 1, centre: bool = False) -> dict:
    """Every figure of the comparison for one tree (``glb``, or a ``(scene, renderer)``
    pair set up as :func:`viewer` does); frames are left in ``folder``.  With
    ``supersample`` k > 1 vegbake renders at k x ``size`` and its figures are taken as
    Cycles' are: each pixel its samples' mean, over the pixels at least 98 % one surface
    (:func:`glow_reference.pixel_integral`); with ``centre`` (odd k) each pixel is instead
    the one sample at its centre, as at 1 x but with textures k x finer (the mips' part)."""
    from vegbake.viewer import sky as skymodel

    ss = int(supersample)
    if centre and ss % 2 == 0:
        raise ValueError(f"the centre sample needs an odd supersample, not {ss}")
    if isinstance(glb, tuple):
        scene, r = glb
        size = r.options.width // ss, r.options.height // ss
    else:
        scene, r = viewer(glb, (size[0] * ss, size[1] * ss), **(options or {}))
    o = r.options
    spec_views, veg = [], {}
    for name, az in views:
        sun = skymodel.sun_direction(o.sun_elevation, az)
        for trans in (True, False):
            key = f"{name}_{'on' if trans else 'off'}"
            spec_views.append({"name": key, "sun": sun, "sun_rgb": skymodel.sun_color(sun, o.turbidity),
                          "turbidity": o.turbidity, "translucency": trans})
            r.set_options(sun_azimuth=az, translucency=trans)
            hdr = r.render(hdr=True)[..., :3].astype(np.float64)
            v = {"hdr": hdr, "ids": r.ids(), "stats": r.stats()}
            if ss > 1 and centre:
                v["hdr"], v["ids"] = hdr[ss // 2::ss, ss // 2::ss], v["ids"][ss // 2::ss, ss // 2::ss]
            elif ss > 1:
                v["hdr"], v["ids"], v["pure"] = ref.pixel_integral(hdr, v["ids"], ss)
            veg[key] = v
    spec = ref.export_scene(scene, r.camera, folder, size=size, views=spec_views, samples=samples,
                            threads=threads, bounces=bounces, specular=o.specular,
                            shadows=o.shadows, sky_specular=sky_specular, normal_maps=normal_maps)
    info = _cycles(folder, spec)
    ids = ref.cycles_ids(folder, size)
    pure = ref.cycles_ids(folder, size, pure=True)
    res = {"samples": samples, "bounces": bounces, "size": list(size), "supersample": ss,
           "centre_sample": bool(centre and ss > 1), "cycles_seconds": info["seconds"],
           "cycles_wall_seconds": info["wall_seconds"], "blender": info["version"],
           "cycles_cached": bool(info.get("cached", False)),
           "options": {k: v for k, v in (options or {}).items()}}
    frames = {}
    for v in spec_views:
        k = v["name"]
        a, b = (ref.read_frame(folder, f"{k}_{s}", size).astype(np.float64) for s in (1, 2))
        frames[k] = 0.5 * (a + b)
        cyc = ref.figures(a, pure, hdr2=b)
        cyc["leaf_pixels_pure"] = cyc["leaf_pixels"]
        cyc["leaf_pixels"] = int((ids == ref.LEAVES).sum())
        fig_ids = veg[k].get("pure", veg[k]["ids"])     # the pixels vegbake's figures use
        res[k] = {"vegbake": ref.figures(veg[k]["hdr"], fig_ids),
                  "cycles": cyc,
                  "ids_agree": float(np.mean(veg[k]["ids"] == ids)),
                  # the same pixels in both: leaf where vegbake's figure ids and Cycles'
                  # wholly-leaf ids agree, sky where both are sky
                  "common": _common(veg[k]["hdr"], fig_ids, a, b, pure),
                  "vegbake_exposure": list(veg[k]["stats"])}
    for name, _ in views:
        on, off = res[f"{name}_on"], res[f"{name}_off"]
        row = {}
        for who in ("vegbake", "cycles"):
            row[who] = {"lift": on[who]["leaf_mean"] / off[who]["leaf_mean"],
                        "lift_rgb": (np.subtract(on[who]["leaf_rgb"], off[who]["leaf_rgb"])).tolist()}
        row["lift_delta_e00"] = ref.delta_e00(row["vegbake"]["lift_rgb"], row["cycles"]["lift_rgb"])
        row["leaf_over_sky_vs_cycles"] = on["vegbake"]["leaf_over_sky"] / on["cycles"]["leaf_over_sky"]
        row["common_leaf_over_sky_vs_cycles"] = (on["common"]["vegbake"]["leaf_over_sky"]
                                                 / on["common"]["cycles"]["leaf_over_sky"])
        row["top10_over_sky_vs_cycles"] = (on["vegbake"]["top10_over_sky"]
                                           / on["cycles"]["top10_over_sky"])
        res[name] = row
    res["_frames"] = {"vegbake": {k: veg[k] for k in veg}, "cycles": frames, "cycles_ids": ids,
                      "cycles_figure_ids": pure}
    return res


def _common(veg_hdr, veg_ids, cyc_a, cyc_b, cyc_pure) -> dict:
    """Both renderers' figures over the same pixels: leaf where vegbake's ids and Cycles'
    wholly-leaf ids are leaf, sky where both are sky (each renderer's own leaf set differs at
    the leaves' edges)."""
    ids = np.full(veg_ids.shape, ref.MIXED, np.uint8)
    for s in (ref.LEAVES, ref.SKY):
        ids[(veg_ids == s) & (cyc_pure == s)] = s
    return {"vegbake": ref.figures(veg_hdr, ids), "cycles": ref.figures(cyc_a, ids, hdr2=cyc_b)}


def _scene_digest(folder: Path, spec: dict) -> str:
    """sha256 over ``folder/scene.json`` and every raw array it names (what Cycles is given)."""
    h = hashlib.sha256((folder / "scene.json").read_bytes())
    names = [t["file"] for t in spec["textures"].values()]
    names += [o[k] for o in spec["objects"] for k in ("positions", "faces", "uvs", "normals")
              if o.get(k)]
    names += [v["sky"]["file"] for v in spec["views"]]
    for n in sorted(set(names)):
        h.update(n.encode())
        h.update((folder / n).read_bytes())
    return h.hexdigest()


def _cycles(folder: Path, spec: dict) -> dict:
    """Blender's frames for the exported scene in ``folder``: rendered, or kept from an earlier
    run when ``folder/cycles.sha256`` says that run was given the same scene."""
    digest = _scene_digest(folder, spec)
    stamp, info = folder / "cycles.sha256", folder / "info.json"
    if stamp.exists() and info.exists() and stamp.read_text().strip() == digest:
        kept = json.loads(info.read_text())
        kept["wall_seconds"], kept["cached"] = kept.get("wall_seconds", 0.0), True
        return kept
    stamp.unlink(missing_ok=True)
    out = ref.run_blender(folder)
    info.write_text(json.dumps(out))
    stamp.write_text(digest + "\n")
    return out


def side_by_side(res, path: Path):
    """Rows: backlit on/off, front-lit on/off; columns: vegbake | Cycles, both tone-mapped at
    vegbake's exposure of that frame (post.wgsl's operator)."""
    from PIL import Image

    rows = []
    for k in ("backlit_on", "backlit_off", "front_lit_on", "front_lit_off"):
        v = res["_frames"]["vegbake"][k]
        lbar, lmax = v["stats"]
        a = ref.tone_map(v["hdr"], lbar, lmax)
        b = ref.tone_map(res["_frames"]["cycles"][k], lbar, lmax)
        gap = np.full((a.shape[0], 4, 3), 255, np.uint8)
        rows.append(np.concatenate([a, gap, b], axis=1))
        rows.append(np.full((4, rows[-1].shape[1], 3), 255, np.uint8))
    Image.fromarray(np.concatenate(rows[:-1], axis=0)).save(path)


def report(tree, res):
    for name, _ in VIEWS:
        on, off, row = res[f"{name}_on"], res[f"{name}_off"], res[name]
        for who in ("vegbake", "cycles"):
            f, g = on[who], row[who]
            print(f"{tree:10s} {name:9s} {who:7s} leaf px {f['leaf_pixels']:5d}  leaf/sky "
                  f"{f['leaf_over_sky']:.3f}  top10/sky {f['top10_over_sky']:.3f}  sky "
                  f"{f['sky_median']:.2f}  lift {g['lift']:.3f} rgb {np.round(g['lift_rgb'], 3)}"
                  f"  off leaf/sky {off[who]['leaf_over_sky']:.3f}")
        print(f"{tree:10s} {name:9s} vegbake/cycles: leaf/sky {row['leaf_over_sky_vs_cycles']:.3f}"
              f"  top10/sky {row['top10_over_sky_vs_cycles']:.3f}  lift dE00 "
              f"{row['lift_delta_e00']:.2f}  ids agree {on['ids_agree']:.3f}  same pixels: "
              f"leaf/sky {row['common_leaf_over_sky_vs_cycles']:.3f} "
              f"({on['common']['vegbake']['leaf_pixels']} px)")
        if name == "front_lit":
            # the "front-lit change < 10 %": mean leaf luminance, translucency on / off - 1
            print(f"{tree:10s} front-lit change (mean leaf Y, translucency on / off - 1): vegbake "
                  f"{100 * (row['vegbake']['lift'] - 1):+.1f} %  Cycles "
                  f"{100 * (row['cycles']['lift'] - 1):+.1f} %")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--bounces", type=int, default=8, help="Cycles' light bounces")
    ap.add_argument("--size", default="256x192")
    ap.add_argument("--out", type=Path, default=HERE / "glow_cycles.json")
    ap.add_argument("--images", type=Path, default=None)
    ap.add_argument("--option", action="append", default=[])
    ap.add_argument("--cycles-cache", type=Path, default=None,
                    help="keep Cycles' frames here, re-rendered only when its scene changes")
    ap.add_argument("--sky-only", action="store_true",
                    help="the sun's illuminance 0 in both renderers: the sky's light alone (the "
                         "sun's part is a run without it less this one)")
    ap.add_argument("--build-arg", action="append", default=[],
                    help="one more `vegbake build` argument for the bench's trees (e.g. --ao-rays=64; repeat for more)")
    ap.add_argument("--supersample", type=int, default=1,
                    help="vegbake's frames at K x --size, each pixel its K x K samples' mean, "
                         "measured over the pixels 98 %% one surface (as Cycles' are)")
    ap.add_argument("--centre", action="store_true",
                    help="with an odd --supersample K: each pixel the one sample at its centre "
                         "(textures K x finer, the same point sampling)")
    ap.add_argument("--flat-leaves", action="store_true",
                    help="Cycles' leaves without their normal maps (the harness before §18's fix)")
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    options = parse_options(args.option)
    tmp = tempfile.TemporaryDirectory()
    out = {"load_average": list(os.getloadavg())}
    with sky_only() if args.sky_only else contextlib.nullcontext():
        for t in args.tree or ["paper", "oak"]:
            glb = build_tree(t, Path(tmp.name), tuple(args.build_arg))
            folder = (args.cycles_cache or Path(tmp.name)) / f"cycles_{glb.stem}"
            res = compare(glb, folder, size=size,
                          samples=args.samples, options=options, bounces=args.bounces,
                          normal_maps=not args.flat_leaves, supersample=args.supersample,
                          centre=args.centre)
            report(glb.stem, res)
            if args.images is not None:
                args.images.mkdir(parents=True, exist_ok=True)
                side_by_side(res, args.images / f"cycles_{glb.stem}.png")
            res.pop("_frames")
            out[glb.stem] = res
            print(f"{glb.stem}: Cycles {res['cycles_wall_seconds']:.0f} s for "
                  f"{len(res['cycles_seconds'])} renders", flush=True)
            args.out.write_text(json.dumps(out, indent=1) + "\n")   # after each tree
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
