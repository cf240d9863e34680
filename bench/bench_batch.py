"""Benchmark of `vegbake batch`: 16 example trees on a Dask LocalCluster of 1 and 2 workers,
against a plain loop of build calls in one process, all in one run.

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

Run: python bench/bench_batch.py [--trees 16] [--rays 8]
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


def _loop(srcs, outdir: Path, job) -> dict:
    from vegbake.cli.build import build_tree
    from vegbake.job import run_job
    from vegbake.pipeline import Context

    # warm: imports and first-call costs are not per-tree work; best of two passes each
    build_tree(srcs[0], load=job.load, hier=job.hier, wind_opts=job.wind, bake=job.bake,
               ctx=Context(verbosity=0, progress=False))
    t_build = t_job = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        for s in srcs:
            build_tree(s, load=job.load, hier=job.hier, wind_opts=job.wind, bake=job.bake,
                       ctx=Context(seed=job.seed, verbosity=0, progress=False))
        t_build = min(t_build, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for s in srcs:
            run_job(s, outdir / (s.stem + ".glb"), job, Context(seed=job.seed, verbosity=0,
                                                                 progress=False))
        t_job = min(t_job, time.perf_counter() - t0)
    return {"build_tree_seconds": t_build, "run_job_seconds": t_job,
            "build_tree_per_tree": t_build / len(srcs), "run_job_per_tree": t_job / len(srcs)}


def _warm(src, outdir, job):
    from vegbake.job import run_job
    from vegbake.pipeline import Context

    run_job(src, Path(outdir) / f"{os.getpid()}.glb", job, Context(verbosity=0, progress=False))


def _batch(srcs, outdir: Path, job, workers: int, loop_seconds: float) -> dict:
    from distributed import Client, LocalCluster

    from vegbake.batch import plan_batch, run_batch

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    t_start = time.perf_counter() - t0
    client.run(_warm, str(srcs[0]), str(outdir / "warm"), job)  # as the loop: one build first
    try:
        items = plan_batch(srcs, outdir, job)
        t0 = time.perf_counter()
        recs = run_batch(items, job, client)
        wall = time.perf_counter() - t0
        assert all(r["status"] == "built" for r in recs), [r for r in recs if r["status"] != "built"]
        t0 = time.perf_counter()
        again = run_batch(items, job, client)
        t_skip = time.perf_counter() - t0
        assert all(r["status"] == "skipped" for r in again)
        t0 = time.perf_counter()
        n_noop = 200
        client.gather(client.map(lambda i: i, range(n_noop), pure=False))
        noop = (time.perf_counter() - t0) / n_noop
    finally:
        client.close()
        cluster.close()
    worker_seconds = sum(r["seconds"] for r in recs)
    return {"workers": workers, "start_seconds": t_start, "wall_seconds": wall,
            "trees_per_minute": 60.0 * len(srcs) / wall,
            "task_seconds_sum": worker_seconds,
            "task_seconds_mean": worker_seconds / len(srcs),
            "overhead_per_task": (wall - loop_seconds / workers) / len(srcs),
            "idle_per_task": (wall * workers - worker_seconds) / len(srcs),
            "skip_pass_seconds": t_skip, "noop_task_seconds": noop}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=16)
    ap.add_argument("--rays", type=int, default=8, help="AO rays per vertex (0: --no-ao)")
    ap.add_argument("--out", default=str(HERE / "batch.json"))
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    job = _job(args.rays)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        srcs = _trees(d, args.trees)
        loop = _loop(srcs, d / "loop", job)
        runs = [_batch(srcs, d / f"batch{w}", job, w, loop["run_job_seconds"]) for w in (1, 2)]
        same = all((d / "loop" / (s.stem + ".glb")).read_bytes()
                   == (d / "batch2" / (s.stem + ".glb")).read_bytes() for s in srcs)
    res = {"trees": args.trees, "presets": list(PRESETS),
           "options": f"--no-hl2 --noise-size 64 {'--ao-rays %d' % args.rays if args.rays else '--no-ao'}",
           "loop": loop, "batch": runs, "byte_identical_to_loop": same,
           "load_average_before": load_before, "load_average_after": os.getloadavg(),
           "cpus": os.cpu_count(), "python": platform.python_version()}
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"batch bench: {args.trees} trees ({', '.join(PRESETS)}), {res['options']}; "
          f"load average {load_before[0]:.1f} before, {res['load_average_after'][0]:.1f} after "
          f"on {os.cpu_count()} CPUs")
    print(f"  plain loop: build_tree {loop['build_tree_per_tree']:.3f} s/tree, "
          f"run_job (build + stamp + export) {loop['run_job_per_tree']:.3f} s/tree "
          f"= {60 * args.trees / loop['run_job_seconds']:.1f} trees/min")
    for r in runs:
        print(f"  batch, {r['workers']} worker(s): {r['trees_per_minute']:.1f} trees/min "
              f"({r['wall_seconds']:.2f} s wall, cluster start {r['start_seconds']:.1f} s), "
              f"task {r['task_seconds_mean']:.3f} s on the worker, "
              f"overhead {1000 * r['overhead_per_task']:.0f} ms/task vs the loop "
              f"(worker time outside tasks {1000 * r['idle_per_task']:.0f} ms/task), "
              f"no-op task {1000 * r['noop_task_seconds']:.1f} ms, "
              f"all-up-to-date pass {r['skip_pass_seconds']:.2f} s")
    print(f"  outputs byte-identical to the loop's: {same}")
    return res


if __name__ == "__main__":
    main()
