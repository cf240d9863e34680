"""Benchmark of `vegbake batch`: 16 example trees on a Dask LocalCluster of 1 and 2 workers,
against a plain loop of build calls in one process, all in one run: the three are
interleaved for --rounds rounds (default 3) and medians reported, since the shared machine's
load swings between runs.

Prints figures and writes bench/batch.json:
* the plain loop: ``build_tree`` alone, and ``run_job`` (build_tree + stamp + export, what a
  batch task does) per tree;
* per worker count: cluster start, batch wall time (workers warmed by one build, as the
  loop is), trees per minute, the mean task time on the workers, and the scheduler overhead
  per task two ways: against the loop, (batch wall - loop wall / workers) / trees, and as
  worker time outside tasks, (wall * workers - sum of task times) / trees; then a second pass
  where every output is up to date (skipped by the stamp);
* Dask alone: the round trip of a no-op task;
* the machine's load average before and after (the box is shared: read the figures with it).

Run: python bench/bench_batch.py [--trees 16] [--rays 8] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

PRESETS = ("small", "bush")  # small, quick trees: the bench stays well under a few minutes


def _trees(d: Path, n: int) -> list[Path]:
    from vegbake.examples import write_example

    out = []
    for i in range(n):
        obj = d / "trees" / f"{PRESETS[i % len(PRESETS)]}_{i // len(PRESETS)}.obj"
        write_example(obj, PRESETS[i % len(PRESETS)], i // len(PRESETS))
        out.append(obj)
    return out


def _job(rays: int):
    from vegbake.cli.buildopts import job_from_options

    return job_from_options(fmt="glb", trunk=None, leaves=None, up_axis="Y", scale=1.0,
                            config=None, noise_size=64, no_ao=rays == 0, no_hl2=True,
                            leaf_dir=None, leaf_size=64, ao_rays=rays or None, compact=False,
                            seed=0)


def _ctx(job):
    from vegbake.pipeline import Context

    return Context(seed=job.seed, verbosity=0, progress=False)


def _loop(srcs, outdir: Path, job) -> dict:
    """One pass of each plain loop: build_tree alone, and run_job (what a task runs)."""
    from vegbake.cli.build import build_tree
    from vegbake.job import run_job

    t0 = time.perf_counter()
    for s in srcs:
        build_tree(s, load=job.load, hier=job.hier, wind_opts=job.wind, bake=job.bake,
                   ctx=_ctx(job))
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in srcs:
        run_job(s, outdir / (s.stem + ".glb"), job, _ctx(job))
    return {"build_tree_seconds": t_build, "run_job_seconds": time.perf_counter() - t0}


def _warm(src, outdir, job):
    from vegbake.job import run_job

    run_job(src, Path(outdir) / f"{os.getpid()}.glb", job, _ctx(job))


def _cluster(workers: int, warm_src: Path, warm_dir: Path, job):
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    start = time.perf_counter() - t0
    client.run(_warm, str(warm_src), str(warm_dir), job)  # as the loop is: one build first
    return cluster, client, start


def _batch(client, srcs, outdir: Path, job, *, expect="built") -> dict:
    from vegbake.batch import plan_batch, run_batch

    items = plan_batch(srcs, outdir, job)
    t0 = time.perf_counter()
    recs = run_batch(items, job, client)
    wall = time.perf_counter() - t0
    assert all(r["status"] == expect for r in recs), [r for r in recs if r["status"] != expect]
    return {"wall_seconds": wall, "task_seconds_sum": sum(r.get("seconds", 0.0) for r in recs)}


def _noop(client, n=200) -> float:
    t0 = time.perf_counter()
    client.gather(client.map(lambda i: i, range(n), pure=False))
    return (time.perf_counter() - t0) / n


def _median(xs):
    return float(np.median(xs))


def _summary(runs, n, workers, loop_job_median) -> dict:
    wall = _median([r["wall_seconds"] for r in runs])
    tasks = _median([r["task_seconds_sum"] for r in runs])
    return {"workers": workers, "wall_seconds": wall,
            "wall_seconds_range": [min(r["wall_seconds"] for r in runs),
                                   max(r["wall_seconds"] for r in runs)],
            "trees_per_minute": 60.0 * n / wall, "task_seconds_mean": tasks / n,
            "overhead_per_task": (wall - loop_job_median / workers) / n,
            "idle_per_task": (wall * workers - tasks) / n, "rounds": runs}


def markdown(res: dict) -> str:
    """The docs/bench.md section (bench/report.py)."""
    lp = res["loop"]
    la = res["load_average_before"][0], res["load_average_after"][0]
    rows = ["| run | trees/min | wall, s | mean task, s | overhead/task vs loop, ms | "
            "worker time outside tasks/task, ms | cluster start, s | all up to date, s |",
            "|---|---|---|---|---|---|---|---|",
            f"| plain loop of run_job, 1 process | {60 * res['trees'] / lp['run_job_seconds']:.0f} | "
            f"{lp['run_job_seconds']:.2f} | {lp['run_job_per_tree']:.3f} | - | - | - | - |"]
    for r in res["batch"]:
        rows.append(f"| batch, {r['workers']} worker(s) | {r['trees_per_minute']:.0f} | "
                    f"{r['wall_seconds']:.2f} | {r['task_seconds_mean']:.3f} | "
                    f"{1000 * r['overhead_per_task']:.0f} | {1000 * r['idle_per_task']:.0f} | "
                    f"{r['start_seconds']:.1f} | {r['skip_pass_seconds']:.2f} |")
    return "\n".join([
        f"{res['trees']} example trees ({', '.join(res['presets'])}; `{res['options']}`) built "
        f"(medians of {res.get('rounds', 1)} interleaved rounds) by a plain loop in one process (build_tree alone: {lp['build_tree_per_tree']:.3f} s "
        "per tree) and by `vegbake batch` on a Dask LocalCluster, in one run. Load average of "
        f"the shared machine: {la[0]:.1f} before, {la[1]:.1f} after, on {res['cpus']} CPUs; "
        "the figures carry that contention. Outputs byte-identical to the loop's: "
        f"{res['byte_identical_to_loop']}. A no-op Dask task round trip: "
        + ", ".join(f"{1000 * r['noop_task_seconds']:.1f} ms ({r['workers']} worker(s))"
                    for r in res["batch"]) + ".", "", *rows, ""])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=16)
    ap.add_argument("--rays", type=int, default=8, help="AO rays per vertex (0: --no-ao)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved rounds (loop, 1 worker, 2 workers); medians reported")
    ap.add_argument("--out", default=str(HERE / "batch.json"))
    args = ap.parse_args(argv)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    load_before = os.getloadavg()
    job = _job(args.rays)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        srcs = _trees(d, args.trees)
        _loop(srcs[:1], d / "warm", job)  # imports and first-call costs are not per-tree work
        clusters = {w: _cluster(w, srcs[0], d / "warm", job) for w in (1, 2)}
        loops, runs = [], {1: [], 2: []}
        try:
            for r in range(args.rounds):  # interleaved, so load swings hit every variant
                loops.append(_loop(srcs, d / f"loop{r}", job))
                for w, (_, client, _) in clusters.items():
                    runs[w].append(_batch(client, srcs, d / f"batch{w}_{r}", job))
            skip = {w: _batch(c[1], srcs, d / f"batch{w}_0", job, expect="skipped")["wall_seconds"]
                    for w, c in clusters.items()}
            noop = {w: _noop(c[1]) for w, c in clusters.items()}
        finally:
            for cluster, client, _ in clusters.values():
                client.close()
                cluster.close()
        same = all((d / "loop0" / (s.stem + ".glb")).read_bytes()
                   == (d / "batch2_0" / (s.stem + ".glb")).read_bytes() for s in srcs)
    loop_job = _median([x["run_job_seconds"] for x in loops])
    loop_build = _median([x["build_tree_seconds"] for x in loops])
    n = args.trees
    batches = []
    for w in (1, 2):
        b = _summary(runs[w], n, w, loop_job)
        b.update(start_seconds=clusters[w][2], skip_pass_seconds=skip[w], noop_task_seconds=noop[w])
        batches.append(b)
    res = {"trees": n, "presets": list(PRESETS), "rounds": args.rounds,
           "options": f"--no-translucency --noise-size 64 {'--ao-rays %d' % args.rays if args.rays else '--no-ao'}",
           "loop": {"build_tree_seconds": loop_build, "run_job_seconds": loop_job,
                    "build_tree_per_tree": loop_build / n, "run_job_per_tree": loop_job / n,
                    "rounds": loops},
           "batch": batches, "byte_identical_to_loop": same,
           "load_average_before": load_before, "load_average_after": os.getloadavg(),
           "cpus": os.cpu_count(), "python": platform.python_version()}
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"batch bench: {n} trees ({', '.join(PRESETS)}), {res['options']}, medians of "
          f"{args.rounds} rounds; load average {load_before[0]:.1f} before, "
          f"{res['load_average_after'][0]:.1f} after on {os.cpu_count()} CPUs")
    lp = res["loop"]
    print(f"  plain loop: build_tree {lp['build_tree_per_tree']:.3f} s/tree, "
          f"run_job (build + stamp + export) {lp['run_job_per_tree']:.3f} s/tree "
          f"= {60 * n / loop_job:.1f} trees/min")
    for r in batches:
        lo, hi = r["wall_seconds_range"]
        print(f"  batch, {r['workers']} worker(s): {r['trees_per_minute']:.1f} trees/min "
              f"({r['wall_seconds']:.2f} s wall, range {lo:.2f}-{hi:.2f}; cluster start "
              f"{r['start_seconds']:.1f} s), task {r['task_seconds_mean']:.3f} s on the worker, "
              f"overhead {1000 * r['overhead_per_task']:.0f} ms/task vs the loop "
              f"(worker time outside tasks {1000 * r['idle_per_task']:.0f} ms/task), "
              f"no-op task {1000 * r['noop_task_seconds']:.1f} ms, "
              f"all-up-to-date pass {r['skip_pass_seconds']:.2f} s")
    print(f"  outputs byte-identical to the loop's: {same}")
    return res


if __name__ == "__main__":
    main()
