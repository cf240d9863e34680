"""The AO pilot's margin: how far below the 2 % limit must its target sit, with 1000 or 2000 points?

The default bake's ray count comes from a pilot (``vegbake.bake.ao.cast.auto_rays``) that
aims at ``AOOptions.target_rms`` below the 2 % RMS limit, because its ray count scatters from
seed to seed (its points are a random subset).  This bench measures, per tree, the error a bake
lands at for each pilot seed, without baking whole trees:

* a fixed random subset of ``--ref`` slots and their 4096-ray product reference (bench_ao.Bench);
* the error of the bake's estimator (lattice, roulette, as the build casts) against it on that
  subset at a grid of ray counts (``--curve-seeds`` independent randomisations each), fitted as
  ``log e = a - alpha log N`` (the bake's error at N rays, whatever the points: the same
  estimator at every point);
* the pilot's ray count for ``--seeds`` seeds, each pilot configuration (points, target), and
  so the error each seed's bake would land at: its worst case and median over seeds, and the
  rays (the time of the bake) its median picks;
* with ``--bake``, whole default bakes (``bake_ao``, the build's seed) with the old pilot
  (1000 points, 1.75 %) and the new default (``PILOT_POINTS``, ``AOOptions.target_rms``),
  interleaved ``--bake-repeats`` times: rays, RMS against the reference subset, AO CPU seconds;
* with ``--classes``, the error per slot class (trunk, leaf fronts, leaf backs) at three ray
  counts and the ray split between the classes that reaches the target with the fewest rays
  (each class its own count, the overall mean squared error held), against one count for all.

Run: python bench/bench_ao_pilot.py [--trees paper large oak_medium] [--seeds 16] [--bake]; writes
bench/ao_pilot.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_ao import Bench  # noqa: E402

from vegbake.bake import ao  # noqa: E402
from vegbake.bake.ao import pilot as pilot_mod  # noqa: E402

#: (pilot points, target RMS) pairs measured; the first is the default before this bench.
CONFIGS = ((1000, 0.0175), (2000, 0.0175), (2000, 0.018), (2000, 0.0185), (2000, 0.019),
           (4000, 0.0185), (4000, 0.019))
#: ``--quick-configs``: the 2000-point pilot (session 8's) against 8000 points and the default
#: (None: ``pilot.pilot_points``, 8000 on ``paper``, a sixteenth of a smaller tree's slots) for the
#: second level (the first stays on PILOT_LO_POINTS) at three targets.
QUICK_CONFIGS = ((2000, 0.0185), (8000, 0.0185), (8000, 0.019), (8000, 0.0195), (None, 0.019), (None, 0.0195))


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def cast_kw(b: Bench) -> dict:
    """The build's casting options for this tree (bake_ao's, AOOptions defaults)."""
    o = ao.AOOptions()
    return dict(sampling=o.sampling, max_distance=float(b.max_distance), bias=float(b.bias),
                transmit=b.transmit, max_layers=int(o.max_layers), min_throughput=float(o.min_throughput),
                mode=o.transmission, threads=int(o.threads))


def curve(b: Bench, grid, seeds: int) -> dict:
    """RMS against the reference of the bake's estimator at each ray count of ``grid``."""
    kw = cast_kw(b)
    rows = []
    for n in grid:
        errs = []
        for s in range(seeds):
            v, _, _, _ = ao.accessibility(b.scene, b.origins[b.sub], b.axes[b.sub], rays=int(n),
                                          rng=np.random.default_rng(1000 + 17 * s + int(n)), **kw)
            errs.append(float(np.sqrt(np.mean((v - b.ref) ** 2))))
        rows.append({"rays": int(n), "rms": float(np.sqrt(np.mean(np.square(errs)))), "rms_seeds": errs})
    x = np.log([r["rays"] for r in rows])
    y = np.log([r["rms"] for r in rows])
    slope, icpt = np.polyfit(x, y, 1)
    return {"rows": rows, "alpha": float(-slope), "log_a": float(icpt)}


def error_at(c: dict, rays) -> np.ndarray:
    return np.exp(c["log_a"] - c["alpha"] * np.log(np.asarray(rays, np.float64)))


def pilots(b: Bench, seeds: int) -> dict:
    """Each configuration's ray count for each seed."""
    kw = cast_kw(b)
    out = {}
    for pts, target in CONFIGS:
        rays, cpu = [], 0.0
        for s in range(seeds):
            c0 = time.process_time()
            p = ao.auto_rays(b.scene, b.origins, b.axes, target, rng=np.random.default_rng(s), sample=pts, **kw)
            cpu += time.process_time() - c0
            rays.append(int(p["rays"]))
        out[f"{pts}:{target}"] = {"points": pts, "target_rms": target, "rays": rays,
                                  "pilot_cpu_seconds_mean": cpu / seeds}
    return out


def bakes(b: Bench, repeats: int, seeds=(0,)) -> dict:
    """Whole default bakes with the pilot before (2000 points, 1.85 %, its estimates not kept: the
    code of main before the reuse, the same rays and bits) and the new default, interleaved, at
    each build seed of ``seeds`` (the build's own is 0)."""
    old = (2000, 0.0185, False)
    new = (pilot_mod.PILOT_POINTS, ao.AOOptions().target_rms, True)
    out = {"old": [], "new": []}
    keep = pilot_mod.PILOT_POINTS, pilot_mod.REUSE
    try:
        for _ in range(repeats):
            for seed in seeds:
                for key, (pts, target, reuse) in (("old", old), ("new", new)):
                    pilot_mod.PILOT_POINTS, pilot_mod.REUSE = pts, reuse
                    r = b.ours(target_rms=target, seed=seed)
                    row = {k: r[k] for k in ("rays", "rms", "seconds", "cpu_seconds", "queries", "primary_rays")}
                    out[key].append({**row, "seed": seed, "reused_points": r["pilot"].get("reused_points", 0)})
                    log(f"{b.name} {key} seed {seed}: {row['rays']} rays, {100 * row['rms']:.3f} %, "
                        f"{row['primary_rays'] / 1e6:.2f} M primary rays, {row['cpu_seconds']:.1f} CPU s")
    finally:
        pilot_mod.PILOT_POINTS, pilot_mod.REUSE = keep
    out["old_config"], out["new_config"] = list(old), list(new)
    return out


def per_class(b: Bench, grid, target: float, seeds: int = 3) -> dict:
    """RMS per slot class at each ray count of ``grid``; the best split of rays between classes."""
    from scipy.optimize import brentq, minimize

    kw = cast_kw(b)
    n_t, n_l = b.trunk.n_vertices, b.leaves.n_vertices
    cls = np.where(b.sub < n_t, 0, np.where(b.sub < n_t + n_l, 1, 2))
    every = np.arange(len(b.origins))
    share = np.bincount(np.where(every < n_t, 0, np.where(every < n_t + n_l, 1, 2)), minlength=3) / len(every)
    rms = np.zeros((len(grid), 3))
    for gi, n in enumerate(grid):
        sq = np.zeros(3)
        for s in range(seeds):
            v, _, _, _ = ao.accessibility(b.scene, b.origins[b.sub], b.axes[b.sub], rays=int(n),
                                          rng=np.random.default_rng(77 + s + 100 * int(n)), **kw)
            e2 = ((v - b.ref) ** 2).mean(axis=1)
            sq += [e2[cls == c].mean() if (cls == c).any() else 0.0 for c in range(3)]
        rms[gi] = np.sqrt(sq / seeds)
    fits = [np.polyfit(np.log(grid), np.log(np.maximum(rms[:, c], 1e-12)), 1) for c in range(3)]

    def err(c, n):
        return np.exp(fits[c][1] + fits[c][0] * np.log(n))

    def total(ns):
        return np.sqrt(sum(share[c] * err(c, ns[c]) ** 2 for c in range(3)))

    uniform = brentq(lambda n: total([n] * 3) - target, 4, 1e5)
    best = minimize(lambda ln: sum(share[c] * np.exp(ln[c]) for c in range(3)), np.log([uniform] * 3),
                    constraints=[{"type": "eq", "fun": lambda ln: total(np.exp(ln)) - target}])
    split = np.exp(best.x)
    return {"classes": ["trunk", "leaf fronts", "leaf backs"], "slot_share": share.tolist(), "grid": list(map(int, grid)),
            "rms": rms.tolist(), "alpha": [float(-f[0]) for f in fits], "target_rms": target,
            "uniform_rays": float(uniform), "split_rays": split.tolist(),
            "split_vs_uniform": float(sum(share * split) / uniform)}


def run_tree(name: str, n_ref: int, seeds: int, curve_seeds: int, bake_repeats: int = 0,
             classes: bool = False, bake_seeds=(0,), bake_only: bool = False) -> dict:
    t0 = time.perf_counter()
    b = Bench(name, n_ref)
    log(f"{name}: {len(b.origins)} slots, reference on {n_ref} in {time.perf_counter() - t0:.1f} s")
    if bake_only:
        return {"tree": name, "slots": len(b.origins), "reference_slots": n_ref,
                "bakes": bakes(b, bake_repeats, bake_seeds)}
    pil = pilots(b, seeds)
    allrays = [r for p in pil.values() for r in p["rays"]]
    lo, hi = min(allrays), max(allrays)
    grid = np.unique(np.round(np.geomspace(0.9 * lo, 1.1 * hi, 5)).astype(int))
    c = curve(b, grid, curve_seeds)
    log(f"{name}: curve alpha {c['alpha']:.3f}: " + ", ".join(f"{r['rays']} rays {100 * r['rms']:.2f} %"
                                                             for r in c["rows"]))
    for p in pil.values():
        e = error_at(c, p["rays"])
        p.update(rms_worst=float(e.max()), rms_median=float(np.median(e)), rms_best=float(e.min()),
                 rays_median=float(np.median(p["rays"])), rays_min=int(min(p["rays"])),
                 rays_max=int(max(p["rays"])))
    base = pil[f"{CONFIGS[0][0]}:{CONFIGS[0][1]}"]
    for p in pil.values():
        p["rays_vs_default"] = p["rays_median"] / base["rays_median"]
    out = {"tree": name, "slots": len(b.origins), "reference_slots": n_ref, "curve": c, "pilots": pil}
    if classes:
        out["classes"] = per_class(b, [int(r["rays"]) for r in c["rows"][::2]], ao.AOOptions().target_rms)
        log(f"{name}: per class " + json.dumps(out["classes"]))
    if bake_repeats:
        out["bakes"] = bakes(b, bake_repeats, bake_seeds)
        log(f"{name}: bakes " + "; ".join(f"{k} " + ", ".join(f"{r['rays']} rays {100 * r['rms']:.2f} % "
                                                            f"{r['cpu_seconds']:.1f} CPU s" for r in out["bakes"][k])
                                          for k in ("old", "new")))
    return out


def markdown(res: dict) -> str:
    la = res["load_average_before"][0], res["load_average_after"][0]
    c0 = res.get("configs", CONFIGS)[0]
    head = ["| tree | pilot points | target | rays: median (min-max) | "
            f"x rays of {c0[0]} @ {100 * c0[1]:.2f} % | "
            "bake RMS: median / worst over seeds | pilot CPU s |", "|---|---|---|---|---|---|---|"]
    rows = []
    for t in res["trees"]:
        for p in t.get("pilots", {}).values():
            rows.append(f"| `{t['tree']}` | {p['points']} | {100 * p['target_rms']:.2f} % | "
                        f"{p['rays_median']:.0f} ({p['rays_min']}-{p['rays_max']}) | {p['rays_vs_default']:.3f} | "
                        f"{100 * p['rms_median']:.2f} / {100 * p['rms_worst']:.2f} % | "
                        f"{p['pilot_cpu_seconds_mean']:.2f} |")
    bk = [t for t in res["trees"] if "bakes" in t]
    bake_rows = []
    if bk:
        bake_rows = ["Whole bakes at build seeds (`bake_ao`, all slots, before and after interleaved; "
                     f"{len(bk[0]['bakes']['old'])} bakes each; CPU s min / max):", "",
                     "| tree | pilot | rays | RMS vs reference | AO CPU s | AO wall s |", "|---|---|---|---|---|---|"]
        for t in bk:
            for key in ("old", "new"):
                rs = t["bakes"][key]
                pts, target = t["bakes"][f"{key}_config"][:2]
                for seed in sorted({r.get("seed", 0) for r in rs}):
                    at = [r for r in rs if r.get("seed", 0) == seed]
                    cpu = [r["cpu_seconds"] for r in at]
                    wall = [r["seconds"] for r in at]
                    bake_rows.append(f"| `{t['tree']}` | {pts} points, {100 * target:.2f} %"
                                     f"{', kept' if key == 'new' else ''}, seed {seed} | {at[0]['rays']} | "
                                     f"{100 * at[0]['rms']:.2f} % | {min(cpu):.2f} / {max(cpu):.2f} | "
                                     f"{min(wall):.2f} / {max(wall):.2f} |")
        bake_rows.append("")
    cl = [t for t in res["trees"] if "classes" in t]
    class_rows = []
    if cl:
        class_rows = ["Rays per slot class (trunk, leaf fronts, leaf backs; each class its own count, the "
                      "overall error held at the target):", "",
                      "| tree | slot shares | RMS per class at each ray count | best split / one count for all |",
                      "|---|---|---|---|"]
        for t in cl:
            k = t["classes"]
            per = "; ".join(f"{n}: " + " / ".join(f"{100 * x:.2f}" for x in r) + " %" for n, r in zip(k["grid"], k["rms"]))
            class_rows.append(f"| `{t['tree']}` | " + " / ".join(f"{x:.2f}" for x in k["slot_share"]) + f" | {per} | "
                              + " / ".join(f"{x:.0f}" for x in k["split_rays"]) + f" rays against {k['uniform_rays']:.0f}: "
                              f"{k['split_vs_uniform']:.3f}x |")
        class_rows.append("")
    curves = "; ".join(f"`{t['tree']}` " + ", ".join(f"{r['rays']}: {100 * r['rms']:.2f} %" for r in t["curve"]["rows"])
                       + f" (alpha {t['curve']['alpha']:.2f})" for t in res["trees"] if "curve" in t)
    return "\n".join([
        f"`bench/bench_ao_pilot.py` (`bench/ao_pilot.json`), one run, load average {la[0]:.1f} before, "
        f"{la[1]:.1f} after. Per tree a fixed subset of {res['trees'][0]['reference_slots']} slots against "
        f"the 4096-ray product reference; the bake's estimator (lattice, roulette) on that subset at five ray "
        f"counts ({res['curve_seeds']} randomisations each) gives its RMS against rays: {curves}. Each pilot "
        f"configuration run with {res['seeds']} seeds; a seed's bake RMS is that curve at the rays its pilot "
        "picked.", "", *head, *rows, "", *bake_rows, *class_rows])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", default=["paper", "large", "oak_medium"])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--ref", type=int, default=2000, help="reference slots per tree")
    ap.add_argument("--curve-seeds", type=int, default=3)
    ap.add_argument("--bake", action="store_true", help="also whole bakes, old pilot against the new default")
    ap.add_argument("--bake-repeats", type=int, default=2)
    ap.add_argument("--bake-seeds", type=int, nargs="+", default=[0], help="build seeds of the bakes")
    ap.add_argument("--bake-only", action="store_true", help="only the whole bakes (with --bake)")
    ap.add_argument("--classes", action="store_true", help="also the error and best ray split per slot class")
    ap.add_argument("--quick-configs", action="store_true", help="only QUICK_CONFIGS (2000 against 8000 points)")
    ap.add_argument("--json", default=str(HERE / "ao_pilot.json"))
    args = ap.parse_args(argv)
    global CONFIGS
    if args.quick_configs:
        CONFIGS = QUICK_CONFIGS
    res = {"load_average_before": os.getloadavg(), "seeds": args.seeds, "curve_seeds": args.curve_seeds,
           "configs": [list(c) for c in CONFIGS], "trees": []}
    for name in args.trees:
        res["trees"].append(run_tree(name, args.ref, args.seeds, args.curve_seeds,
                                     args.bake_repeats if args.bake else 0, args.classes, tuple(args.bake_seeds),
                                     args.bake_only and args.bake))
    res["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    print(markdown(res))
    return res


if __name__ == "__main__":
    main()
