"""The inter-leaf bounce from the AO's own rays against its separate 48-ray pass, on `paper`.

In one run, on the tree the default `paper` build bakes (its own leaf transmittance and
colour), one casting thread (CPU seconds are the cost; the build uses two), interleaved
``--repeats`` times:

* ``separate``: the AO (``bake_ao``, pilot, lattice, roulette) and then the bounce's own pass
  (``bake_bounce``: 48 cosine-distributed first-hit rays per leaf vertex and side), as
  before;
* ``from AO``: the AO with every ``stride``-th of each leaf point's rays recorded
  (``bounce_rays=48``: of those, the ones the roulette stops at their first leaf, cast as
  first-hit queries), the bounce weighted from those hits (``bounce_from_hits``).

Then, per leaf point, the CPU cost of the AO's cast with and without the record and of the
separate pass's 48 rays (8000 random leaf points, interleaved, minimum).  The same seed every
repeat (the same rays); the minimum over repeats is the figure least
disturbed by other processes.  Printed: CPU seconds of each part, Embree queries, whether the AO is the same bits, and the
bounce factor's error per leaf side against a reference of the same definition (1024
first-hit rays on ``--slots`` random leaf sides, the lattice shifted independently): RMS,
mean (bias) and the 95th percentile of the absolute error, for each way, with the mean
factor.  Run: python bench/bench_ao_bounce.py [--repeats N] [--slots N]; writes
bench/ao_bounce.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from vegbake.bake import ao  # noqa: E402
from vegbake.bake.ao import fast  # noqa: E402
from vegbake.bake.ao.points import unit  # noqa: E402
from vegbake.bake.ao.sampling import hemisphere_directions  # noqa: E402
from vegbake.bake.ao.scene import build_scene  # noqa: E402
from vegbake.bake.bounce import BOUNCE_RAYS, bake_bounce, bounce_from_hits, hit_light  # noqa: E402
from vegbake.pipeline import Context  # noqa: E402

REFERENCE_RAYS = 1024


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def paper_tree(tmp: Path):
    """The `paper` example read back by the build with its leaf set (AO off), and the AO's leaf options."""
    import subprocess

    from vegbake.bake.leafset import leaf_color, leaf_transmittance
    from vegbake.bake.stages import BakeOptions
    from vegbake.cli.build import build_tree

    obj = tmp / "paper.obj"
    subprocess.run([sys.executable, "-m", "vegbake", "example", str(obj), "--preset", "paper", "-q"],
                   check=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    tree = build_tree(str(obj), bake=BakeOptions(ao=False), ctx=Context(verbosity=0))
    kw = {}
    if tree.leaf is not None:
        kw = {"leaf_transmittance": float(leaf_transmittance(tree.leaf)),
              "leaf_color": tuple(float(x) for x in leaf_color(tree.leaf))}
    return tree, kw


def reference(tree, res, slots: np.ndarray, max_distance: float, bias: float) -> np.ndarray:
    """The bounce factor of leaf sides ``slots`` (0..2 n_leaf - 1: front, then back) from 1024 rays each."""
    leaves = tree.leaves
    n_leaf = leaves.n_vertices
    pos = np.asarray(leaves.positions, np.float64).reshape(-1, 3)
    nrm = unit(np.asarray(leaves.normals, np.float64).reshape(-1, 3))[0]
    v, side = slots % n_leaf, np.where(slots < n_leaf, 1.0, -1.0)[:, None]
    axes = side * nrm[v]
    origins = pos[v] + bias * axes
    scene = build_scene(tree.trunk, leaves, device="cpu")
    light = np.append(hit_light(leaves, res.leaves_front, res.leaves_back), 0.0)
    out = np.empty(len(slots))
    rng = np.random.default_rng(12345)
    for a in range(0, len(slots), 256):
        sl = slice(a, a + 256)
        d = hemisphere_directions(axes[sl], REFERENCE_RAYS, "lattice", rng)
        o = np.repeat(origins[sl].astype(np.float32), REFERENCE_RAYS, axis=0)
        prim = fast.first_hit(scene.fast, o, d, max_distance)
        leaf = np.where(prim >= scene.n_bark, prim - scene.n_bark, -1)
        out[sl] = light[leaf].reshape(-1, REFERENCE_RAYS).mean(axis=1)
    return out


def per_point_costs(tree, kw, res, max_distance: float, bias: float, repeats: int, n: int = 8000) -> dict:
    """CPU microseconds per leaf point of the AO's cast with and without the record, and of the separate
    pass's 48 first-hit rays, on ``n`` random leaf points, interleaved ``repeats`` times (minimum)."""
    from vegbake.bake.ao.cast import _ROULETTE_STEP, leaf_hit_transmittance

    pts = ao.bake_points(tree.trunk, tree.leaves, bias, max_distance=max_distance)
    leaf = np.unique(pts.slot_point[tree.trunk.n_vertices:])
    ids = np.sort(np.random.default_rng(3).choice(leaf, size=min(n, len(leaf)), replace=False))
    o, a = pts.origins[ids], pts.axes[ids]
    scene = build_scene(tree.trunk, tree.leaves, device="cpu")
    tau = float(np.max(leaf_hit_transmittance(kw.get("leaf_transmittance", ao.DEFAULT_LEAF_TRANSMITTANCE),
                                              kw.get("leaf_color", ao.DEFAULT_LEAF_COLOR))))
    rays = int(res.rays)
    stride = int(rays * (1 - tau) // BOUNCE_RAYS)
    cast = dict(n_bark=scene.n_bark, max_distance=max_distance, bias=bias, tau=tau, mode="stochastic", max_layers=8,
                roulette_step=_ROULETTE_STEP, rows=10)
    best = {"ao": np.inf, "ao + record": np.inf, "separate pass": np.inf}
    for _ in range(repeats):
        for way in best:
            rng = np.random.default_rng(5)
            c0 = time.process_time()
            if way == "separate pass":
                d = hemisphere_directions(a, BOUNCE_RAYS, "lattice", rng)
                fast.first_hit(scene.fast, np.repeat(o.astype(np.float32), BOUNCE_RAYS, axis=0), d, max_distance)
            else:
                fast.cast_counts(scene.fast, o, a, rays, "lattice", rng, **cast,
                                 **({"want": np.ones(len(ids), bool), "stride": stride} if way != "ao" else {}))
            best[way] = min(best[way], time.process_time() - c0)
    us = {k: 1e6 * v / len(ids) for k, v in best.items()}
    return {"points": len(ids), "rays": rays, "stride": stride, "tau": tau, "us_per_point": us,
            "record_us": us["ao + record"] - us["ao"]}


def errors(b: np.ndarray, slots: np.ndarray, ref: np.ndarray) -> dict:
    n_leaf = len(b)
    got = np.where(slots < n_leaf, b[slots % n_leaf, 0], b[slots % n_leaf, 1]).astype(np.float64)
    e = got - ref
    return {"rms": float(np.sqrt(np.mean(e * e))), "mean": float(e.mean()),
            "p95_abs": float(np.percentile(np.abs(e), 95)), "mean_factor": float(got.mean())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--slots", type=int, default=2000)
    ap.add_argument("--json", default=str(Path(__file__).resolve().parent / "ao_bounce.json"))
    args = ap.parse_args(argv)
    if not fast.has_cast_hits():
        sys.exit("bench_ao_bounce: the compiled AO extension (with first-hit records) is not built")
    import tempfile

    out: dict = {"load_average_before": os.getloadavg(), "threads": 1, "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        tree, kw = paper_tree(Path(tmp))
    opts = ao.AOOptions(threads=1)
    max_distance, bias = ao.ray_lengths(tree.trunk, tree.leaves, opts)
    n_leaf = tree.leaves.n_vertices
    slots = np.sort(np.random.default_rng(7).choice(2 * n_leaf, size=min(args.slots, 2 * n_leaf), replace=False))
    ref = None
    for rep in range(args.repeats):
        for way in ("separate", "from AO"):
            c0 = time.process_time()
            res = ao.bake_ao(tree.trunk, tree.leaves, opts, Context(verbosity=0),
                             bounce_rays=BOUNCE_RAYS if way == "from AO" else 0, **kw)
            c1 = time.process_time()
            if way == "separate":
                b = bake_bounce(tree.trunk, tree.leaves, res.leaves_front, res.leaves_back, max_distance=max_distance,
                                bias=bias, rng=np.random.default_rng(0), threads=1)
                bounce_rays = BOUNCE_RAYS
            else:
                b = bounce_from_hits(tree.leaves, res.leaves_front, res.leaves_back, res.bounce_hits)[res.bounce_rows]
                bounce_rays = float((res.bounce_hits != -2).sum(axis=1).mean())  # the rays recorded
            c2 = time.process_time()
            if ref is None:
                ref = reference(tree, res, slots, max_distance, bias)
            row = {"repeat": rep, "way": way, "ao_cpu_s": c1 - c0, "bounce_cpu_s": c2 - c1, "total_cpu_s": c2 - c0,
                   "ao_queries": int(res.rays_cast), "rays_per_point": int(res.rays), "bounce_rays": bounce_rays,
                   "ao_sha": __import__("hashlib").sha256(res.leaves_front.tobytes() + res.leaves_back.tobytes()
                                                         + res.trunk.tobytes()).hexdigest()[:12],
                   **errors(np.asarray(b), slots, ref)}
            out["rows"].append(row)
            log(f"{way:>9} rep {rep}: AO {row['ao_cpu_s']:.2f} + bounce {row['bounce_cpu_s']:.2f} = "
                f"{row['total_cpu_s']:.2f} CPU s, {row['ao_queries']} AO queries, {bounce_rays:.1f} bounce rays, "
                f"AO sha {row['ao_sha']}, bounce RMS {row['rms']:.4f} mean {row['mean']:+.4f} "
                f"p95 {row['p95_abs']:.4f} (factor {row['mean_factor']:.3f})")
    out["per_point"] = per_point_costs(tree, kw, res, max_distance, bias, max(3, args.repeats + 1))
    out["load_average_after"] = os.getloadavg()
    out["summary"] = {}
    for way in ("separate", "from AO"):
        rows = [r for r in out["rows"] if r["way"] == way]
        out["summary"][way] = {k: {"min": float(np.min([r[k] for r in rows])),
                                   "median": float(np.median([r[k] for r in rows]))}
                               for k in ("ao_cpu_s", "bounce_cpu_s", "total_cpu_s")}
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(f"load {out['load_average_before'][0]:.1f} -> {out['load_average_after'][0]:.1f}, one thread, "
          f"{len(slots)} leaf sides against {REFERENCE_RAYS}-ray first-hit references; the same seed every repeat")
    pp = out["per_point"]
    print(f"per leaf point ({pp['points']} points, {pp['rays']} rays, stride {pp['stride']}, tau {pp['tau']:.2f}; "
          f"CPU us, minimum of interleaved repeats): " + ", ".join(f"{k} {v:.1f}" for k, v in pp["us_per_point"].items())
          + f"; the record adds {pp['record_us']:.1f} us against the pass's {pp['us_per_point']['separate pass']:.1f}")
    sm = out["summary"]
    for k in ("ao_cpu_s", "bounce_cpu_s", "total_cpu_s"):
        a, b = sm["separate"][k], sm["from AO"][k]
        print(f"{k}: separate min {a['min']:.2f} median {a['median']:.2f}; from AO min {b['min']:.2f} "
              f"median {b['median']:.2f}; ratio of minima {b['min'] / max(a['min'], 1e-9):.3f}")
    print("| way | AO CPU s | bounce CPU s | total CPU s | AO queries | bounce rays/side | bounce RMS | mean | p95 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in out["rows"]:
        print(f"| {r['way']} | {r['ao_cpu_s']:.2f} | {r['bounce_cpu_s']:.2f} | {r['total_cpu_s']:.2f} | "
              f"{r['ao_queries']} | {r['bounce_rays']:.1f} | {r['rms']:.4f} | {r['mean']:+.4f} | {r['p95_abs']:.4f} |")


if __name__ == "__main__":
    main()
