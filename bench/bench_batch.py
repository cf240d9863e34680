"""Benchmark of `vegbake batch`: how its rate scales with worker processes.

Example trees (``small`` and ``bush``, reduced bakes) built by a plain loop of ``run_job`` in
one process (what ``for f in trees; vegbake build`` does, AO in one thread per CPU) and by
``run_batch`` on clusters started as a user starts one: ``dask scheduler`` plus N separate
``dask worker --nthreads 1`` processes on localhost, N = 1, 2, 4.  All four are interleaved for
--rounds rounds in one run (the shared machine's load swings between runs) and medians
reported; the trees are a multiple of 4, so every worker count gets whole shares.

Prints the scaling table and writes bench/batch.json: per run, trees per minute, wall time,
the mean task time on the workers (wall and CPU), the overhead per tree (worker time outside
tasks: (wall x N - sum of task times) / trees), the rate against the loop and against N x
one worker's; the CPU seconds per tree (loop: this process; batch: the worker process during
the task, all threads), which load barely changes, so an in-worker slowdown that is not
contention shows there; cluster start, a no-op task, a pass with every output up to date;
the load average before and after.  Only one cluster runs at a time (an idle Dask worker
process burns about 40 ms of CPU per second: heartbeats, monitors, its event loop).

Reduced bakes: ``--no-hl2 --noise-size 64 --ao-rays 8 --lods 1`` (the LOD chain, the default
since issue #21, would be most of every tree's time).

Run: python bench/bench_batch.py [--trees 32] [--rays 8] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

PRESETS = ("small", "bush")  # small, quick trees: the bench stays well under a few minutes
WORKER_COUNTS = (1, 2, 4)
DASK = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask") or "dask"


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
                            seed=0, lods=1)  # one level: the LOD chain (the default since #21) is not reduced


def _ctx(job, threads=0):
    from vegbake.pipeline import Context

    return Context(seed=job.seed, verbosity=0, progress=False, threads=threads)


def _warm(src, outdir, job):
    from vegbake.job import run_job

    run_job(src, Path(outdir) / f"{os.getpid()}.glb", job, _ctx(job))


class _Cluster:
    """A Dask cluster as a user starts one: ``dask scheduler`` and ``workers`` separate
    ``dask worker --nthreads 1`` processes on localhost (each with its nanny), and a client."""

    def __init__(self, workers: int, tmp: Path, warm_src: Path, job):
        import subprocess

        from distributed import Client

        self.workers, self.procs = workers, []
        sched = tmp / f"scheduler{workers}-{os.urandom(4).hex()}.json"
        t0 = time.perf_counter()
        quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.procs.append(subprocess.Popen(
            [DASK, "scheduler", "--scheduler-file", str(sched), "--port", "0",
             "--no-dashboard"], **quiet))
        while not sched.exists():
            time.sleep(0.05)
        for i in range(workers):
            self.procs.append(subprocess.Popen(
                [DASK, "worker", "--scheduler-file", str(sched), "--nthreads", "1",
                 "--no-dashboard", "--name", f"w{workers}-{i}"], **quiet))
        self.client = None
        try:
            self.client = Client(scheduler_file=str(sched))
            self.client.wait_for_workers(workers, timeout=300)
            self.start_seconds = time.perf_counter() - t0
            self.client.run(_warm, str(warm_src), str(tmp / "warm"), job)  # as the loop is warmed
        except BaseException:  # no scheduler or worker left running behind a failed start
            self.close()
            raise

    def close(self):
        if self.client is not None:
            self.client.close()
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except Exception:
                p.kill()


def _loop(srcs, outdir: Path, job, threads=0) -> dict:
    """One pass of the plain loop: ``run_job`` per tree (build + stamp + export) in this
    process; ``threads`` 0: AO threads one per CPU (a ``vegbake build``), 1: one AO thread
    (the serial loop: one tree at a time on one core, as a batch worker builds it)."""
    from vegbake.job import run_job

    t0, c0 = time.perf_counter(), time.process_time()
    for s in srcs:
        run_job(s, outdir / (s.stem + ".glb"), job, _ctx(job, threads))
    return {"wall_seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0}


def _batch(client, srcs, outdir: Path, job, *, expect="built") -> dict:
    from vegbake.batch import plan_batch, run_batch

    items = plan_batch(srcs, outdir, job)
    t0 = time.perf_counter()
    recs = run_batch(items, job, client)
    wall = time.perf_counter() - t0
    assert all(r["status"] == expect for r in recs), [r for r in recs if r["status"] != expect]
    return {"wall_seconds": wall, "task_seconds_sum": sum(r.get("seconds", 0.0) for r in recs),
            "cpu_seconds": sum(r.get("cpu_seconds", 0.0) for r in recs),
            "workers_used": len({r.get("worker") for r in recs})}


def _noop(client, n=200) -> float:
    t0 = time.perf_counter()
    client.gather(client.map(lambda i: i, range(n), pure=False))
    return (time.perf_counter() - t0) / n


def _median(xs):
    return float(np.median(xs))


def _summary(runs, n, workers) -> dict:
    wall = _median([r["wall_seconds"] for r in runs])
    tasks = _median([r["task_seconds_sum"] for r in runs])
    return {"workers": workers, "wall_seconds": wall,
            "wall_seconds_range": [min(r["wall_seconds"] for r in runs),
                                   max(r["wall_seconds"] for r in runs)],
            "trees_per_minute": 60.0 * n / wall, "task_seconds_mean": tasks / n,
            "cpu_per_tree": _median([r["cpu_seconds"] for r in runs]) / n,
            "idle_per_task": (wall * workers - tasks) / n, "rounds": runs}


def _ratios(res: dict) -> None:
    """Per round (interleaved, so one round's runs saw the same load), each batch's rate
    against the loop's and against N x one worker's; the medians go in the summaries."""
    loops = res["loop"]["rounds"]
    serial = res["serial_loop"]["rounds"]
    one = next(b for b in res["batch"] if b["workers"] == 1)["rounds"]
    res["serial_loop"]["x_loop"] = _median([l["wall_seconds"] / r["wall_seconds"] for l, r in zip(loops, serial)])
    for b in res["batch"]:
        vs_loop = [l["wall_seconds"] / r["wall_seconds"] for l, r in zip(loops, b["rounds"])]
        vs_serial = [l["wall_seconds"] / r["wall_seconds"] for l, r in zip(serial, b["rounds"])]
        vs_one = [o["wall_seconds"] / (b["workers"] * r["wall_seconds"])
                  for o, r in zip(one, b["rounds"])]
        b.update(x_loop=_median(vs_loop), x_loop_rounds=vs_loop, x_serial=_median(vs_serial),
                 x_serial_rounds=vs_serial, scaling=_median(vs_one), scaling_rounds=vs_one)


def markdown(res: dict) -> str:
    """The docs/bench.md section (bench/report.py)."""
    lp = res["loop"]
    la = res["load_average_before"][0], res["load_average_after"][0]
    sl = res.get("serial_loop") or {"x_loop": float("nan"), "trees_per_minute": float("nan"),
                                     "wall_seconds": float("nan"), "per_tree": float("nan"),
                                     "cpu_per_tree": float("nan")}  # a batch.json from before it
    rows = ["| run | trees/min | x loop | x serial loop | rate / (N x 1 worker) | wall, s | mean task, s | "
            "CPU s per tree | overhead per tree, ms | cluster start, s | all up to date, s |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
            f"| plain loop of run_job, 1 process | {lp['trees_per_minute']:.0f} | 1.00 | "
            f"{1 / sl['x_loop']:.2f} | - | "
            f"{lp['wall_seconds']:.2f} | {lp['per_tree']:.3f} | {lp['cpu_per_tree']:.3f} | - | - | - |",
            f"| serial loop (one AO thread), 1 process | {sl['trees_per_minute']:.0f} | {sl['x_loop']:.2f} | "
            f"1.00 | - | {sl['wall_seconds']:.2f} | {sl['per_tree']:.3f} | {sl['cpu_per_tree']:.3f} | - | - | - |"]
    for r in res["batch"]:
        rows.append(f"| batch, {r['workers']} `dask worker` process(es) | {r['trees_per_minute']:.0f} | "
                    f"{r['x_loop']:.2f} | {r.get('x_serial', float('nan')):.2f} | {r['scaling']:.2f} | "
                    f"{r['wall_seconds']:.2f} | "
                    f"{r['task_seconds_mean']:.3f} | {r['cpu_per_tree']:.3f} | "
                    f"{1000 * r['idle_per_task']:.0f} | {r['start_seconds']:.1f} | "
                    f"{r['skip_pass_seconds']:.2f} |")
    return "\n".join([
        f"{res['trees']} example trees ({', '.join(res['presets'])}; `{res['options']}`), medians "
        f"of {res['rounds']} interleaved rounds in one run: a plain loop of `run_job` in one "
        "process (AO in one thread per CPU, as `vegbake build`), the serial loop (the same with "
        "one AO thread: one tree at a time on one core), and `run_batch` on clusters "
        "started as a user starts one (`dask scheduler` + N `dask worker --nthreads 1` "
        "processes on localhost; each task one tree, AO in one thread, one BLAS thread). "
        "Ratios are medians of per-round ratios. Load average of the shared machine: "
        f"{la[0]:.1f} before, {la[1]:.1f} after, on {res['cpus']} CPUs"
        + (f" ({res['note']})" if res.get("note") else "")
        + f". Outputs byte-identical to the loop's: {res['byte_identical_to_loop']}. A no-op "
        "Dask task round trip: " + ", ".join(f"{1000 * r['noop_task_seconds']:.1f} ms "
                                             f"({r['workers']})" for r in res["batch"]) + ".",
        "", *rows, ""])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=32, help="trees (a multiple of 4)")
    ap.add_argument("--rays", type=int, default=8, help="AO rays per vertex (0: --no-ao)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved rounds (loop, 1, 2, 4 workers); medians reported")
    ap.add_argument("--note", default="", help="a note on the conditions, for docs/bench.md")
    ap.add_argument("--out", default=str(HERE / "batch.json"))
    args = ap.parse_args(argv)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    load_before = os.getloadavg()
    job = _job(args.rays)
    n = args.trees
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        srcs = _trees(d, n)
        _loop(srcs[:1], d / "warm", job)  # imports and first-call costs are not per-tree work
        loops, serial, runs, starts, skip, noop = [], [], {w: [] for w in WORKER_COUNTS}, {}, {}, {}
        for r in range(args.rounds):  # interleaved, so load swings hit every variant
            loops.append(_loop(srcs, d / f"loop{r}", job))
            serial.append(_loop(srcs, d / f"serial{r}", job, threads=1))
            for w in WORKER_COUNTS:  # one cluster at a time: idle workers cost CPU too
                c = _Cluster(w, d, srcs[0], job)
                try:
                    starts.setdefault(w, c.start_seconds)
                    runs[w].append(_batch(c.client, srcs, d / f"batch{w}_{r}", job))
                    if r == 0:
                        skip[w] = _batch(c.client, srcs, d / f"batch{w}_0", job,
                                         expect="skipped")["wall_seconds"]
                        noop[w] = _noop(c.client)
                finally:
                    c.close()
            print(f"  round {r + 1}: loop {loops[-1]['wall_seconds']:.2f} s, "
                  f"serial loop {serial[-1]['wall_seconds']:.2f} s, "
                  + ", ".join(f"{w} worker(s) {runs[w][-1]['wall_seconds']:.2f} s"
                              for w in WORKER_COUNTS)
                  + f"; load {os.getloadavg()[0]:.1f}", flush=True)
        same = all((d / "loop0" / (s.stem + ".glb")).read_bytes()
                   == (d / sub / (s.stem + ".glb")).read_bytes()
                   for s in srcs for sub in ["serial0"] + [f"batch{w}_0" for w in WORKER_COUNTS])
    loop_wall = _median([x["wall_seconds"] for x in loops])
    batches = []
    for w in WORKER_COUNTS:
        b = _summary(runs[w], n, w)
        b.update(start_seconds=starts[w], skip_pass_seconds=skip[w],
                 noop_task_seconds=noop[w])
        batches.append(b)
    res = {"trees": n, "presets": list(PRESETS), "rounds": args.rounds, "note": args.note,
           "options": f"--no-hl2 --noise-size 64 {'--ao-rays %d' % args.rays if args.rays else '--no-ao'} --lods 1",
           "loop": {"wall_seconds": loop_wall, "per_tree": loop_wall / n,
                    "trees_per_minute": 60.0 * n / loop_wall,
                    "cpu_per_tree": _median([x["cpu_seconds"] for x in loops]) / n,
                    "rounds": loops},
           "serial_loop": {"wall_seconds": _median([x["wall_seconds"] for x in serial]),
                           "per_tree": _median([x["wall_seconds"] for x in serial]) / n,
                           "trees_per_minute": 60.0 * n / _median([x["wall_seconds"] for x in serial]),
                           "cpu_per_tree": _median([x["cpu_seconds"] for x in serial]) / n,
                           "rounds": serial},
           "batch": batches, "byte_identical_to_loop": same,
           "load_average_before": load_before, "load_average_after": os.getloadavg(),
           "cpus": os.cpu_count(), "python": platform.python_version()}
    _ratios(res)
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"batch bench: {n} trees ({', '.join(PRESETS)}), {res['options']}, medians of "
          f"{args.rounds} interleaved rounds; load average {load_before[0]:.1f} before, "
          f"{res['load_average_after'][0]:.1f} after on {os.cpu_count()} CPUs")
    lp = res["loop"]
    print(f"  plain loop (1 process): {lp['trees_per_minute']:.1f} trees/min, "
          f"{lp['per_tree']:.3f} s/tree, CPU {lp['cpu_per_tree']:.3f} s/tree")
    sl = res["serial_loop"]
    print(f"  serial loop (1 process, one AO thread): {sl['trees_per_minute']:.1f} trees/min, "
          f"{sl['per_tree']:.3f} s/tree, CPU {sl['cpu_per_tree']:.3f} s/tree = x{sl['x_loop']:.2f} the loop")
    for r in batches:
        lo, hi = r["wall_seconds_range"]
        print(f"  batch, {r['workers']} worker process(es): {r['trees_per_minute']:.1f} trees/min "
              f"= x{r['x_loop']:.2f} the loop, x{r['x_serial']:.2f} the serial loop, "
              f"{r['scaling']:.2f} x (N x 1 worker) "
              f"({r['wall_seconds']:.2f} s wall, range {lo:.2f}-{hi:.2f}); task "
              f"{r['task_seconds_mean']:.3f} s, CPU {r['cpu_per_tree']:.3f} s/tree, overhead "
              f"{1000 * r['idle_per_task']:.0f} ms/tree; cluster start {r['start_seconds']:.1f} s, "
              f"no-op task {1000 * r['noop_task_seconds']:.1f} ms, all-up-to-date pass "
              f"{r['skip_pass_seconds']:.2f} s")
    print(f"  outputs byte-identical to the loop's: {same}")
    return res


if __name__ == "__main__":
    main()
