"""Do this machine's vCPUs give N processes N times one process's throughput?  And the batch, in the same run.

Before any batch scaling target (issue #25: 2 workers >= 1.8x a serial loop) is worth chasing,
the hardware has to allow it.  The same fixed work (a pure-Python integer loop, no memory
traffic; and a numpy loop over a 256 KiB array, L2-resident, compiled code) is run in 1 process
alone, then in N processes at once; throughput ratio = N * t(1) / t(N) (N = perfect).  With
``--batch`` every round also runs, right after the loops, what issue #25 measures: the plain loop
of ``run_job`` over bench_batch's trees, a ``vegbake batch`` on a 2-worker Dask cluster
(bench_batch._Cluster, as a user starts one), and the same trees split over 2 plain processes
(fresh interpreters, each warmed by one build, then one ``run_job`` loop over half the trees, AO in
one thread: the batch without Dask), so the ceiling and the batch's ratio are measured under the same load, round by round.
The load average before and after is recorded: other users' work shares the vCPUs too.

Run: python bench/bench_cores.py [--rounds 3] [--n 2] [--scale 4] [--batch] [--trees 16];
writes bench/cores.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))


def py_loop(scale: float = 1.0) -> float:
    n = int(6_000_000 * scale)
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x = (x + i * i) & 0xFFFFFFFF
    return time.perf_counter() - t0


def np_loop(scale: float = 1.0) -> float:
    a = np.arange(32768, dtype=np.float64)
    t0 = time.perf_counter()
    for _ in range(int(4000 * scale)):
        a = np.sqrt(a * a + 1.0)
    return time.perf_counter() - t0


def _child(argv) -> None:
    """One child process (``python bench_cores.py --child KIND SCALE DIR [TREES...]``): get ready
    (imports; for the batch's trees one warm build), say so, wait for the parent's go, do the
    work, write its seconds from the go."""
    kind, scale, d = argv[0], float(argv[1]), Path(argv[2])
    me = os.getpid()
    if kind == "trees":
        import bench_batch as bb

        job = bb._job(int(scale))
        srcs = [Path(x) for x in argv[3:]]
        bb._loop(srcs[:1], d / f"warm{me}", job)
        work = lambda: _half_loop(srcs, _outdir(d), job)  # noqa: E731
    else:
        work = lambda: (py_loop if kind == "python" else np_loop)(scale)  # noqa: E731
    (d / f"ready{me}").touch()
    go = d / "go"
    while not go.exists():
        time.sleep(0.001)
    t0 = float(go.read_text())
    work()
    (d / f"done{me}").write_text(str(time.time() - t0))


def _outdir(d: Path) -> Path:
    """Where the children of ``d`` write their trees: beside ``d``, at the depth of the loop's
    outputs (a build's stamp records its source relative to the output)."""
    return d.parent / (d.name + "_out")


def _together(kind, k, scale, d: Path, extras=None) -> float:
    """Seconds until the last of ``k`` fresh processes doing ``kind`` finishes, all started at
    one go after every one is ready (imports and warm-up outside the time; no fork of this
    process, whose threads a forked child would inherit the locks of)."""
    import shutil
    import subprocess

    for x in (d, _outdir(d)):
        if x.exists():
            shutil.rmtree(x)
        x.mkdir(parents=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), str(HERE.parent)]))
    extras = extras or [[] for _ in range(k)]
    procs = [subprocess.Popen([sys.executable, __file__, "--child", kind, str(scale), str(d), *map(str, extras[i])],
                              env=env) for i in range(k)]
    while len(list(d.glob("ready*"))) < k:
        if any(p.poll() for p in procs):
            raise RuntimeError(f"a {kind} child failed")
        time.sleep(0.005)
    (d / "go.tmp").write_text(repr(time.time()))
    (d / "go.tmp").rename(d / "go")
    for p in procs:
        if p.wait():
            raise RuntimeError(f"a {kind} child failed ({p.returncode})")
    return max(float(f.read_text()) for f in d.glob("done*"))


def _run(kind, k, scale, d: Path):
    return _together(kind, k, scale, d)


def _half_loop(srcs, outdir, job):
    """One plain process's share: ``run_job`` per tree, AO in one thread (as a batch worker)."""
    from vegbake.job import run_job
    from vegbake.pipeline import Context

    for s in srcs:
        run_job(Path(s), Path(outdir) / (Path(s).stem + ".glb"), job,
                Context(seed=job.seed, verbosity=0, progress=False, threads=1))


def _plain_processes(srcs, d: Path, k: int, rays: int) -> float:
    """The trees split over ``k`` plain processes (no Dask), warmed as the cluster's workers are;
    their outputs in :func:`_outdir` of ``d``."""
    return _together("trees", k, rays, d, [srcs[i::k] for i in range(k)])


def _median(xs):
    return float(np.median(xs))


def main(argv=None):
    if (argv or sys.argv[1:])[:1] == ["--child"]:
        return _child((argv or sys.argv[1:])[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--n", type=int, default=2)
    ap.add_argument("--scale", type=float, default=4.0, help="loop length (1: ~0.3-0.4 s alone)")
    ap.add_argument("--batch", action="store_true", help="also the batch bench's loop and 2-worker batch")
    ap.add_argument("--trees", type=int, default=16)
    ap.add_argument("--rays", type=int, default=8)
    ap.add_argument("--json", default=str(HERE / "cores.json"))
    args = ap.parse_args(argv)
    out = {"cpus": os.cpu_count(), "load_average_before": os.getloadavg(), "scale": args.scale,
           "rows": [], "rounds": []}
    kinds = ("python", "numpy")
    times = {k: ([], []) for k in kinds}
    batch = {"loop": [], "dask": [], "plain": []}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if args.batch:
            import logging

            import bench_batch as bb

            logging.getLogger("distributed").setLevel(logging.ERROR)
            # the workers unpickle bench_batch's functions by name: they import it from bench/
            os.environ["PYTHONPATH"] = os.pathsep.join(
                [str(HERE), str(HERE.parent)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
            job = bb._job(args.rays)
            srcs = bb._trees(d, args.trees)
            bb._loop(srcs[:1], d / "warm", job)
        for r in range(args.rounds):
            row = {"round": r + 1}
            for kind in kinds:
                one = _run(kind, 1, args.scale, d / "loops")
                many = _run(kind, args.n, args.scale, d / "loops")
                times[kind][0].append(one)
                times[kind][1].append(many)
                row[kind] = args.n * one / many
            if args.batch:
                loop = bb._loop(srcs, d / f"loop{r}", job)["wall_seconds"]
                c = bb._Cluster(args.n, d, srcs[0], job)
                try:
                    dask = bb._batch(c.client, srcs, d / f"dask{r}", job)["wall_seconds"]
                finally:
                    c.close()
                plain = _plain_processes(srcs, d / f"plain{r}", args.n, args.rays)
                batch["loop"].append(loop)
                batch["dask"].append(dask)
                batch["plain"].append(plain)
                row.update(loop_s=loop, dask_s=dask, plain_s=plain, dask_x_loop=loop / dask,
                           plain_x_loop=loop / plain)
            row["load"] = os.getloadavg()[0]
            out["rounds"].append(row)
            print(f"  round {r + 1}: " + ", ".join(f"{k} x{row[k]:.2f}" for k in kinds)
                  + (f", batch x{row['dask_x_loop']:.2f} the loop, {args.n} plain processes "
                     f"x{row['plain_x_loop']:.2f}" if args.batch else "") + f"; load {row['load']:.1f}",
                  flush=True)
        if args.batch:
            differ = [f"{w}/{s.stem}.glb" for s in srcs for w in ("dask0", "plain0_out")
                      if (d / f"loop0/{s.stem}.glb").read_bytes() != (d / w / f"{s.stem}.glb").read_bytes()]
            out["batch"] = {"trees": args.trees, "options": f"--no-hl2 --noise-size 64 --ao-rays {args.rays} --lods 1",
                            "workers": args.n, **{f"{k}_s": v for k, v in batch.items()},
                            "byte_identical": not differ, "differ": differ}
    for kind in kinds:
        ones, many = times[kind]
        out["rows"].append({"loop": kind, "processes": args.n, "one_s": ones, "n_s": many,
                            "throughput_ratio": _median([args.n * a / b for a, b in zip(ones, many)]),
                            "throughput_ratio_max": max(args.n * a / b for a, b in zip(ones, many))})
    out["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out))
    return out


def markdown(co) -> str:
    """The docs/bench.md section (bench/report.py)."""
    n = co["rows"][0]["processes"]
    lines = [f"Fixed CPU-bound loops (`--scale {co.get('scale', 1)}`) in 1 process alone, then in {n} at once, "
             f"interleaved over {len(co.get('rounds')) or len(co['rows'][0]['one_s'])} rounds; load average "
             f"{co['load_average_before'][0]:.1f} before, {co['load_average_after'][0]:.1f} after (other users' "
             f"work shares the vCPUs, so this is the throughput {n} processes got, not the bare hardware's). "
             "Throughput x = median over rounds of N t(1) / t(N).", "",
             f"| loop | 1 process, s | {n} at once, s | throughput x (perfect {n}) | best round |",
             "|---|---|---|---|---|"]
    for r in co["rows"]:
        lines.append(f"| {r['loop']} | {_median(r['one_s']):.2f} | {_median(r['n_s']):.2f} | "
                     f"{r['throughput_ratio']:.2f} | {r.get('throughput_ratio_max', r['throughput_ratio']):.2f} |")
    b = co.get("batch")
    if b:
        rs = co["rounds"]
        lines += ["", f"The batch in the same rounds ({b['trees']} bench_batch trees, `{b['options']}`): the plain "
                  "`run_job` loop, `vegbake batch` on a {0}-worker Dask cluster, and the trees split over {0} "
                  "plain processes (fresh interpreters, warmed, no Dask). Outputs byte-identical: {1}.".format(b["workers"], b["byte_identical"]),
                  "", "| round | load | numpy ceiling x | python ceiling x | loop s | batch s | batch x loop | "
                  f"{b['workers']} plain processes s | plain x loop |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rs:
            lines.append(f"| {r['round']} | {r['load']:.1f} | {r['numpy']:.2f} | {r['python']:.2f} | {r['loop_s']:.2f} | "
                         f"{r['dask_s']:.2f} | {r['dask_x_loop']:.2f} | {r['plain_s']:.2f} | {r['plain_x_loop']:.2f} |")
        lines.append(f"| median | | {_median([r['numpy'] for r in rs]):.2f} | {_median([r['python'] for r in rs]):.2f} | "
                     f"{_median(b['loop_s']):.2f} | {_median(b['dask_s']):.2f} | "
                     f"{_median([r['dask_x_loop'] for r in rs]):.2f} | {_median(b['plain_s']):.2f} | "
                     f"{_median([r['plain_x_loop'] for r in rs]):.2f} |")
    return "\n".join(lines + [""])


if __name__ == "__main__":
    main()
