"""AO speed on the default `paper` build: the compiled Embree 3 path against embreex, the bound, the stages.

Everything in one run, the two casting paths interleaved (``VEGBAKE_AO_BACKEND``):

* the AO stage at the defaults (pilot, lattice, roulette) on the tree the `paper` build
  bakes (its own leaf transmittance and colour), with the inter-leaf bounce's rays where the
  path records them (``bounce_rays=48``: the compiled path; embreex casts the bounce in a
  pass of its own after the AO, not counted here): seconds, queries per second, rays per
  point, and the RMS error over 1000 slots against a 4096-ray product reference;
* the bound of issue #25: points x rays / peak rate, the peak rate being Embree 3's
  occlusion query alone (16-ray packets, the same rays, 2 threads, no leaf layers);
* the whole default build (`vegbake build paper.obj`, a fresh process each) with each
  stage's time and the wall time including the interpreter's start.

Run: python bench/bench_ao_speed.py [--repeats N]; writes bench/ao_speed.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vegbake.bake import ao  # noqa: E402
from vegbake.bake.ao import fast  # noqa: E402
from vegbake.bake.bounce import BOUNCE_RAYS  # noqa: E402
from vegbake.pipeline import Context  # noqa: E402

BACKENDS = ("embreex", "embree3", "gpu")  # gpu: --ao-device gpu (where a hardware GPU is present, or --gpu)
REFERENCE_RAYS = 4096


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def paper_tree(tmp: Path, preset: str = "paper"):
    """The example (`paper`) written as OBJ and read back by the build (AO off): the tree the build bakes."""
    from vegbake.bake.stages import BakeOptions
    from vegbake.cli.build import build_tree

    obj = tmp / f"{preset}.obj"
    subprocess.run([sys.executable, "-m", "vegbake", "example", str(obj), "--preset", preset, "-q"],
                   check=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    tree = build_tree(str(obj), bake=BakeOptions(ao=False, hl2=False), ctx=Context(verbosity=0))
    kw = {}
    if tree.leaf is not None:
        from vegbake.bake.leafset import leaf_color, leaf_transmittance

        kw = {"leaf_transmittance": float(leaf_transmittance(tree.leaf)),
              "leaf_color": tuple(float(x) for x in leaf_color(tree.leaf))}
    return obj, tree, kw


def with_backend(name):
    os.environ["VEGBAKE_AO_BACKEND"] = "auto" if name == "gpu" else name


def build_once(obj: Path, out: Path, backend: str) -> dict:
    env = dict(os.environ, VEGBAKE_AO_BACKEND="auto" if backend == "gpu" else backend, PYTHONPATH=str(ROOT))
    extra = ["--ao-device", "gpu"] if backend == "gpu" else ["--ao-device", "cpu"]
    import resource

    t0, c0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, "-m", "vegbake", "build", str(obj), "-o", str(out), "--json", "-q", *extra],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    if p.returncode:
        raise RuntimeError(p.stderr)
    d = json.loads(p.stdout)
    return {"backend": backend, "wall_s": wall, "cpu_s": cpu, "seconds": d["seconds"], "times": d["times"],
            "ao_queries": d["counts"].get("ao_rays"), "ao_rays_per_point": d["counts"].get("ao_rays_per_point")}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", default=str(ROOT / "bench" / "ao_speed.json"))
    parser.add_argument("--preset", default="paper", help="example tree (a smaller one for a smoke run)")
    parser.add_argument("--gpu", action="store_true", help="also time --ao-device gpu on a software adapter")
    args = parser.parse_args(argv)
    from vegbake.bake.ao.gpu import hardware_gpu_present
    if not fast.available():
        log("the compiled AO path is not built (setup.py: gcc and libembree-dev); embreex only")
    backends = [b for b in BACKENDS if b == "embreex" or (b == "embree3" and fast.available())
                or (b == "gpu" and (args.gpu or hardware_gpu_present()))]
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        obj, tree, kw = paper_tree(tmp, args.preset)
        opt = ao.AOOptions()
        md, bias = ao.ray_lengths(tree.trunk, tree.leaves, opt)
        origins, axes = ao.sample_points(tree.trunk, tree.leaves, bias)
        pts = ao.bake_points(tree.trunk, tree.leaves, bias, max_distance=md)
        transmit = ao.leaf_hit_transmittance(kw.get("leaf_transmittance", ao.DEFAULT_LEAF_TRANSMITTANCE),
                                             kw.get("leaf_color", ao.DEFAULT_LEAF_COLOR))
        rng = np.random.default_rng(1)
        sub = np.sort(rng.choice(len(origins), min(1000, len(origins)), replace=False))
        with_backend(backends[-1])
        scene = ao.build_scene(tree.trunk, tree.leaves)
        t0 = time.perf_counter()
        ref = ao.accessibility(scene, origins[sub], axes[sub], rays=REFERENCE_RAYS, sampling="lattice", rng=rng,
                               max_distance=md, bias=bias, transmit=transmit, mode="product")[0]
        log(f"reference: {len(sub)} slots x {REFERENCE_RAYS} rays in {time.perf_counter() - t0:.1f} s")
        bakes, peaks, builds = [], [], []
        for rep in range(args.repeats):
            for b in backends:
                with_backend(b)
                c0 = time.process_time()
                o_b = dataclasses.replace(opt, device="gpu" if b == "gpu" else "cpu")
                # as the build bakes it: the inter-leaf bounce from the AO's rays where the path records them
                r = ao.bake_ao(tree.trunk, tree.leaves, o_b, Context(seed=rep, progress=False, verbosity=0),
                               bounce_rays=BOUNCE_RAYS, **kw)
                cpu = time.process_time() - c0
                v = np.concatenate([r.trunk, r.leaves_front, r.leaves_back]).astype(np.float64)
                rms = float(np.sqrt(np.mean((v[sub] - ref) ** 2)))
                bakes.append({"backend": b, "repeat": rep, "seconds": r.seconds, "cpu_seconds": cpu,
                              "queries": r.rays_cast, "queries_per_cpu_s": r.rays_cast / cpu,
                              "queries_per_s": r.rays_cast / r.seconds, "rays": r.rays, "points": r.points,
                              "primary_rays": r.primary_rays, "rms": rms})
                log(f"bake {b}: {r.seconds:.2f} s, {r.rays} rays/point, {r.rays_cast / r.seconds / 1e6:.2f} M q/s, "
                    f"RMS {100 * rms:.2f} %")
                # the peak: occlusion queries alone, the same points and ray count, 2 threads
                sc = ao.build_scene(tree.trunk, tree.leaves, device="gpu" if b == "gpu" else "cpu")
                t0, c0 = time.perf_counter(), time.process_time()
                _, _, q, _ = ao.accessibility(sc, pts.origins, pts.axes, rays=r.rays, sampling="lattice",
                                              rng=np.random.default_rng(rep), max_distance=md, bias=bias,
                                              transmit=np.zeros(3), mode="stochastic", threads=2)
                sec, cpu = time.perf_counter() - t0, time.process_time() - c0
                peaks.append({"backend": b, "repeat": rep, "seconds": sec, "cpu_seconds": cpu, "queries": q,
                              "queries_per_s": q / sec, "queries_per_cpu_s": q / cpu})
                log(f"peak occlusion {b}: {q / sec / 1e6:.2f} M q/s")
                builds.append(build_once(obj, tmp / f"{b}.glb", b))
                log(f"build {b}: {builds[-1]['wall_s']:.2f} s wall, stages "
                    + ", ".join(f"{k} {v:.2f}" for k, v in builds[-1]["times"].items() if v > 0.005))
    load1 = os.getloadavg()
    out = {"preset": args.preset, "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                       "load_average_before": load0, "load_average_after": load1,
                       "embree3_extension": fast.available()},
           "tree": {"points": bakes[0]["points"], "slots": len(origins),
                    "triangles": int(tree.trunk.n_faces + tree.leaves.n_faces),
                    "leaf_transmittance": kw.get("leaf_transmittance")},
           "bakes": bakes, "peaks": peaks, "builds": builds}
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out))


def _med(rows, key, backend):
    vals = [r[key] for r in rows if r["backend"] == backend]
    return float(np.median(vals)) if vals else float("nan")


def markdown(d) -> str:
    m = d["machine"]
    bakes, peaks, builds = d["bakes"], d["peaks"], d["builds"]
    backends = [b for b in BACKENDS if any(r["backend"] == b for r in bakes)]
    lines = [f"`bench/bench_ao_speed.py` (`bench/ao_speed.json`): the `{d.get('preset', 'paper')}` build's tree "
             f"({d['tree']['triangles']:,} triangles, {d['tree']['points']:,} points), the two casting paths "
             f"interleaved in one run, medians of {len(bakes) // max(len(backends), 1)}; load average "
             f"{m['load_average_before'][0]:.1f} before, {m['load_average_after'][0]:.1f} after "
             "(2 vCPUs shared with other work: compare the paths by their ratios).", "",
             "| path | AO s (CPU s) | rays/point | M queries/s (per CPU s) | RMS vs 4096 rays | peak occlusion M q/s (per CPU s) | bound s (CPU s) | AO / bound: wall (CPU) |",
             "|---|---|---|---|---|---|---|---|"]
    for b in backends:
        sec, rays, qps = _med(bakes, "seconds", b), _med(bakes, "rays", b), _med(bakes, "queries_per_s", b)
        peak = _med(peaks, "queries_per_s", b)
        ref_b = b if b == "gpu" else [x for x in backends if x != "gpu"][-1]  # the GPU against its own peak
        bound = d["tree"]["points"] * rays / _med(peaks, "queries_per_s", ref_b)
        bound_cpu = d["tree"]["points"] * rays / _med(peaks, "queries_per_cpu_s", ref_b)
        cpu = _med(bakes, "cpu_seconds", b)
        lines.append(f"| {b} | {sec:.2f} ({_med(bakes, 'cpu_seconds', b):.2f}) | {rays:.0f} | {qps / 1e6:.2f} "
                     f"({_med(bakes, 'queries_per_cpu_s', b) / 1e6:.2f}) | {100 * _med(bakes, 'rms', b):.2f} % | "
                     f"{peak / 1e6:.2f} ({_med(peaks, 'queries_per_cpu_s', b) / 1e6:.2f}) | {bound:.2f} ({bound_cpu:.2f}) | "
                     f"{sec / bound:.2f} ({cpu / bound_cpu:.2f}) |")
    lines += ["", "The bound is points x rays / the compiled path's peak occlusion rate (issue #25's "
              "definition; the peak: occlusion queries alone on the same points and rays, 2 threads), in wall "
              "and in CPU seconds; on a loaded machine the CPU figures are the steadier. The AO stage includes "
              "the pilot, the points and the scene. A query: embreex restarts one at each leaf a ray passes (about 1.1 "
              "per ray here), the compiled path passes the leaves inside one (one per ray), so compare rays, not "
              "queries; a `gpu` row (`--ao-device gpu`) is set against its own peak. Whole default build, a fresh "
              f"process each (`vegbake build {d.get('preset', 'paper')}.obj`; its leaf stage is the bake cache's hit, or a miss where the "
              "source changed):", "",
              "| path | wall s (CPU s) | " + " | ".join(k for k in builds[0]["times"]) + " |",
              "|---|---|" + "---|" * len(builds[0]["times"])]
    for b in backends:
        rows = [r for r in builds if r["backend"] == b]
        lines.append(f"| {b} | {np.median([r['wall_s'] for r in rows]):.2f} ({np.median([r['cpu_s'] for r in rows]):.2f}) | "
                     + " | ".join(f"{np.median([r['times'][k] for r in rows]):.2f}" for k in builds[0]["times"])
                     + " |")
    if "embreex" in backends and "embree3" in backends:
        a, c = "embreex", "embree3"
        lines += ["", f"Compiled / embreex, same run: AO stage {_med(bakes, 'seconds', c) / _med(bakes, 'seconds', a):.2f}x "
                  f"the time ({_med(bakes, 'cpu_seconds', c) / _med(bakes, 'cpu_seconds', a):.2f}x the CPU time), build {np.median([r['wall_s'] for r in builds if r['backend'] == c]) / np.median([r['wall_s'] for r in builds if r['backend'] == a]):.2f}x."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
