"""Benchmark of "nothing done twice" (vegbake/cache.py and the batch's stamp pass).

1. A batch whose every output is up to date: ``vegbake batch`` on N trees (default 100) built
   beforehand, wall time of the whole command (interpreter start included), against
   ``vegbake stale`` on the same outputs; no cluster may start (``workers`` 0 in the summary).
2. The procedural leaf set: the default build of the ``demo`` preset (512² leaf set, AO off
   so the leaf stage is not drowned) with the cache off, cold and warm, interleaved for
   --rounds rounds; the leaf stage's time and the whole build's, and the outputs' sha256
   (they must be equal).

Prints figures and writes bench/cache.json.  Run: python bench/bench_cache.py [--trees 100]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
FAST = ["--no-ao", "--no-translucency", "--noise-size", "16", "-q"]


def _vegbake(*args, env=None):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "vegbake", *map(str, args)], capture_output=True,
                       text=True, env=env, cwd=ROOT)
    return time.perf_counter() - t0, p


def up_to_date(d: Path, n: int) -> dict:
    from vegbake.cli import main
    from vegbake.examples import write_example

    trees, out = d / "trees", d / "out"
    for i in range(n):
        write_example(trees / f"t{i:03d}.obj", "small", i)
        try:
            main(["build", str(trees / f"t{i:03d}.obj"), "-o", str(out / f"t{i:03d}.glb"), *FAST])
        except SystemExit as exc:
            assert exc.code == 0, exc.code
    batch_s, stale_s, summary = [], [], None
    for _ in range(3):  # interleaved
        t, p = _vegbake("batch", trees, "-o", out, "--json", *FAST[:-1])
        assert p.returncode == 0, p.stderr
        summary = json.loads(p.stdout.splitlines()[-1])
        batch_s.append(t)
        t, p = _vegbake("stale", *sorted(out.glob("*.glb")), *FAST[:-1])
        assert p.returncode == 0, p.stdout + p.stderr
        stale_s.append(t)
    return {"trees": n, "batch_s": batch_s, "stale_s": stale_s, "summary": summary}


def leaf_cache(d: Path, rounds: int) -> dict:
    from vegbake.examples import write_example

    src = d / "demo.obj"
    write_example(src, "demo", 0)
    cache = d / "cache"
    rows = {"off": [], "cold": [], "warm": []}
    shas = set()
    for r in range(rounds):
        for mode in ("off", "cold", "warm"):
            extra = {"off": ["--no-cache"], "cold": ["--cache-dir", d / f"cold{r}"],
                     "warm": ["--cache-dir", cache]}[mode]
            if mode == "warm" and not cache.exists():
                _vegbake("build", src, "-o", d / "prime.glb", "--no-ao", "-q", "--cache-dir", cache)
            out = d / f"{mode}{r}.glb"
            t, p = _vegbake("build", src, "-o", out, "--no-ao", "--json", *extra)
            assert p.returncode == 0, p.stderr
            rep = json.loads(p.stdout)
            assert rep["counts"]["leaf_cache_hit"] is (mode == "warm")
            rows[mode].append({"wall_s": t, "build_s": rep["seconds"],
                               "leaf_s": rep["times"]["leaf"]})
            shas.add(hashlib.sha256(out.read_bytes()).hexdigest())
    return {"rounds": rounds, "rows": rows, "identical": len(shas) == 1,
            "entry_bytes": sum(p.stat().st_size for p in cache.rglob("*.npz"))}


def _med(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def markdown(c: dict) -> str:
    u, lc = c["up_to_date"], c["leaf_cache"]
    lines = [f"Machine load average {c['load_before'][0]:.1f} before, {c['load_after'][0]:.1f} "
             "after (the box is shared).", "",
             f"**Up-to-date batch**: {u['trees']} trees whose outputs are all up to date: "
             f"`vegbake batch` {_med(u['batch_s']):.2f} s (median of {len(u['batch_s'])}, "
             f"interpreter start included; {u['summary']['workers']} workers started), "
             f"`vegbake stale` on the same files {_med(u['stale_s']):.2f} s.", "",
             "**Procedural leaf set** (`demo` preset, 512² set, AO off; median of "
             f"{lc['rounds']} interleaved rounds; outputs "
             f"{'byte-identical' if lc['identical'] else 'DIFFERENT'}; one entry "
             f"{lc['entry_bytes'] / 2**20:.1f} MiB):", "",
             "| cache | leaf stage, s | build, s |", "|---|---|---|"]
    for mode in ("off", "cold", "warm"):
        rows = lc["rows"][mode]
        lines.append(f"| {mode} | {_med([r['leaf_s'] for r in rows]):.2f} | "
                     f"{_med([r['build_s'] for r in rows]):.2f} |")
    off = _med([r["build_s"] for r in lc["rows"]["off"]])
    warm = _med([r["build_s"] for r in lc["rows"]["warm"]])
    lines += ["", f"A warm cache makes the build {off / warm:.2f}x faster.", ""]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    res = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
           "load_before": list(os.getloadavg())}
    with tempfile.TemporaryDirectory() as tmp:
        res["up_to_date"] = up_to_date(Path(tmp) / "u", args.trees)
        res["leaf_cache"] = leaf_cache(Path(tmp) / "l", args.rounds)
    res["load_after"] = list(os.getloadavg())
    (HERE / "cache.json").write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    print(markdown(res))


if __name__ == "__main__":
    main()
