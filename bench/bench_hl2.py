"""HL2 bake: error against per-direction transmission vs bake time.

Sweeps the fit-direction grid, the thickness-kernel rank (SVD and levels) and the
map size on the procedural leaf; measures the fast path against the brute-force
per-texel convolution on a 64x64 crop and what the horizon shadows change.
Writes bench/hl2.json and docs/hl2_accuracy.png.

    python bench/bench_hl2.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vegbake.bake.hl2 import (HL2Options, bake_hl2, convolve_transmittance, evaluate_hl2,  # noqa: E402
                              hemisphere_directions, horizon_tangents, kernel_basis, kernel_radius,
                              project_irradiance, transmitted_bruteforce, transmitted_reference)
from vegbake.bake.leafset import make_leaf_bake, procedural_hl2_inputs  # noqa: E402

DEFAULT = HL2Options()
TEST_GRID = (24, 12)          # test directions (distinct from every fit grid below)


def timed(fn, repeat=3):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def rms(rec, ref, inside):
    d = (rec - ref)[:, inside].astype(np.float64)
    r = ref[:, inside].astype(np.float64)
    return float(np.sqrt(np.sum(d * d) / np.sum(r * r)))


def reference(inp, grid, options=DEFAULT):
    dirs, _, az = hemisphere_directions(*grid)
    ref = transmitted_reference(inp["normals"], inp["height"], inp["thickness"], inp["mask"],
                                inp["texel_mm"], inp["slab"], dirs, az, grid[0], options)
    return dirs, ref


def bake(inp, options):
    return bake_hl2(inp["normals"], inp["height"], inp["thickness"], inp["mask"], inp["texel_mm"],
                    inp["slab"], options)


def point(inp, options, dirs, ref, repeat=3):
    t, c = timed(lambda: bake(inp, options), repeat)
    return {"seconds_one_side": t, "rms": rms(evaluate_hl2(c, dirs), ref, inp["mask"] > 0.5)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sweeps (for a smoke test)")
    ap.add_argument("--json", default=str(ROOT / "bench" / "hl2.json"))
    ap.add_argument("--png", default=str(ROOT / "docs" / "hl2_accuracy.png"))
    ap.add_argument("--chart-only", action="store_true", help="redraw the chart from --json")
    args = ap.parse_args(argv)
    if args.chart_only:
        chart(json.loads(Path(args.json).read_text()), args.png)
        return
    quick = args.quick
    size = 512
    res = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "python": platform.python_version(), "numpy": np.__version__},
           "default": asdict(DEFAULT), "default_size": size, "test_grid": list(TEST_GRID),
           "metric": "relative RMS of sum_i c_i (l.b_i) against per-direction transmitted light "
                     "(clamp + shadow, rank-8 SVD kernels over 65 thickness samples), over texels with alpha > 0.5 and a "
                     f"{TEST_GRID[0]}x{TEST_GRID[1]} equal-solid-angle grid of back-hemisphere directions"}
    t_start = time.perf_counter()
    inp = procedural_hl2_inputs(size, 0, side="front")
    print(f"bench: reference at {size} ({TEST_GRID[0] * TEST_GRID[1]} directions)...", flush=True)
    dirs, ref = reference(inp, TEST_GRID)

    # 1. fit-direction grid
    grids = [(4, 2), (6, 3), (8, 4), (12, 6), (16, 8)] if not quick else [(6, 3), (12, 6)]
    res["directions"] = []
    for g in grids:
        p = point(inp, replace(DEFAULT, n_azimuth=g[0], n_elevation=g[1]), dirs, ref)
        p.update({"n_azimuth": g[0], "n_elevation": g[1], "n_directions": g[0] * g[1]})
        res["directions"].append(p)
        print(f"bench: directions {g[0]}x{g[1]}: rms {100 * p['rms']:.3f}%  "
              f"{p['seconds_one_side']:.3f} s", flush=True)

    # 2. thickness kernels
    ranks = [("svd", r) for r in (1, 2, 3, 4, 6)] + [("levels", r) for r in (2, 4, 8, 16)]
    if quick:
        ranks = [("svd", 2), ("svd", 4), ("levels", 4)]
    whole = procedural_hl2_inputs(1024, 0, side="front")
    box = (slice(560, 624), slice(480, 544))
    crop = {k: (v[box] if isinstance(v, np.ndarray) else v) for k, v in whole.items()}
    lt = whole["thickness"][whole["mask"] > 0]          # the bake's basis: whole-leaf range
    th = horizon_tangents(crop["height"], crop["texel_mm"], DEFAULT.n_azimuth)
    e, _ = project_irradiance(crop["normals"], tan_horizon=th, mask=crop["mask"],
                              n_azimuth=DEFAULT.n_azimuth, n_elevation=DEFAULT.n_elevation)
    tc = crop["thickness"]
    radius = kernel_radius(float(lt.max()), crop["texel_mm"], crop["slab"])
    print("bench: brute-force 64x64 crop of the 1024 leaf...", flush=True)
    brute = transmitted_bruteforce(e, tc, crop["texel_mm"], crop["slab"], radius)
    res["kernels"] = []
    for method, r in ranks:
        o = replace(DEFAULT, kernel_method=method, kernel_rank=r)
        p = point(inp, o, dirs, ref)
        basis = kernel_basis(lt.min(), lt.max(), crop["texel_mm"], crop["slab"], rank=r,
                             method=method, radius=radius, thickness_values=lt)
        fast = convolve_transmittance(e, tc, basis, crop["slab"])
        p.update({"method": method, "rank": r,
                  "fast_vs_brute_max": float(np.abs(fast - brute).max() / np.abs(brute).max()),
                  "fast_vs_brute_rms": float(np.sqrt(np.mean((fast - brute) ** 2) / np.mean(brute ** 2)))})
        res["kernels"].append(p)
        print(f"bench: kernels {method} {r}: rms {100 * p['rms']:.3f}%  fast/brute max "
              f"{100 * p['fast_vs_brute_max']:.3f}%  {p['seconds_one_side']:.3f} s", flush=True)

    # 3. shadows: what they change and what they cost
    _, ref_flat = reference(inp, TEST_GRID, replace(DEFAULT, shadows=False))
    inside = inp["mask"] > 0.5
    p = point(inp, replace(DEFAULT, shadows=False), dirs, ref)
    res["shadows"] = {
        "transmitted_change_rms": rms(ref_flat, ref, inside),
        "transmitted_change_max": float(np.abs(ref_flat - ref)[:, inside].max() / ref[:, inside].max()),
        "no_shadow_bake_vs_shadowed_reference": p,
        "no_shadow_bake_vs_unshadowed_reference": point(inp, replace(DEFAULT, shadows=False), dirs,
                                                        ref_flat, repeat=1),
    }
    print(f"bench: shadows change the transmitted light by {100 * res['shadows']['transmitted_change_rms']:.2f}% "
          f"RMS; unshadowed bake {100 * p['rms']:.2f}% vs the shadowed reference", flush=True)

    # 4. map sizes (error with a lighter test grid at 1024), full make_leaf_bake timings
    res["sizes"] = []
    for s in ((256, 512, 1024) if not quick else (128, 256)):
        grid = TEST_GRID if s <= 512 else (16, 8)
        si = inp if s == size else procedural_hl2_inputs(s, 0, side="front")
        d_s, r_s = (dirs, ref) if s == size else reference(si, grid)
        p = point(si, DEFAULT, d_s, r_s)
        rep = {}
        t_make, _ = timed(lambda: make_leaf_bake(s, 0, report=rep), 2 if s >= 1024 else 3)
        hl2_s = sum(v["total_s"] for v in rep["hl2"].values())
        p.update({"size": s, "test_grid": list(grid), "make_leaf_bake_s": t_make,
                  "hl2_both_sides_s": hl2_s, "procedural_maps_s": rep["maps_s"],
                  "stages_one_side": rep["hl2"]["front_510nm"]})
        res["sizes"].append(p)
        print(f"bench: size {s}: rms {100 * p['rms']:.3f}%  HL2 both sides {hl2_s:.3f} s  "
              f"make_leaf_bake {t_make:.3f} s", flush=True)
    res["seconds"] = time.perf_counter() - t_start

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    chart(res, args.png)
    print(f"bench: wrote {args.json} and {args.png} in {res['seconds']:.0f} s")


def chart(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=110)
    d = res["directions"]
    ax.plot([p["seconds_one_side"] for p in d], [100 * p["rms"] for p in d], "o-",
            label="fit directions (azimuths x bands)")
    for p in (d[0], d[-1]):
        ax.annotate(f"{p['n_azimuth']}x{p['n_elevation']}", (p["seconds_one_side"], 100 * p["rms"]),
                    textcoords="offset points", xytext=(4, 6), fontsize=7, color="C0")
    for method, mark in (("svd", "s-"), ("levels", "^-")):
        k = [p for p in res["kernels"] if p["method"] == method]
        if k:
            ax.plot([p["seconds_one_side"] for p in k], [100 * p["rms"] for p in k], mark,
                    label=f"thickness kernels, {method} rank")
            for p in k:
                ax.annotate(str(p["rank"]), (p["seconds_one_side"], 100 * p["rms"]),
                            textcoords="offset points", xytext=(3, -10 if method == "svd" else 5),
                            fontsize=7, color="C1" if method == "svd" else "C2")
    s = res["sizes"]
    ax.plot([p["seconds_one_side"] for p in s], [100 * p["rms"] for p in s], "d--",
            label="map size (default options)")
    for p in s:
        ax.annotate(f"{p['size']}px", (p["seconds_one_side"], 100 * p["rms"]),
                    textcoords="offset points", xytext=(4, 4), fontsize=7)
    dflt = [p for p in s if p["size"] == res["default_size"]]
    if dflt:
        ax.plot(dflt[0]["seconds_one_side"], 100 * dflt[0]["rms"], "*", ms=16, color="crimson",
                label=f"default ({res['default']['n_azimuth']}x{res['default']['n_elevation']}, "
                      f"svd {res['default']['kernel_rank']}, {res['default_size']}px)")
    ax.axhline(3.0, color="grey", lw=0.8, ls=":")
    ax.text(0.99, 3.05, "3% target ", fontsize=7, color="grey", va="bottom", ha="right",
            transform=ax.get_yaxis_transform())
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(fmt)
        axis.set_minor_formatter(NullFormatter())
    ax.set_yticks([1, 1.5, 2, 3, 5, 10])
    ax.set_ylim(0.8, 12)
    ax.set_xlabel("bake time, one side (s, this machine)")
    ax.set_ylabel("HL2 relative RMS error (%)")
    ax.set_title("HL2 translucency bake: error vs time (procedural leaf, 510 nm)\n"
                 "labels: fit grid, kernel rank, map size; sweeps at 512 px", fontsize=9)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


if __name__ == "__main__":
    main()
