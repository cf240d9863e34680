"""Build time of a welded tree against the same tree separate: whole ``vegbake build`` runs.

For each ez-tree corpus tree picked (``--tree``, default six of different families) it welds
the tree's tubes (tests/welded_corpus.py, joined) and runs ``vegbake build --lods 1 --json``
on the separate OBJ and on the welded one, alternately, ``--rounds`` times (interleaved, so
that a load change hits both alike), in fresh processes.  It prints, per tree, the median
wall time of each build, their ratio (issue #20's target: welded <= 3x separate) and the
stages that differ most (the ``times`` of ``--json``), and writes bench/welded_build.json.
Every build is cold (``--no-cache``: a first build, as a user's; ``--cache`` lets the second
and later rounds read the bake cache, as a rebuild does).  Run it under the quiet lock: ``flock /work/locks/quiet.lock python bench/bench_welded_build.py``.

Run: python bench/bench_welded_build.py [--tree oak_medium_s1]... [--rounds 3] [--no-ao] [--cache]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

TREES = ("ash_medium_s1", "aspen_large_s1", "bush_1_s1", "oak_medium_s1", "pine_small_s1",
         "trellis_s1")


def _build(obj, out, extra):
    cmd = [sys.executable, "-c", "import sys; from vegbake.cli import main; sys.exit(main())",
           "build", str(obj), "-o", str(out), "--lods", "1", "--json", "-q", *extra]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, check=True,
                       env={**os.environ, "PYTHONPATH": str(HERE.parent)})
    wall = time.perf_counter() - t0
    rep = json.loads(p.stdout)
    return wall, rep["times"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-ao", action="store_true")
    ap.add_argument("--cache", action="store_true", help="let rounds after the first use the "
                    "bake cache (a rebuild)")
    ap.add_argument("--out", default=str(HERE / "welded_build.json"))
    args = ap.parse_args(argv)
    import corpus
    import welded_corpus

    names = args.tree or list(TREES)
    extra = (["--no-ao"] if args.no_ao else []) + ([] if args.cache else ["--no-cache"])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        entries = {e.name: e for e in corpus.generate(tmp / "ez")}
        for name in names:
            e = entries[name]
            w = welded_corpus.weld(e.obj, e.truth, tmp / "welded")
            walls = {"separate": [], "welded": []}
            stages = {"separate": [], "welded": []}
            for _ in range(args.rounds):
                for kind, obj in (("separate", e.obj), ("welded", w.obj)):
                    wall, times = _build(obj, tmp / f"{kind}.glb", extra)
                    walls[kind].append(wall)
                    stages[kind].append(times)
            med = {k: statistics.median(v) for k, v in walls.items()}
            st = {k: {s: statistics.median(t[s] for t in v) for s in v[0]}
                  for k, v in stages.items()}
            row = {"name": name, "separate_s": med["separate"], "welded_s": med["welded"],
                   "ratio": med["welded"] / med["separate"], "stages": st,
                   "load": os.getloadavg()[0]}
            rows.append(row)
            diff = sorted(st["welded"], key=lambda s: st["separate"].get(s, 0) - st["welded"][s])
            print(f"{name:18s} separate {med['separate']:6.2f} s welded {med['welded']:6.2f} s "
                  f"x{row['ratio']:.2f}; " + ", ".join(
                      f"{s} {st['separate'].get(s, 0):.2f} -> {st['welded'][s]:.2f}"
                      for s in diff[:3]) + f" (load {row['load']:.1f})", flush=True)
    r = [x["ratio"] for x in rows]
    print(f"welded / separate: min {min(r):.2f} median {statistics.median(r):.2f} "
          f"max {max(r):.2f}; {sum(x <= 3.0 for x in r)}/{len(r)} trees <= 3x")
    Path(args.out).write_text(json.dumps({"rounds": args.rounds, "no_ao": args.no_ao,
                                          "cache": args.cache, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
