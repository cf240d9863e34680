"""What the default chain costs a build (#21 item 1): ``vegbake build`` with ``--lods 1``
against the default (``--lods 4``, the measured chain), cold (an empty build cache) and warm
(the same tree again: the measured rungs come from the cache), interleaved per round.

    python bench/bench_lod_cost.py [--tree paper] [--tree eztree:oak_large] [--rounds 1]

Prints per tree and round the wall seconds of each build, the LOD stage's split (levels,
impostor bake, measurement, frames rendered, rungs from the cache, from ``--json``) and the
ratios to the single-level build of the same round; writes bench/lod_cost.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))


def _build(obj, out, cache, extra):
    env = dict(os.environ, VEGBAKE_CACHE_DIR=str(cache))
    env.pop("VEGBAKE_LODS", None)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "vegbake", "build", str(obj), "-o", str(out),
                          "--json", "-q", *extra], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(res.stderr)
    rep = json.loads(res.stdout)
    return {"seconds": wall, "lod_seconds": rep["times"].get("lod", 0.0),
            "bytes": Path(out).stat().st_size, **rep["counts"].get("lod_measure", {})}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "lod_cost.json")
    args = ap.parse_args(argv)
    from bench_lod_criteria import _obj

    tmp = Path(tempfile.mkdtemp())
    table = {}
    for name in args.tree or ["paper"]:
        obj = _obj(name, tmp)
        rows = []
        for r in range(args.rounds):
            cache = tmp / f"cache_{obj.stem}_{r}"
            row = {"one": _build(obj, tmp / "one.glb", cache, ["--lods", "1"]),
                   "chain_cold": _build(obj, tmp / "four.glb", cache, []),
                   "chain_warm": _build(obj, tmp / "four2.glb", cache, [])}
            same = (tmp / "four.glb").read_bytes() == (tmp / "four2.glb").read_bytes()
            one = row["one"]["seconds"]
            row["ratio_cold"] = row["chain_cold"]["seconds"] / one
            row["ratio_warm"] = row["chain_warm"]["seconds"] / one
            row["warm_bytes_identical"] = same
            rows.append(row)
            print(f"{name} round {r}: one {one:.1f} s; chain cold "
                  f"{row['chain_cold']['seconds']:.1f} s ({row['ratio_cold']:.2f}x: impostor "
                  f"{row['chain_cold'].get('impostor_seconds', 0):.1f} s, measure "
                  f"{row['chain_cold'].get('measure_seconds', 0):.1f} s, "
                  f"{row['chain_cold'].get('renders', 0)} frames); warm "
                  f"{row['chain_warm']['seconds']:.1f} s ({row['ratio_warm']:.2f}x, measure "
                  f"{row['chain_warm'].get('measure_seconds', 0):.1f} s, "
                  f"{row['chain_warm'].get('cached', 0)} rungs cached); bytes identical {same}; "
                  f"file {row['chain_cold']['bytes'] / row['one']['bytes']:.3f}x", flush=True)
        table[name] = rows
    table["load"] = os.getloadavg()
    args.out.write_text(json.dumps(table, indent=1) + "\n")


if __name__ == "__main__":
    main()
