"""Write docs/bench.md from the benchmark JSON files under bench/ (run by `make bench`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def load(name):
    p = HERE / name
    return json.loads(p.read_text()) if p.exists() else None


def main():
    sys.path.insert(0, str(HERE))
    from bench_build import markdown

    out = ["# Measured speed", "",
           "Every figure below was measured on this project's development machine (2 vCPUs that "
           "deliver one core's throughput to two processes, 24 GiB, no GPU; Python 3.11) by "
           "`make bench`, which writes the JSON under `bench/` and this page "
           "(`bench/report.py`). Ratios are taken within one run. Accuracy against speed: "
           "[accuracy.md](accuracy.md).", ""]
    b = load("build.json")
    if b:
        out += ["## Build: load, segment, hierarchy, wind data, export (issue: <= 3x trimesh's load, "
                "< 1 GB, linear)", "", markdown(b)]
    a = load("ao.json")
    if a and "paper" in a:
        out += ["## Ambient occlusion on the `paper` tree", "",
                f"{a['paper']['tree']['baked_points']:,} baked points (trunk vertices + both sides of "
                "every leaf vertex); RMS against a 4096-ray reference on "
                f"{a['paper']['reference_points']} points.", "",
                "| rays | seconds | RMS error | primary rays/s | Embree queries/s |", "|---|---|---|---|---|"]
        for r in a["paper"]["runs"]:
            out.append(f"| {r['rays']} | {r['seconds']:.1f} | {100 * r['rms']:.2f} % | "
                       f"{r['primary_rays_per_s'] / 1e6:.2f} M | {r['queries_per_s'] / 1e6:.2f} M |")
        runs = {r["rays"]: r for r in a["paper"]["runs"]}
        d = a.get("defaults", {}).get("rays", 128)
        if d in runs:
            out += ["", f"The issue asks for <= 2 % RMS and < 10 s at the defaults. The default "
                    f"({d} rays) gives {100 * runs[d]['rms']:.2f} % in {runs[d]['seconds']:.0f} s on this "
                    "tree (1.60-1.75 % on `small`, 2.06 % on `demo`: accuracy.md); the 10 s budget "
                    "buys 32 rays at about 5 %. On this machine the two targets are about 4x apart in "
                    "ray count, so neither is met on `paper` at one setting.", ""]
    h = load("hl2.json")
    if h:
        out += ["## HL2 leaf bake", "", "| map size | HL2 both sides, s | whole procedural set, s | HL2 RMS |",
                "|---|---|---|---|"]
        for r in h["sizes"]:
            out.append(f"| {r['size']} | {r['hl2_both_sides_s']:.2f} | {r['make_leaf_bake_s']:.2f} | "
                       f"{100 * r['rms']:.2f} % |")
        out += ["", "Target: a 1024 x 1024 set in under 2 s.", ""]
    r = load("render.json")
    if r:
        f = r["fetches"]
        med, ratio = r["frame_seconds_median"], r["ratio_to_static"]
        out += ["## Rendering (`paper` preset, 1024 x 768, 4096² shadow map)", "",
                f"Adapter: {r['machine']['adapter']['device']} ({r['machine']['adapter']['backend_type']}), "
                f"software; {r['triangles']:,} triangles; median of {r['rounds']} interleaved rounds.", "",
                "| wind | frame, ms | x static |", "|---|---|---|"]
        for k in ("static", "vertex", "compute"):
            out.append(f"| {k} | {1000 * med[k]:.0f} | {ratio[k]:.2f} |")
        out += ["", f"Branch-data fetches per vertex evaluation: {f['branch_fetches_per_vertex_evaluation']} "
                f"(the paper: {f['paper_branch_fetches_per_vertex_evaluation']}); wind evaluations per vertex "
                f"per frame: vertex path bark {f['wind_evaluations_per_vertex_per_frame']['vertex']['bark']}, "
                f"leaves {f['wind_evaluations_per_vertex_per_frame']['vertex']['leaves']}; compute path 1 "
                f"(the paper: {f['wind_evaluations_per_vertex_per_frame']['paper']}). The compute pass itself: "
                f"{1000 * r['animation_pass_seconds_median']:.0f} ms. No GPU machine was lent to this task, so "
                "there are no hardware FPS figures yet.", ""]
    bb = load("batch.json")
    if bb:
        from bench_batch import markdown as batch_markdown

        out += ["## Many trees: `vegbake batch` on Dask (bench/bench_batch.py)", "",
                batch_markdown(bb)]
    (ROOT / "docs" / "bench.md").write_text("\n".join(out) + "\n")
    print("wrote docs/bench.md")


if __name__ == "__main__":
    main()
