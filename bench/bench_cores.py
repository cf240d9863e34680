"""Do this machine's vCPUs give N processes N times one process's throughput?  A plain CPU-bound loop.

Before any batch scaling target (issue #25: 2 workers >= 1.8x a serial loop) is worth chasing,
the hardware has to allow it.  The same fixed work (a pure-Python integer loop, no memory
traffic; and a numpy loop over a 256 KiB array, L2-resident) is run in 1 process alone, then in
N processes at once, interleaved over rounds; throughput ratio = N * t(1) / t(N) (N = perfect).
The load average before and after is recorded: other users' work shares the vCPUs too.

Run: python bench/bench_cores.py [--rounds 3] [--n 2]; writes bench/cores.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def py_loop(n: int = 6_000_000) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x = (x + i * i) & 0xFFFFFFFF
    return time.perf_counter() - t0


def np_loop(n: int = 4000) -> float:
    import numpy as np

    a = np.arange(32768, dtype=np.float64)
    t0 = time.perf_counter()
    for _ in range(n):
        a = np.sqrt(a * a + 1.0)
    return time.perf_counter() - t0


def _run(kind, k):
    fn = py_loop if kind == "python" else np_loop
    ctx = mp.get_context("fork")
    t0 = time.perf_counter()
    with ctx.Pool(k) as pool:
        [r.get() for r in [pool.apply_async(fn) for _ in range(k)]]
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--n", type=int, default=2)
    ap.add_argument("--json", default=str(HERE / "cores.json"))
    args = ap.parse_args(argv)
    out = {"cpus": os.cpu_count(), "load_average_before": os.getloadavg(), "rows": []}
    for kind in ("python", "numpy"):
        ones, many = [], []
        for _ in range(args.rounds):
            ones.append(_run(kind, 1))
            many.append(_run(kind, args.n))
        t1, tn = sorted(ones)[len(ones) // 2], sorted(many)[len(many) // 2]
        row = {"loop": kind, "processes": args.n, "one_s": ones, "n_s": many,
               "throughput_ratio": args.n * t1 / tn}
        out["rows"].append(row)
        print(f"{kind}: 1 process {t1:.2f} s, {args.n} at once {tn:.2f} s: throughput x{row['throughput_ratio']:.2f} "
              f"(perfect x{args.n})", flush=True)
    out["load_average_after"] = os.getloadavg()
    print(f"load average {out['load_average_before'][0]:.1f} before, {out['load_average_after'][0]:.1f} after")
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
