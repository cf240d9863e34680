"""The paper build's critical path, two checkouts interleaved: what runs before the AO starts,
the AO, and what runs after it ends (issue #25, docs/bench.md "The paper build's stages").

A serial build casts the AO in a thread beside hierarchy, wind and bark (vegbake/aside.py);
what is left on the critical path is the interpreter's start with the imports, load and the
leaf stage before the AO starts, and the export and the process's exit after it ends.  Each
build here is a fresh ``vegbake build paper.obj --lods 1`` whose stage functions are wrapped
(``vegbake.run.load_tree``, ``ao_stage``, ``export_tree``) to note their wall-clock start and
end; an ``atexit`` handler writes them, and the parent takes the process's start and end.
Checkouts are given as folders put first on ``PYTHONPATH``, built alternately ``--pairs``
times; each build's wall and CPU seconds (user + system of the process: the steadier figure on
a loaded machine) and the load average before and after are printed, and each output's sha256 (the same
bytes from both checkouts is the point of a speed change).

Run: python bench/bench_critical_path.py BEFORE_DIR AFTER_DIR [--pairs 5] [--tree paper.obj]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_WRAPPER = r"""
import atexit, json, os, sys, time
ev = {}
def wrap(mod, name):
    f = getattr(mod, name)
    def g(*a, **k):
        t = time.time()
        try:
            return f(*a, **k)
        finally:
            ev[name] = (t, time.time())
    setattr(mod, name, g)
atexit.register(lambda: open(os.environ["CP_OUT"], "w").write(json.dumps(ev)))
import vegbake.cli as cli, vegbake.run as run
for n in ("load_tree", "ao_stage", "export_tree"):
    wrap(run, n)
sys.argv = ["vegbake"] + sys.argv[1:]
cli.main()
"""


def one(root: Path, tree: Path, out: Path, tmp: Path) -> dict:
    rec = tmp / "ev.json"
    env = {**os.environ, "PYTHONPATH": str(root), "CP_OUT": str(rec)}
    t0 = time.time()
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", _WRAPPER, "build", str(tree), "-o", str(out), "--lods", "1", "-q"],
                   env=env, check=True, cwd=tmp)
    t1 = time.time()
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    ev = json.loads(rec.read_text())
    ao0, ao1 = ev["ao_stage"]
    return {"wall": t1 - t0, "cpu": (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime), "head": ao0 - t0, "ao": ao1 - ao0, "tail": t1 - ao1,
            "load": ev["load_tree"][1] - ev["load_tree"][0],
            "export": ev["export_tree"][1] - ev["export_tree"][0],
            "sha256": hashlib.sha256(out.read_bytes()).hexdigest()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--tree", type=Path, help="the OBJ to build (default: the paper preset, written here)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="vb-critical-") as d:
        tmp = Path(d)
        tree = args.tree
        if tree is None:
            tree = tmp / "paper.obj"
            subprocess.run([sys.executable, "-m", "vegbake", "example", str(tree), "--preset", "paper", "-q"],
                           check=True, env={**os.environ, "PYTHONPATH": str(args.after)})
        print(f"load average before: {os.getloadavg()[0]:.2f}")
        rows: dict = {"before": [], "after": []}
        for i in range(args.pairs):
            for side in ("before", "after"):
                root = getattr(args, side)
                r = one(root.resolve(), tree.resolve(), tmp / f"{side}.glb", tmp)
                rows[side].append(r)
                print(f"{i + 1} {side:6s} wall {r['wall']:6.3f}  CPU {r['cpu']:6.3f}  start->AO {r['head']:.3f}  AO {r['ao']:6.3f}  "
                      f"AO end->exit {r['tail']:.3f}  (load {r['load']:.3f}, export {r['export']:.3f})", flush=True)
        print(f"load average after: {os.getloadavg()[0]:.2f}")
        for key in ("wall", "cpu", "head", "ao", "tail", "export"):
            b = [r[key] for r in rows["before"]]
            a = [r[key] for r in rows["after"]]
            print(f"{key:7s} median {statistics.median(b):.3f} -> {statistics.median(a):.3f} s, "
                  f"best {min(b):.3f} -> {min(a):.3f} s")
        shas = {r["sha256"] for side in rows.values() for r in side}
        print("outputs:", "identical" if len(shas) == 1 else "DIFFER", ", ".join(sorted(s[:8] for s in shas)))


if __name__ == "__main__":
    main()
