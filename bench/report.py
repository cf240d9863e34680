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


def _pct(x):
    return f"{100 * x:.2f} %"


def _times(rows):
    return " / ".join("%.1f (%.1f)" % (x["seconds"], x["cpu_seconds"]) for x in rows)


def ao_markdown(a) -> list[str]:
    """The AO section: default bake vs the plain embreex loop and Blender Cycles, one run."""
    m = a["machine"]
    out = ["## Ambient occlusion beside its peers (issue #14)", "",
           f"`bench/bench_ao.py` (`bench/ao.json`), one run; load average {m['load_average'][0]:.1f} at the "
           f"start, {m.get('load_average_end', [float('nan')])[0]:.1f} at the end on {m['cpus']} CPUs. Errors: RMS "
           f"over RGB and {a['paper']['tree']['reference_points']} random slots per tree against a "
           f"{a['reference_rays']}-ray Fibonacci-lattice reference. Where the machine is shared "
           "(load above its CPUs), the CPU-time ratios (all threads of the process) are the steadier "
           "measure there. Chart: [accuracy.md](accuracy.md)."
           + (f" Some trees were rerun (`bench_ao.py --trees`, load {m['load_average_rerun'][0]:.1f} at its start)."
              if "load_average_rerun" in m else ""), "",
           "| tree | triangles | slots | leaves | plain loop: rays for 2 % | plain: s (CPU s) | default: s (CPU s) "
           "| default RMS | default / plain, wall | CPU | queries/s vs plain occlusion loop (wall, CPU) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in ("paper", "large", "oak_medium", "demo:opaque"):
        r = a.get(name)
        if not r or not r.get("default"):
            continue
        t, d, p = r["tree"], r["default"], r["plain_at_target"]
        rw, rc = r["ratio_default_to_plain_seconds"], r["ratio_default_to_plain_cpu_seconds"]
        qw, qc = r["rays_per_s_vs_plain_occlusion_queries_per_s"], r["rays_per_s_vs_plain_occlusion_queries_per_cpu_s"]
        out.append(
            f"| `{name}` | {t['triangles']:,} | {t['slots']:,} | {'opaque' if t['leaf_transmittance'] == 0 else 'translucent'} "
            f"| {r['plain_rays_for_target']} | {_times(p)} | {_times(d)} "
            f"| {' / '.join(_pct(x['rms']) for x in d)} (plain {' / '.join(_pct(x['rms']) for x in p)}) "
            f"| **{rw['median']:.2f}x** ({rw['min']:.2f}-{rw['max']:.2f}) | **{rc['median']:.2f}x** ({rc['min']:.2f}-{rc['max']:.2f}) "
            f"| {100 * qw['median']:.0f} %, {100 * qc['median']:.0f} % |")
    out += ["", "Target: the default at <= 2 % RMS in <= 1.5x the plain 2-thread loop's time at 2 %; "
            ">= 70 % of the plain occlusion loop's queries per second.", ""]
    for name in ("demo:opaque", "oak_medium", "large", "paper"):
        r = a.get(name)
        if not r or not r.get("blender"):
            continue
        out += [f"### Blender Cycles ({a.get('blender')}) on `{name}`", "",
                "Cycles AO bake into a POINT colour attribute, 2 threads, adaptive sampling and denoising off, AO "
                "distance on the world; leaves opaque; it bakes trunk vertices and leaf fronts, so both are "
                "compared on those slots. *all*: every such slot; *open*: less the slots enclosed in wood (the "
                "reference is 0 at a child branch's base ring inside its parent; Cycles reports about 0.6 there, a "
                "bias that keeps its *all* error above ~4 % at any sample count).", "",
                "| samples | Cycles bake s (CPU s) | RMS all | RMS open | vegbake s (CPU s) at equal RMS all | "
                "speedup all, wall / CPU | at equal RMS open | speedup open, wall / CPU |", "|---|---|---|---|---|---|---|---|"]

        def f(x):
            return "-" if x is None else f"{x:.1f}"

        for x in r["blender"]:
            out.append(f"| {x['samples']} | {x['seconds']:.1f} ({x['cpu_seconds']:.1f}) | {_pct(x['rms_trunk_and_fronts'])} "
                       f"| {_pct(x['rms_open'])} | {f(x.get('vegbake_seconds_at_equal_rms_trunk_and_fronts'))} "
                       f"({f(x.get('vegbake_cpu_seconds_at_equal_rms_trunk_and_fronts'))}) "
                       f"| {f(x.get('speedup_seconds_rms_trunk_and_fronts'))}x / {f(x.get('speedup_cpu_seconds_rms_trunk_and_fronts'))}x "
                       f"| {f(x.get('vegbake_seconds_at_equal_rms_open'))} ({f(x.get('vegbake_cpu_seconds_at_equal_rms_open'))}) "
                       f"| {f(x.get('speedup_seconds_rms_open'))}x / {f(x.get('speedup_cpu_seconds_rms_open'))}x |")
        out.append("")
    if a.get("blender_note"):
        out += [a["blender_note"], ""]
    tp = a["paper"].get("threads_vs_processes")
    if tp:
        out += [f"Threads against processes (`paper`, {tp['points']:,} points x {tp['rays']} rays, roulette): "
                f"1 thread {tp['threads_1_s']:.2f} s, 2 threads {tp['threads_2_s']:.2f} s, 2 spawned processes "
                f"{tp['processes_2_s']:.2f} s ({tp['processes_2_cast_only_s']:.2f} s of casting in the slower one).", ""]
    return out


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
    if a and "paper" in a and "default" in a["paper"]:
        out += ao_markdown(a)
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
    wc, ws = load("wind.json"), load("wind_shape.json")
    if wc or ws:
        out += ["## Wind: cost per vertex and shape (bench/bench_wind.py, bench_wind_shape.py)", ""]
        if wc:
            from bench_wind import markdown as wind_markdown

            out += [wind_markdown(wc)]
        if ws:
            from bench_wind_shape import markdown as shape_markdown

            out += [shape_markdown(ws)]
    bb = load("batch.json")
    if bb:
        from bench_batch import markdown as batch_markdown

        out += ["## Many trees: `vegbake batch` on Dask (bench/bench_batch.py)", "",
                batch_markdown(bb)]
    (ROOT / "docs" / "bench.md").write_text("\n".join(out) + "\n")
    print("wrote docs/bench.md")


if __name__ == "__main__":
    main()
