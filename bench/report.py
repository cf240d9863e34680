"""Write docs/bench_tables.md from the benchmark JSON files under bench/ (run by `make bench`).

docs/bench.md is written by hand around the same figures (what each run was, the load, what was
tried and not kept): this script once wrote over it and lost that text, so the generated page is a
file of its own, made anew by every `make bench`."""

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
    c = load("cycles.json")
    if c:
        out += cycles_markdown(c)
    if a.get("blender_note"):
        out += [a["blender_note"], ""]
    tp = a["paper"].get("threads_vs_processes")
    if tp:
        out += [f"Threads against processes (`paper`, {tp['points']:,} points x {tp['rays']} rays, roulette): "
                f"1 thread {tp['threads_1_s']:.2f} s, 2 threads {tp['threads_2_s']:.2f} s, 2 spawned processes "
                f"{tp['processes_2_s']:.2f} s ({tp['processes_2_cast_only_s']:.2f} s of casting in the slower one).", ""]
    return out


def cycles_markdown(c) -> list[str]:
    """Blender Cycles beside vegbake's AO stage (bench/cycles.json, ``bench_ao.py`` cycles_peer)."""
    t, v = c["tree"], c["cycles"][0]["version"]

    def f(x, d=2):
        return "-" if x is None else f"{x:.{d}f}"

    out = [f"### Blender Cycles ({v}) against vegbake on `{c['name']}`", "",
           f"Cycles' AO bake into a POINT colour attribute ({c['threads']} threads, adaptive sampling and denoising "
           "off, AO distance on the world) and vegbake's AO stage at fixed ray counts (every core), on the same "
           f"points, normals, distance and opaque leaves; `:cards`: each leaf vertex's normal is its card's own "
           "(docs/accuracy.md says why). Error: RMS against the "
           f"{c['reference_rays']}-ray reference over the {c['slots_compared']} trunk and leaf-front slots of the "
           "reference subset (Cycles bakes one side); vegbake's times include the leaf backs. Both sweeps ran "
           f"twice, interleaved, each setting's fastest run kept; load average {c['load_average'][0]:.1f} at the "
           f"start, {c['load_average_end'][0]:.1f} at the end. vegbake at equal RMS: its error-vs-time curve "
           "interpolated log-log.", "",
           f"*open*: less the {c.get('enclosed_slots_compared', '?')} compared slots whose reference is 0 (fully "
           "enclosed, e.g. a twig vertex between leaf cards; Cycles sees some sky at a few of them).", "",
           "| Cycles samples | Cycles bake s (CPU s) | Cycles RMS (open) | vegbake s (CPU s) at equal RMS "
           "| speed-up, wall / CPU | at equal open RMS: vegbake s | speed-up, wall / CPU |",
           "|---|---|---|---|---|---|---|"]
    for x in c["cycles"]:
        out.append(f"| {x['samples']} | {x['seconds']:.2f} ({x['cpu_seconds']:.2f}) | {_pct(x['rms'])} "
                   f"({_pct(x['rms_open'])}) "
                   f"| {f(x['vegbake_seconds_at_equal_rms'])} ({f(x['vegbake_cpu_seconds_at_equal_rms'])}) "
                   f"| **{f(x['speedup_seconds'], 1)}x** / {f(x['speedup_cpu_seconds'], 1)}x "
                   f"| {f(x['vegbake_seconds_at_equal_rms_open'])} "
                   f"| **{f(x['speedup_seconds_open'], 1)}x** / {f(x['speedup_cpu_seconds_open'], 1)}x |")
    out += ["", "| vegbake rays | s (CPU s) | RMS (open) |", "|---|---|---|"]
    out += [f"| {x['rays']} | {x['seconds']:.2f} ({x['cpu_seconds']:.2f}) | {_pct(x['rms'])} ({_pct(x['rms_open'])}) |"
            for x in c["vegbake"]]
    out += ["", "| at RMS | slots | Cycles s (CPU s) | vegbake s (CPU s) | speed-up, wall / CPU |", "|---|---|---|---|---|"]
    for x in c["targets"]:
        out.append(f"| {_pct(x['rms'])} | {'open' if x['metric'] == 'rms_open' else 'all'} "
                   f"| {f(x['cycles_seconds'])} ({f(x['cycles_cpu_seconds'])}) "
                   f"| {f(x['vegbake_seconds'])} ({f(x['vegbake_cpu_seconds'])}) "
                   f"| **{f(x['speedup_seconds'], 1)}x** / {f(x['speedup_cpu_seconds'], 1)}x |")
    b = c.get("cycles_leaf_backs")
    if b:
        out += ["", f"The leaf backs take Cycles a second bake: {b['seconds']:.2f} s ({b['cpu_seconds']:.2f} CPU s) at "
                f"{b['samples']} samples, {_pct(b['rms'])} RMS over {b['slots']} back slots. For vegbake's whole output "
                f"(both sides, {_pct(b['both_sides_rms'])} RMS over every slot) Cycles takes "
                f"{b['both_sides_seconds']:.2f} s ({b['both_sides_cpu_seconds']:.2f} CPU s), vegbake "
                f"{f(b['vegbake_seconds_at_equal_rms'])} s ({f(b['vegbake_cpu_seconds_at_equal_rms'])}): "
                f"**{f(b['speedup_seconds'], 1)}x** wall, {f(b['speedup_cpu_seconds'], 1)}x CPU."]
    g = c.get("as_generated")
    if g:
        out += ["", f"The tree as generated (the first harness): {g['leaf_vertices_bent_45_deg_or_more']:,} of "
                f"{g['leaf_vertices']:,} leaf vertices have a normal 45 deg or more from their card (the second "
                "quad of each crossed pair, mostly within 10 deg of 90). Cycles' RMS there:", "",
                "| samples | all | trunk | leaf fronts, flat | leaf fronts, normal in the card plane |", "|---|---|---|---|---|"]
        out += [f"| {x['samples']} | {_pct(x['rms'])} | {_pct(x['trunk'])} | {_pct(x['leaves_flat'])} "
                f"| {_pct(x['leaves_normal_in_card_plane'])} ({x['leaf_fronts_in_card_plane']} slots) |" for x in g["rows"]]
    out += ["", "Target: vegbake >= 20x faster than Cycles at equal RMS. Chart: docs/ao_cycles.png.", ""]
    return out


def main():
    sys.path.insert(0, str(HERE))
    from bench_build import markdown

    out = ["# Measured speed: the tables as `make bench` last wrote them", "",
           "Every table below is made from the JSON that the benches under `bench/` wrote on this "
           "project's development machine (2 vCPUs that deliver one core's throughput to two "
           "processes, 24 GiB, no GPU; Python 3.11), by `bench/report.py` at the end of "
           "`make bench`. Ratios are taken within one run. What each run was, its load and what "
           "was tried and not kept: [bench.md](bench.md), written by hand; accuracy against speed: "
           "[accuracy.md](accuracy.md).", ""]
    b = load("build.json")
    if b:
        out += ["## Build: load, segment, hierarchy, wind data, export (issue: <= 3x trimesh's load, "
                "< 1 GB, linear)", "", markdown(b)]
    mem = HERE / "memory.md"  # bench/bench_memory.py's figures, written up by hand
    if mem.exists():
        out += [mem.read_text().rstrip(), ""]
    a = load("ao.json")
    if a and "paper" in a and "default" in a["paper"]:
        out += ao_markdown(a)
    aq = load("ao_query.json")
    sp = load("ao_speed.json")
    if sp:
        from bench_ao_speed import markdown as ao_speed_markdown

        out += ["## AO speed: the compiled Embree 3 path, the bound, the paper build's stages (issue #25)", "",
                ao_speed_markdown(sp)]
    if aq:
        from bench_ao_query import markdown as ao_query_markdown

        out += ["### Embree 3's query shapes on the same rays (issue #25, bench/bench_ao_query.py)", "",
                ao_query_markdown(aq)]
    spd = load("speed.json")
    if spd:
        from bench_speed import markdown as speed_markdown

        out += ["## The default paper build and the big conifer, one run (issue #25, bench/bench_speed.py)", "",
                speed_markdown(spd)]
    lv = load("ao_levers.json")
    if lv:
        from bench_ao_levers import markdown as ao_levers_markdown

        out += ["## AO: fewer rays at equal error? Each lever measured (issue #25, bench/bench_ao_levers.py)", "",
                ao_levers_markdown(lv)]
    pl = load("ao_pilot.json")
    if pl:
        from bench_ao_pilot import markdown as ao_pilot_markdown

        out += ["## The AO pilot's margin: 2000 points, 1.85 % (issue #25, bench/bench_ao_pilot.py)", "",
                ao_pilot_markdown(pl)]
    cv = load("ao_cv.json")
    if cv:
        from bench_ao_cv import markdown as ao_cv_markdown

        out += ["**Control variates on the same rays** (bench/bench_ao_cv.py)", "", ao_cv_markdown(cv)]
    bt = load("bigtree.json")
    if bt:
        from bench_bigtree import markdown as bigtree_markdown

        out += ["## Big trees: every stage against triangles, the big conifer (issue #25, "
                "bench/bench_bigtree.py)", "", bigtree_markdown(bt)]
    btc = load("bigtree_cpu.json")
    if btc:
        from bench_bigtree import markdown as bigtree_markdown

        out += ["### Every stage's CPU seconds to 1 M triangles (bench/bench_bigtree.py --no-conifer --lods 1 "
                "--json bench/bigtree_cpu.json)", "", bigtree_markdown(btc)]
    co = load("cores.json")
    if co:
        from bench_cores import markdown as cores_markdown

        out += ["## Do 2 vCPUs give 2 processes 2x? (bench/bench_cores.py)", "", cores_markdown(co)]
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
    cc = load("cache.json")
    if cc:
        from bench_cache import markdown as cache_markdown

        out += ["## Nothing done twice: up-to-date batches and the bake cache "
                "(bench/bench_cache.py)", "", cache_markdown(cc)]
    target = ROOT / "docs" / "bench_tables.md"
    tmp = target.with_suffix(".md.tmp")
    tmp.write_text("\n".join(out) + "\n")
    tmp.replace(target)
    print(f"wrote {target.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
