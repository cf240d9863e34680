"""Issue #25's speed figures in one run: the default `paper` build's stages and the big conifer.

* The `paper` build at the defaults (`vegbake example paper.obj --preset paper`, then
  `vegbake build paper.obj --json`), ``--repeats`` times, each a fresh process: wall and CPU
  seconds (the interpreter's start and imports included), each stage's time, the AO's rays per
  point, queries and queries per second.  A first, untimed build fills the bake cache (the
  leaf set, the PNG textures) as any build after the first finds it.
* Interleaved with it: the single-level build (``--lods 1``), the same with ``--no-ao``
  (what the rest of the build costs), with ``--serial`` also the single level with the AO
  after bark instead of beside hierarchy, wind and bark (``VEGBAKE_AO_OVERLAP=0``,
  :mod:`vegbake.aside`), and the interpreter's start with vegbake's build command imported
  (``python -c 'import vegbake.cli.build'``).
* Sapling's ``small_pine`` conifer (~157 000 triangles, ~48 600 leaves; Blender's Sapling
  Tree Gen, or ``--conifer PATH.obj``) at the defaults: wall, CPU, peak memory, stages.

The load average is printed before and after: timings are only comparable on a quiet
machine or as ratios within one run.  Run: python bench/bench_speed.py [--repeats N]
[--conifer PATH | --no-conifer] [--serial]; writes bench/speed.json and prints the tables.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from bench_bigtree import build, child_env, conifer, obj_triangles  # noqa: E402

STAGES = ("load", "hierarchy", "wind", "leaf", "bark", "ao", "lod", "export")


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def start_seconds(repeats: int) -> list[float]:
    """Wall seconds of a fresh interpreter importing vegbake's build command."""
    env = child_env()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import vegbake.cli.build"], check=True, env=env, cwd=ROOT)
        out.append(time.perf_counter() - t0)
    return out


#: What the build command's import costs, piece by piece (CPU seconds of a fresh interpreter).
IMPORTS = {"python": "pass", "numpy": "import numpy", "scipy.sparse.csgraph": "import scipy.sparse.csgraph",
           "+ scipy.spatial, scipy.fft": "import scipy.sparse.csgraph, scipy.spatial, scipy.fft",
           "vegbake.cli.build": "import vegbake.cli.build"}


def import_cpu(repeats: int) -> dict:
    """Minimum CPU seconds over ``repeats`` interleaved fresh interpreters of each of :data:`IMPORTS`."""
    env = child_env()
    best = {k: float("inf") for k in IMPORTS}
    for _ in range(repeats):
        for k, code in IMPORTS.items():
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            best[k] = min(best[k], (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--conifer", default=None, help="an OBJ instead of generating Sapling's small_pine")
    ap.add_argument("--no-conifer", action="store_true")
    ap.add_argument("--serial", action="store_true", help="also --lods 1 with the AO after the other stages")
    ap.add_argument("--json", default=str(HERE / "speed.json"))
    args = ap.parse_args(argv)
    out: dict = {"load_average_before": os.getloadavg(), "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        obj = tmp / "paper.obj"
        subprocess.run([sys.executable, "-m", "vegbake", "example", str(obj), "--preset", "paper", "-q"],
                       check=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        build(obj, tmp / "warm.glb")  # fills the bake cache, as the first tree of a forest does
        runs, serial, noao, one = [], [], [], []
        for rep in range(args.repeats):  # interleaved: default, one level, one level --no-ao (, AO after bark)
            runs.append(build(obj, tmp / "paper.glb"))
            one.append(build(obj, tmp / "one.glb", "--lods", "1"))
            if args.serial:
                os.environ["VEGBAKE_AO_OVERLAP"] = "0"
                try:
                    serial.append(build(obj, tmp / "serial.glb", "--lods", "1"))
                finally:
                    del os.environ["VEGBAKE_AO_OVERLAP"]
            noao.append(build(obj, tmp / "noao.glb", "--lods", "1", "--no-ao"))
            r = one[-1]
            log(f"paper {rep}: default {runs[-1]['wall_s']:.2f} s wall ({runs[-1]['cpu_s']:.2f} CPU), --lods 1 "
                f"{r['wall_s']:.2f} s ({r['cpu_s']:.2f} CPU), --no-ao {noao[-1]['wall_s']:.2f} s; --lods 1 stages: "
                + ", ".join(f"{k} {r['times'].get(k, 0):.2f}" for k in STAGES))
        out["paper"] = {"runs": runs, "one_level": one, "serial": serial, "no_ao": noao,
                        "start_s": start_seconds(args.repeats), "import_cpu_s": import_cpu(5)}
        if not args.no_conifer:
            cobj = conifer(tmp, args.conifer)
            if cobj is not None:
                tris = obj_triangles(cobj)
                r = build(cobj, tmp / "conifer.glb")
                out["conifer"] = {"obj": cobj.name, "triangles": sum(tris.values()), **r}
                log(f"conifer: {sum(tris.values())} triangles, {r['leaves']} leaves: {r['wall_s']:.1f} s wall, "
                    f"{r['cpu_s']:.1f} s CPU, {r['max_rss_mib']:.0f} MiB")
    out["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out))


def _med(rows, f):
    return float(np.median([f(r) for r in rows]))


def _qps(r) -> float:
    """AO queries per second of the AO cast (the stage less the bounce bake)."""
    return r["ao_queries"] / max(r["times"]["ao"] - (r.get("ao_bounce_s") or 0.0), 1e-9)


def _bounce(rows) -> str:
    """Median seconds of the inter-leaf bounce bake inside the AO stage (#22), or '-'."""
    vals = [r.get("ao_bounce_s") for r in rows if r.get("ao_bounce_s") is not None]
    return f"{np.median(vals):.2f}" if vals else "-"


def markdown(d) -> str:
    p = d["paper"]
    runs, noao, serial, one = p["runs"], p["no_ao"], p.get("serial", []), p.get("one_level", [])
    lines = [f"`bench/bench_speed.py` (`bench/speed.json`), one run on {d['cpus']} CPUs, load average "
             f"{d['load_average_before'][0]:.1f} before, {d['load_average_after'][0]:.1f} after; medians of "
             f"{len(runs)} fresh processes each, the bake cache warm (the second tree of a forest).", "",
             "| build | wall s | CPU s | " + " | ".join(STAGES) + " | of the AO: bounce | AO rays/point | AO M queries/s |",
             "|---|---|---|" + "---|" * len(STAGES) + "---|---|---|"]
    for label, rows in (("`paper`, defaults (the LOD chain)", runs), ("`paper`, `--lods 1`", one),
                        ("`paper`, `--lods 1`, AO after bark (`VEGBAKE_AO_OVERLAP=0`)", serial),
                        ("`paper`, `--lods 1 --no-ao`", noao)):
        if not rows:
            continue
        lines.append(f"| {label} | {_med(rows, lambda r: r['wall_s']):.2f} | {_med(rows, lambda r: r['cpu_s']):.2f} | "
                     + " | ".join(f"{_med(rows, lambda r, k=k: r['times'].get(k, 0.0)):.2f}" for k in STAGES)
                     + f" | {_bounce(rows)} | {rows[0]['ao_rays_per_point'] or '-'} | "
                     + (f"{_med(rows, _qps) / 1e6:.2f} |"
                        if rows[0].get("ao_queries") else "- |"))
    c = d.get("conifer")
    if c:
        lines.append(f"| `{c['obj']}` ({c['triangles']:,} triangles, {c['leaves']:,} leaves), defaults, peak "
                     f"{c['max_rss_mib']:.0f} MiB | {c['wall_s']:.1f} | {c['cpu_s']:.1f} | "
                     + " | ".join(f"{c['times'].get(k, 0.0):.2f}" for k in STAGES)
                     + f" | {_bounce([c])} | {c['ao_rays_per_point']} | {_qps(c) / 1e6:.2f} |")
    walls = [r["wall_s"] for r in one or runs]
    if serial:
        lines += ["", "AO beside hierarchy, wind and bark / after them, each pair in one round: "
                  + ", ".join(f"{a['wall_s'] / b['wall_s']:.2f}x" for a, b in zip(one, serial)) + " the wall time."]
    lines += ["", f"Each `paper` {'`--lods 1` ' if one else ''}build's wall time: {', '.join(f'{w:.2f}' for w in walls)} s; the stages' own times "
              f"add up to {_med(one or runs, lambda r: sum(r['times'].values())):.2f} s (the AO beside other stages: "
              "more than the wall time); a fresh interpreter "
              f"importing the build command: {np.median(p['start_s']):.2f} s (median of {len(p['start_s'])})."]
    if p.get("import_cpu_s"):
        lines += ["", "Its imports, CPU seconds of a fresh interpreter (minimum of 5, interleaved): "
                  + ", ".join(f"{k} {v:.2f}" for k, v in p["import_cpu_s"].items()) + "."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
