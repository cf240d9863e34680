"""LOD chain of the ``paper`` preset: triangles, bytes and bake time against measured image
error per level (docs/lod.md), the chart ``docs/lod_chart.png`` and the strip
``docs/lod_strip.png`` (each level rendered at its switch distance).

    python bench/bench_lod.py [--preset paper] [--lods 4] [--screen-height 1080]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))


def level_bytes(doc: dict) -> list[int]:
    """Bytes of the buffer views each level's mesh references (indices + attributes)."""
    out = []
    for mesh in doc["meshes"]:
        views = set()
        for p in mesh["primitives"]:
            for a in list(p["attributes"].values()) + [p["indices"]]:
                views.add(doc["accessors"][a]["bufferView"])
        out.append(sum(doc["bufferViews"][v]["byteLength"] for v in views))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--lods", type=int, default=4)
    ap.add_argument("--screen-height", type=float, default=1080.0)
    ap.add_argument("--supersample", type=int, default=4)
    ap.add_argument("--out", type=Path, default=HERE / "lod.json")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs")
    ap.add_argument("--ratio", type=float, default=0.5,
                    help="the targeted chain's --lod-ratio (a fourth series)")
    ap.add_argument("--calibrate", type=float, nargs="*", default=[135.0, 60.0, 30.0, 15.0],
                    help="heights (px) at which the targeted chain's levels and LOD 0 one "
                         "frame (1/30 s) later are measured against LOD 0")
    args = ap.parse_args(argv)

    from PIL import Image

    from vegbake.bake.stages import BakeOptions
    from vegbake.cli.build import build_tree, export_tree
    from vegbake.examples import write_example
    from vegbake.lod import LodOptions, lod_stage
    from vegbake.pipeline import Context
    from vegbake.viewer.gltf import load_scene
    from vegbake.lod.measure import measure_levels

    sys.path.insert(0, str(ROOT / "tests"))
    from test_export import read_glb

    tmp = Path(tempfile.mkdtemp())
    obj = tmp / f"{args.preset}.obj"
    write_example(obj, preset=args.preset, seed=0)
    ctx = Context(verbosity=0)
    t0 = time.perf_counter()
    base = build_tree(obj, bake=BakeOptions(leaf_size=256, ao_rays=16), ctx=ctx)
    build_s = time.perf_counter() - t0
    settings = {"default": {}, "coarse": {"error_px": 0.1, "cell_px": 0.5},
                "twigs go, leaves stay": {"twig_leaves": "keep", "twig_px": 0.05},
                f"ratio {args.ratio:g}": {"ratio": args.ratio}}
    series, strips = {}, {}
    t0 = time.perf_counter()
    for name, extra in settings.items():
        tree = lod_stage(base, LodOptions(levels=args.lods, screen_height=args.screen_height,
                                          **extra), Context(verbosity=0))
        glb = tmp / f"{name}.glb"
        export_tree(tree, glb, "glb", Context(verbosity=0))
        doc, _ = read_glb(glb.read_bytes())
        nbytes = level_bytes(doc)
        measured = {m["level"]: m for m in measure_levels(load_scene(glb),
                                                          supersample=args.supersample,
                                                          images=name == "default")}
        strips[name] = measured
        rows = []
        for lv in tree.lods:
            m = measured.get(lv.index, {"rmse": 0.0, "delta_e_mean": 0.0, "delta_e_p95": 0.0,
                                         "tree_pixels": None})
            rows.append({"level": lv.index, "switch_height_px": lv.switch_height,
                         "triangles": lv.triangles, "bark_triangles": lv.trunk.n_faces,
                         "leaf_triangles": lv.leaves.n_faces if lv.leaves is not None else 0,
                         "leaves": int(len(lv.leaf_ids)), "branches": int(lv.branches_kept.sum()),
                         "bytes": nbytes[lv.index],
                         "bake_seconds": build_s if lv.index == 0 else lv.errors["seconds"],
                         "rmse_255": m["rmse"] * 255, "delta_e_mean": m["delta_e_mean"],
                         "delta_e_p95": m["delta_e_p95"], "tree_pixels": m["tree_pixels"],
                         "animated": lv.animated})
        o = LodOptions(**extra)
        series[name] = {"settings": {"error_px": o.error_px, "cell_px": o.cell_px,
                                     "twig_px": o.twig_px, "twig_leaves": o.twig_leaves,
                                     "ratio": o.ratio},
                        "file_bytes": glb.stat().st_size, "levels": rows}
        if o.ratio is not None:
            ratio_glb = glb
    measure_s = time.perf_counter() - t0
    calibration = calibrate(load_scene(ratio_glb), args.calibrate, args.supersample)
    report = {"preset": args.preset, "screen_height": args.screen_height,
              "supersample": args.supersample, "build_seconds": build_s,
              "measure_seconds": measure_s, "series": series, "calibration": calibration}
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    for name, ser in series.items():
        print(f"{name}: {ser['settings']}, file {ser['file_bytes']} bytes")
        print(f"{'level':>5} {'px':>7} {'triangles':>9} {'bytes':>10} {'bake s':>7} "
              f"{'RMSE x255':>9} {'dE00 mean':>9} {'dE00 p95':>8}")
        for r in ser["levels"]:
            print(f"{r['level']:>5} {r['switch_height_px']:>7.1f} {r['triangles']:>9} "
                  f"{r['bytes']:>10} {r['bake_seconds']:>7.2f} {r['rmse_255']:>9.2f} "
                  f"{r['delta_e_mean']:>9.3f} {r['delta_e_p95']:>8.3f}")
    print(f"calibration of the ratio {args.ratio:g} chain (RMSE x255 against LOD 0 at each "
          "height; 'lod0 +1/30 s': LOD 0 one frame later)")
    print(f"{'px':>6} " + " ".join(f"{c:>12}" for c in calibration[0]["rmse_255"]))
    for row in calibration:
        print(f"{row['pixels']:>6.0f} " + " ".join(f"{v:>12.2f}" for v in row["rmse_255"].values()))
    print(f"build {build_s:.1f} s, measure {measure_s:.1f} s")
    _chart(series, args.docs / "lod_chart.png", args.preset, calibration)
    _strip(strips["default"], args.docs / "lod_strip.png")
    return report


def calibrate(scene, heights, supersample, time_s=2.0, frame=1 / 30):
    """RMSE (x255) of every level of ``scene`` against LOD 0 at each height, and of LOD 0
    against itself one ``frame`` later (the change the wind alone makes), same exposure."""
    from vegbake.lod.measure import (_away, _downsample, compare_images, level_camera,
                                     share_exposure)
    from vegbake.viewer.gpu import get_device
    from vegbake.viewer.render import Renderer, RenderOptions

    device = get_device()
    out = []
    for px in heights:
        cam, side = level_camera(scene, float(px))
        big = side * supersample
        opts = RenderOptions(width=big, height=big, time=time_s, shadow_size=2048,
                             ground=False)
        r0 = Renderer(scene.level(0), opts, device=device)
        r0.render(camera=cam, time=time_s)
        ref = _downsample(r0.render(camera=cam, time=time_s), supersample)
        later = _downsample(r0.render(camera=cam, time=time_s + frame), supersample)
        rs = Renderer(_away(scene), opts, device=device)
        share_exposure(r0, rs)
        sky = _downsample(rs.render(camera=cam, time=time_s), supersample)
        row = {"lod0 +1/30 s": compare_images(ref, later, sky)["rmse"] * 255}
        for k in range(1, len(scene.lods)):
            r = Renderer(scene.level(k), opts, device=device)
            share_exposure(r0, r)
            img = _downsample(r.render(camera=cam, time=time_s), supersample)
            row[f"LOD {k}"] = compare_images(ref, img, sky)["rmse"] * 255
        out.append({"pixels": float(px), "rmse_255": row})
    return out


#: A level measured over fewer tree pixels than this is drawn as "not measurable".
MIN_TREE_PIXELS = 20


def _chart(series, path, preset, calibration=()):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, key, label in zip(axes, ("triangles", "bytes", "bake_seconds"),
                              ("triangles", "bytes of the level's mesh", "bake time (s)")):
        for name, ser in series.items():
            rows = [r for r in ser["levels"]
                    if r["tree_pixels"] is None or r["tree_pixels"] >= MIN_TREE_PIXELS]
            err = [r["rmse_255"] for r in rows]
            ys = [r[key] for r in rows]
            st = ser["settings"]
            ax.plot(err, ys, "o-", label=f"{name}: bark {st['error_px']:g} px, cell "
                                         f"{st['cell_px']:g} px, twig {st['twig_px']:g} px"
                                         + (f", ratio {st['ratio']:g}" if st.get("ratio")
                                            else ""))
            for r, x, y in zip(rows, err, ys):
                ax.annotate(f"{r['level']}", (x, y), textcoords="offset points", xytext=(3, 3),
                            fontsize=8)
        ax.axvline(2.0, color="r", lw=0.8, ls="--")
        ax.set_xlabel("RMSE vs LOD 0 at the switch distance (x 1/255)")
        ax.set_ylabel(label)
        if key != "bake_seconds":
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    ax = axes[3]
    if calibration:
        px = [c["pixels"] for c in calibration]
        for key in calibration[0]["rmse_255"]:
            ax.plot(px, [c["rmse_255"][key] for c in calibration], "o-", label=key)
        ax.axhline(2.0, color="r", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_xticks(px, [f"{p:g}" for p in px])
        ax.minorticks_off()
        ax.set_xlabel("tree height on screen (px)")
        ax.set_ylabel("RMSE vs LOD 0 (x 1/255)")
        ax.set_title("targeted chain against tree size", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(f"`{preset}` LOD chain: cost against measured image error per level "
                 "(numbers: LOD level; red: the 2/255 limit)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _strip(measured, path):
    from PIL import Image

    tiles = []
    for k in sorted(measured):
        level, lod0 = measured[k]["images"]
        tiles.append(np.concatenate([lod0, level], axis=0))
    hmax = max(t.shape[0] for t in tiles)
    pad = [np.pad(t, ((hmax - t.shape[0], 0), (0, 6), (0, 0)), constant_values=255) for t in tiles]
    Image.fromarray(np.concatenate(pad, axis=1)).save(path)


if __name__ == "__main__":
    main()
