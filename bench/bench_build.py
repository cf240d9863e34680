"""Benchmark of the build (load, segment, hierarchy, wind, export) on the `paper` preset.

Prints figures and writes bench/build.json and bench/build.md:
* each stage's time, against trimesh loading the same OBJ, measured in the same run;
* peak memory (max RSS of a fresh process running the whole build);
* a 4-point scaling series (1-4 copies of the tree side by side: triangles vs seconds).

Run: python bench/bench_build.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, resource, sys, time
from vegbake.bake.stages import BakeOptions
from vegbake.cli.build import build_tree, export_tree
from vegbake.pipeline import Context
ctx = Context(verbosity=0)
bakes = len(sys.argv) > 3 and sys.argv[3] == "bakes"
t0 = time.perf_counter()
tree = build_tree(sys.argv[1], bake=BakeOptions() if bakes else BakeOptions(ao=False, hl2=False), ctx=ctx)
export_tree(tree, __import__('pathlib').Path(sys.argv[2]), 'glb', ctx)
total = time.perf_counter() - t0
compact = sys.argv[2] + ".compact.glb"
export_tree(tree, __import__('pathlib').Path(compact), 'glb', Context(verbosity=0), compact=True)
print(json.dumps({"total": total, "times": ctx.times, "counts": ctx.counts,
                  "bytes": __import__('os').path.getsize(sys.argv[2]),
                  "bytes_compact": __import__('os').path.getsize(compact),
                  "triangles": int(tree.trunk.n_faces + (tree.leaves.n_faces if tree.leaves is not None else 0)),
                  "max_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""

TRIMESH = r"""
import sys, time, trimesh
t0 = time.perf_counter(); trimesh.load(sys.argv[1], process=False); a = time.perf_counter() - t0
t0 = time.perf_counter(); trimesh.load(sys.argv[1]); b = time.perf_counter() - t0
print(a, b)
"""


def replicate_obj(src: Path, dst: Path, copies: int, spacing: float) -> None:
    """Write ``copies`` of the tree in ``src`` side by side along X (objects merged by name)."""
    text = src.read_text()
    if copies == 1:
        dst.write_text(text)
        return
    lines = text.splitlines()
    v = [i for i, ln in enumerate(lines) if ln.startswith("v ")]
    nv = len(v)
    nvt = sum(ln.startswith("vt ") for ln in lines)
    nvn = sum(ln.startswith("vn ") for ln in lines)
    out = []
    for c in range(copies):
        for ln in lines:
            if ln.startswith("v "):
                x, y, z = map(float, ln.split()[1:4])
                out.append(f"v {x + c * spacing:.6f} {y:.6f} {z:.6f}")
            elif ln.startswith("f "):
                parts = []
                for tok in ln.split()[1:]:
                    i = [int(t) if t else 0 for t in tok.split("/")]
                    offs = (nv, nvt, nvn)
                    parts.append("/".join(str(k + c * offs[j]) if k else "" for j, k in enumerate(i)))
                out.append("f " + " ".join(parts))
            elif ln.startswith("mtllib") and c > 0:
                continue
            else:
                out.append(ln)
    dst.write_text("\n".join(out) + "\n")


def run_child(code: str, *args) -> str:
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], check=True,
                          capture_output=True, text=True).stdout


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best taken)")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--full-runs", type=int, default=3,
                    help="runs of the whole default build (bakes on); every run is reported")
    args = ap.parse_args(argv)
    from vegbake.examples import write_example

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        obj, _ = write_example(tmp / "paper.obj", args.preset, 0)
        runs, tm = [], []
        for _ in range(args.repeat):
            tm.append([float(x) for x in run_child(TRIMESH, obj).split()])
            runs.append(json.loads(run_child(CHILD, obj, tmp / "out.glb")))
        best = min(runs, key=lambda r: r["total"])
        # default bakes: every run reported, the median one in full_build
        fulls = [json.loads(run_child(CHILD, obj, tmp / "full.glb", "bakes")) for _ in range(max(1, args.full_runs))]
        full = sorted(fulls, key=lambda r: r["total"])[(len(fulls) - 1) // 2]
        tri_nop = min(t[0] for t in tm)
        tri_def = min(t[1] for t in tm)
        # scaling series
        ext = 12.0
        series = []
        for k in (1, 2, 3, 4):
            f = tmp / f"copies{k}.obj"
            replicate_obj(obj, f, k, ext)
            r = min((json.loads(run_child(CHILD, f, tmp / f"c{k}.glb")) for _ in range(2)),
                    key=lambda r: r["total"])
            series.append({"copies": k, "triangles": r["triangles"], "seconds": r["total"],
                           "max_rss_bytes": r["max_rss_bytes"]})
    tris = np.array([s["triangles"] for s in series], float)
    secs = np.array([s["seconds"] for s in series])
    slope, icpt = np.polyfit(tris, secs, 1)
    pred = slope * tris + icpt
    r2 = 1 - ((secs - pred) ** 2).sum() / ((secs - secs.mean()) ** 2).sum()
    loglog = float(np.polyfit(np.log(tris), np.log(secs), 1)[0])
    # the bakes (leaf/HL2, AO) are off here: the target is the wind-data path
    stages = {k: best["times"][k] for k in ("load", "hierarchy", "wind", "bark", "export")
              if k in best["times"]}
    result = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "preset": args.preset, "counts": best["counts"], "triangles": best["triangles"],
        "build_seconds": best["total"], "stage_seconds": stages,
        "trimesh_load_seconds": {"process_false": tri_nop, "default": tri_def},
        "ratio_build_to_trimesh_load": best["total"] / tri_nop,
        "ratio_build_to_trimesh_default_load": best["total"] / tri_def,
        # every repeat, each a fresh trimesh process then a fresh build process
        "runs": [{"build_seconds": r["total"], "trimesh_load_seconds": t[0],
                  "ratio": r["total"] / t[0]} for r, t in zip(runs, tm)],
        "peak_rss_bytes": best["max_rss_bytes"],
        "glb_bytes": best["bytes"],
        "glb_bytes_compact": best["bytes_compact"],
        "full_build": {"seconds": full["total"], "stage_seconds": full["times"],
                       "glb_bytes": full["bytes"], "glb_bytes_compact": full["bytes_compact"], "max_rss_bytes": full["max_rss_bytes"],
                       "ao_rays_per_second": full["counts"].get("ao_rays_per_second"),
                       "ao_rays_per_point": full["counts"].get("ao_rays_per_point"),
                       "runs": [{"seconds": r["total"], "ao_seconds": r["times"].get("ao"),
                                 "leaf_seconds": r["times"].get("leaf")} for r in fulls]},
        "scaling": {"series": series, "seconds_per_million_triangles": slope * 1e6,
                    "intercept_seconds": icpt, "r2_linear": r2, "loglog_exponent": loglog},
        "paper_preprocessing_seconds": 600,
    }
    (HERE / "build.json").write_text(json.dumps(result, indent=2) + "\n")
    md = markdown(result)
    (HERE / "build.md").write_text(md)
    print(md)


def markdown(result: dict) -> str:
    """The bench table of a ``build.json`` result."""
    stages, total = result["stage_seconds"], result["build_seconds"]
    tri = result["trimesh_load_seconds"]
    sc = result["scaling"]
    md = ["| stage (paper preset, bakes off) | seconds |", "|---|---|"]
    md += [f"| {k} | {v:.3f} |" for k, v in stages.items()]
    md += [f"| **whole build** | **{total:.3f}** |",
           f"| trimesh.load(process=False) | {tri['process_false']:.3f} |",
           f"| trimesh.load() (default) | {tri['default']:.3f} |", "",
           f"Build / trimesh load: **{total / tri['process_false']:.2f}x** (process=False), "
           f"{total / tri['default']:.2f}x (default); target <= 3x.  ",
           *([f"Each of the {len(result['runs'])} repeats (a fresh trimesh process, then a fresh "
              "build): " + ", ".join(f"{r['build_seconds']:.3f} s / {r['trimesh_load_seconds']:.3f} s"
                                     f" = {r['ratio']:.2f}x" for r in result["runs"]) + ".  "]
             if result.get("runs") else []),
           f"Peak memory (max RSS of the build process): **{result['peak_rss_bytes'] / 2**20:.0f} MiB**; "
           f"target < 1024 MiB.  ",
           f"Paper: about 600 s of preprocessing; vegbake: {total:.1f} s "
           f"({600 / total:.0f}x faster).", "",
           "| copies | triangles | seconds | max RSS MiB |", "|---|---|---|---|"]
    md += [f"| {s['copies']} | {s['triangles']:,} | {s['seconds']:.2f} | {s['max_rss_bytes'] / 2**20:.0f} |"
           for s in sc["series"]]
    md += ["", f"Linear fit: {sc['seconds_per_million_triangles']:.2f} s per million triangles "
               f"{sc['intercept_seconds']:+.2f} s, R^2 = {sc['r2_linear']:.4f}; log-log exponent "
               f"{sc['loglog_exponent']:.2f} (1 = linear)."]
    fb = result.get("full_build")
    if fb:
        st = fb["stage_seconds"]
        rays = fb.get("ao_rays_per_point")
        rays = f"AO {rays} rays per point (the pilot's choice)" if rays else "default AO"
        md += ["", f"With the default bakes (`vegbake build tree.obj`, {rays}, 512 px leaf set): "
                   f"**{fb['seconds']:.1f} s** — AO {st.get('ao', 0):.1f} s "
                   f"({fb['ao_rays_per_second'] / 1e6:.2f} M Embree queries/s), leaf set + HL2 "
                   f"{st.get('leaf', 0):.1f} s, the rest {fb['seconds'] - st.get('ao', 0) - st.get('leaf', 0):.1f} s; "
                   f"{fb['glb_bytes'] / 1e6:.2f} MB GLB, max RSS {fb['max_rss_bytes'] / 2**20:.0f} MiB."]
        if len(fb.get("runs", [])) > 1:
            md += ["", f"All {len(fb['runs'])} runs of the default build (the median one above), whole build / AO stage: "
                       + ", ".join(f"{r['seconds']:.1f} / {r['ao_seconds']:.1f} s" for r in fb["runs"])
                       + "; targets: AO <= 10 s, whole build <= 15 s."]
        if result.get("full_build_from"):
            md += ["", f"The default-bake figures (this line, the runs and the GLB sizes with bakes) "
                       f"come from {result['full_build_from']}."]
    if "glb_bytes_compact" in result:
        md += ["", "| GLB size (paper preset) | default (FLOAT weights/rows, float noise) | "
                   "`--compact` (16-bit) |", "|---|---|---|",
               f"| bakes off | {result['glb_bytes'] / 1e6:.2f} MB | "
               f"{result['glb_bytes_compact'] / 1e6:.2f} MB |"]
        if fb and "glb_bytes_compact" in fb:
            md += [f"| default bakes | {fb['glb_bytes'] / 1e6:.2f} MB | "
                   f"{fb['glb_bytes_compact'] / 1e6:.2f} MB |"]
    return "\n".join(md) + "\n"


if __name__ == "__main__":
    main()
