"""Big trees: every stage's time and peak memory against triangles, and the big conifer at the defaults.

* The conifer of issue #25: Sapling's ``small_pine`` (Blender's Sapling Tree Gen, seed 0;
  ~157 000 triangles, ~48 600 leaves), built at the defaults in a fresh process
  (``vegbake build pine.obj --json``): wall and CPU time, max RSS, each stage's time and
  the peak resident memory reached by the end of each stage (``counts.max_rss_mib``).
* The scaling series: the `paper` example side by side 1..10 times (~96 000 to ~960 000
  triangles; bench_build.replicate_obj), each built in a fresh process with ``--ao-rays 16``
  (AO's cost is then proportional to its points; at the defaults the pilot sets the rays
  per tree) and ``--up-axis Y`` (the row's own frame: the guess from the geometry reads a row
  of ten trees 108 m wide as one tree lying along X).  Per stage: seconds and the exponent ``b`` of ``seconds ~ triangles^b`` fitted
  over the series (1 = linear), on wall and on CPU seconds (the stages run one after the
  other, ``VEGBAKE_AO_OVERLAP=0``, so each stage's CPU time is its own: the wall exponents
  carry the shared machine's load swings).

Run: python bench/bench_bigtree.py [--copies 1 2 4 8 10] [--conifer PATH.obj] [--no-conifer] [--lods 1];
writes bench/bigtree.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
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


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def child_env() -> dict:
    """The environment of a timed fresh process: vegbake first on the path, and its bytecode
    cached (as an installed package has it: a shell with PYTHONDONTWRITEBYTECODE set would
    otherwise compile vegbake's modules in every build, 0.24 CPU s for all of them), in a
    cache of its own outside the tree unless PYTHONPYCACHEPREFIX names one."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.setdefault("PYTHONPYCACHEPREFIX", str(Path(tempfile.gettempdir()) / "vegbake-bench-pyc"))
    return env


def build(obj: Path, out: Path, *extra, serial: bool = False) -> dict:
    """One `vegbake build` in a fresh process: its --json report plus wall, CPU and max RSS.

    ``serial``: the stages one after the other (``VEGBAKE_AO_OVERLAP=0``), so each stage's CPU
    seconds (``counts.cpu_seconds``, every thread of the process during the stage) are its own."""
    env = child_env()
    if serial:
        env["VEGBAKE_AO_OVERLAP"] = "0"
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, "-m", "vegbake", "build", str(obj), "-o", str(out), "--json", "-q",
                        *extra], capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode:
        raise RuntimeError(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")
    d = json.loads(p.stdout)
    stage_rss = d["counts"].get("max_rss_mib", {})
    # the build's own peak (RUSAGE_CHILDREN's is the largest child so far, not this one's)
    return {"wall_s": wall, "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            "max_rss_mib": max(stage_rss.values()) if stage_rss else float("nan"), "times": d["times"],
            "cpu_times": d["counts"].get("cpu_seconds", {}),
            "stage_max_rss_mib": d["counts"].get("max_rss_mib", {}),
            "ao_rays_per_point": d["counts"].get("ao_rays_per_point"), "ao_queries": d["counts"].get("ao_rays"),
            "ao_bounce_s": d["counts"].get("ao_bounce_seconds"),
            "leaves": d["counts"].get("leaves"), "branches": d["counts"].get("branches"),
            "stems": d["counts"].get("stems")}


def obj_triangles(obj: Path) -> dict:
    counts, cur = {}, None
    with open(obj) as fh:
        for ln in fh:
            if ln.startswith("o ") or ln.startswith("g "):
                cur = ln.split()[1]
            elif ln.startswith("f "):
                counts[cur] = counts.get(cur, 0) + len(ln.split()) - 3
    return counts


def conifer(tmp: Path, given: str | None) -> Path | None:
    if given:
        return Path(given)
    sys.path.insert(0, str(ROOT / "tests"))
    import sapling

    if sapling.blender() is None:
        log("no Blender: the Sapling conifer is skipped")
        return None
    trees = sapling.generate(tmp / "sapling", presets=["small_pine"], seeds=[0])
    return trees[0].obj


def fit_exponent(x, y) -> float:
    x, y = np.log(np.asarray(x, float)), np.log(np.maximum(np.asarray(y, float), 1e-3))
    return float(np.polyfit(x, y, 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, nargs="+", default=[1, 2, 4, 8, 10])
    ap.add_argument("--conifer", default=None, help="an OBJ instead of generating Sapling's small_pine")
    ap.add_argument("--no-conifer", action="store_true")
    ap.add_argument("--lods", type=int, default=None,
                    help="LOD levels of the series' builds (default: the build's default chain)")
    ap.add_argument("--json", default=str(HERE / "bigtree.json"))
    args = ap.parse_args(argv)
    from bench_build import replicate_obj
    from vegbake.examples import write_example

    out = {"load_average_before": os.getloadavg(), "cpus": os.cpu_count(), "json_name": Path(args.json).name}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.no_conifer:
            obj = conifer(tmp, args.conifer)
            if obj is not None:
                tris = obj_triangles(obj)
                r = build(obj, tmp / "conifer.glb")
                out["conifer"] = {"obj": obj.name, "triangles": sum(tris.values()), "objects": tris, **r}
                log(f"conifer: {sum(tris.values())} triangles, {r['leaves']} leaves: {r['wall_s']:.1f} s wall, "
                    f"{r['cpu_s']:.1f} s CPU, max RSS {r['max_rss_mib']:.0f} MiB; "
                    + ", ".join(f"{k} {v:.1f}" for k, v in r["times"].items() if v > 0.05))
        paper, _ = write_example(tmp / "paper.obj", "paper", 0)
        series = []
        for c in args.copies:
            obj = tmp / f"paper_x{c}.obj"
            replicate_obj(paper, obj, c, spacing=12.0)
            tris = sum(obj_triangles(obj).values())
            # the row is Y-up, as paper.obj is: from 8 copies (~96 m wide, 8.6 m tall) the
            # up-axis guess (stem base -> crown) turned the row on its side (1 stem, 9 levels)
            lods = () if args.lods is None else ("--lods", str(args.lods))
            r = build(obj, tmp / f"x{c}.glb", "--ao-rays", "16", "--up-axis", "Y", *lods, serial=True)
            obj.unlink()
            series.append({"copies": c, "triangles": tris, "stems": r.pop("stems"), **r})
            log(f"x{c}: {tris} triangles: {r['wall_s']:.1f} s wall, max RSS {r['max_rss_mib']:.0f} MiB; "
                + ", ".join(f"{k} {v:.2f}" for k, v in r["times"].items() if v > 0.005))
        out["series"] = series
        out["series_lods"] = args.lods
    out["load_average_after"] = os.getloadavg()
    if len(out.get("series", [])) >= 2:
        s = out["series"]
        out["exponents"] = {k: fit_exponent([r["triangles"] for r in s], [r["times"].get(k, 0.0) for r in s])
                            for k in s[0]["times"] if max(r["times"].get(k, 0.0) for r in s) > 0.05}
        out["exponents"]["max_rss"] = fit_exponent([r["triangles"] for r in s], [r["max_rss_mib"] for r in s])
        out["cpu_exponents"] = {k: fit_exponent([r["triangles"] for r in s], [r["cpu_times"].get(k, 0.0) for r in s])
                                for k in s[0]["cpu_times"] if max(r["cpu_times"].get(k, 0.0) for r in s) > 0.05}
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out))


def markdown(d) -> str:
    lines = [f"`bench/bench_bigtree.py` (`bench/{d.get('json_name', 'bigtree.json')}`), one run; load average "
             f"{d['load_average_before'][0]:.1f} before, {d['load_average_after'][0]:.1f} after on "
             f"{d['cpus']} vCPUs (shared: the times carry that contention).", ""]
    c = d.get("conifer")
    if c:
        lines += [f"**Conifer at the defaults** (Sapling `small_pine` seed 0: {c['triangles']:,} triangles, "
                  f"{c['leaves']:,} leaves; {c['ao_rays_per_point']} AO rays per point): "
                  f"**{c['wall_s']:.1f} s** wall ({c['cpu_s']:.1f} s CPU), max RSS **{c['max_rss_mib']:.0f} MiB** "
                  "(targets <= 60 s, <= 2048 MiB).", "",
                  "| stage | s | peak RSS by its end, MiB |", "|---|---|---|"]
        for k, v in c["times"].items():
            rss = c["stage_max_rss_mib"].get(k)
            lines.append(f"| {k} | {v:.2f} | {'-' if rss is None else f'{rss:.0f}'} |")
        lines.append("")
    s = d.get("series")
    if s:
        keys = [k for k in s[0]["times"] if max(r["times"].get(k, 0.0) for r in s) > 0.005]
        lines += ["**Scaling** (the `paper` tree side by side, `--ao-rays 16 --up-axis Y`, a fresh process "
                  "each, the stages one after the other: `VEGBAKE_AO_OVERLAP=0`"
                  + ("" if d.get("series_lods") is None else f", `--lods {d['series_lods']}`")
                  + "), wall seconds:", "",
                  "| copies | triangles | wall s | max RSS MiB | " + " | ".join(keys) + " |",
                  "|---|---|---|---|" + "---|" * len(keys)]
        for r in s:
            lines.append(f"| {r['copies']} | {r['triangles']:,} | {r['wall_s']:.1f} | {r['max_rss_mib']:.0f} | "
                         + " | ".join(f"{r['times'].get(k, 0.0):.2f}" for k in keys) + " |")
        if "exponents" in d:
            lines += ["", "Fitted exponent b of wall seconds ~ triangles^b (1 = linear): "
                      + ", ".join(f"{k} {v:.2f}" for k, v in d["exponents"].items()) + "."]
        ckeys = [k for k in keys if any(r.get("cpu_times", {}).get(k) for r in s)]
        if ckeys:  # CPU seconds: what the load's swings change least (the wall carries them)
            lines += ["", "CPU seconds of each stage (every thread of the build process during it), and "
                      "per copy:", "", "| copies | stems | " + " | ".join(ckeys) + " | CPU s per copy: "
                      + " / ".join(ckeys) + " |", "|---|---|" + "---|" * (len(ckeys) + 1)]
            for r in s:
                ct = r["cpu_times"]
                lines.append(f"| {r['copies']} | {r.get('stems', '-')} | "
                             + " | ".join(f"{ct.get(k, 0.0):.2f}" for k in ckeys) + " | "
                             + " / ".join(f"{ct.get(k, 0.0) / r['copies']:.2f}" for k in ckeys) + " |")
            if "cpu_exponents" in d:
                lines += ["", "Fitted exponent b of CPU seconds ~ triangles^b (1 = linear): "
                          + ", ".join(f"{k} {v:.2f}" for k, v in d["cpu_exponents"].items()) + "."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
