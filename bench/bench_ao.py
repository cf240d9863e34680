"""Benchmark of the AO bake: RMS error against a 4096-ray reference vs bake time.

Run from the repository root::

    python bench/bench_ao.py [--quick]

Writes ``bench/ao.json`` and ``docs/ao_accuracy.png``.  The error is the RMS over
RGB and over a random subset of baked points (trunk vertices, leaf fronts, leaf
backs) of ``bake_ao`` at each setting minus an unsmoothed 4096-ray stratified
reference at the same points.  Variants: ray count x sampling x smoothing, on
the ``demo`` example tree; then the default settings (and the ray count that
fits the 10 s budget) on the ``paper`` example for time, rays/s and RMS.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vegbake.bake import ao  # noqa: E402
from vegbake.examples import generate  # noqa: E402
from vegbake.pipeline import Context  # noqa: E402

REFERENCE_RAYS = 4096


def reference(trunk, leaves, n_points: int, seed: int):
    """Subset indices into the baked points and their 4096-ray accessibility."""
    opt = ao.AOOptions()
    max_distance, bias = ao.ray_lengths(trunk, leaves, opt)
    origins, axes = ao.sample_points(trunk, leaves, bias)
    rng = np.random.default_rng(seed)
    sub = np.sort(rng.choice(len(origins), n_points, replace=False))
    t0 = time.perf_counter()
    ref, _, cast = ao.accessibility(ao.build_scene(trunk, leaves), origins[sub], axes[sub], rays=REFERENCE_RAYS,
                                    sampling="stratified", rng=rng, max_distance=max_distance, bias=bias,
                                    transmit=ao.leaf_hit_transmittance(ao.DEFAULT_LEAF_TRANSMITTANCE))
    return sub, ref, time.perf_counter() - t0


def run(trunk, leaves, options, sub, ref, seed=0):
    result = ao.bake_ao(trunk, leaves, options, Context(seed=seed, progress=False))
    baked = np.concatenate([result.trunk, result.leaves_front, result.leaves_back])[sub]
    n_points = trunk.n_vertices + 2 * leaves.n_vertices
    return {
        "sampling": options.sampling,
        "smoothing": options.smoothing,
        "rays": options.rays,
        "seconds": round(result.seconds, 4),
        "rms": float(np.sqrt(np.mean((baked - ref) ** 2))),
        "rms_green": float(np.sqrt(np.mean((baked[:, 1] - ref[:, 1]) ** 2))),
        "rays_cast": result.rays_cast,
        "primary_rays": n_points * options.rays,
        "queries_per_s": result.rays_cast / result.seconds,
        "primary_rays_per_s": n_points * options.rays / result.seconds,
    }


def tree_stats(trunk, leaves):
    return {"trunk_vertices": trunk.n_vertices, "trunk_triangles": trunk.n_faces,
            "leaf_vertices": leaves.n_vertices, "leaf_triangles": leaves.n_faces,
            "baked_points": trunk.n_vertices + 2 * leaves.n_vertices}


def chart(results, default, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(7.5, 5))
    variants = sorted({(r["sampling"], r["smoothing"]) for r in results})
    for sampling, smoothing in variants:
        rows = sorted((r for r in results if (r["sampling"], r["smoothing"]) == (sampling, smoothing)),
                      key=lambda r: r["rays"])
        line, = ax.plot([r["seconds"] for r in rows], [100 * r["rms"] for r in rows], marker="o", ms=3,
                        label=f"{sampling}, smoothing {smoothing}", ls="-" if smoothing == 0 else "--")
        for r in rows:
            if sampling == "sobol" and smoothing == 0:
                ax.annotate(str(r["rays"]), (r["seconds"], 100 * r["rms"]), textcoords="offset points",
                            xytext=(4, 4), fontsize=7, color=line.get_color())
    # mark the default on its own sweep point (a separate timed run of the same setting
    # differs only by timing noise, which would put the star beside its line)
    same = [r for r in results if (r["sampling"], r["smoothing"], r["rays"])
            == (default["sampling"], default["smoothing"], default["rays"])]
    if same:
        default = {**default, "seconds": same[0]["seconds"], "rms": same[0]["rms"]}
    ax.plot([default["seconds"]], [100 * default["rms"]], marker="*", ms=16, color="k", ls="none",
            label=f"default ({default['sampling']}, {default['rays']} rays, smoothing {default['smoothing']})")
    ax.axhline(2.0, color="grey", lw=0.8, ls=":")
    ax.text(min(r["seconds"] for r in results), 2.05, "2 % target", fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_yticks([1, 1.5, 2, 3, 5, 7, 10, 15])
    ax.set_xticks([0.1, 0.2, 0.5, 1, 2, 5, 10, 20])
    ax.set_xlabel("bake time, s (demo tree, %d points)" % default["points"])
    ax.set_ylabel("RMS error vs 4096-ray reference, %")
    ax.set_title("AO accuracy vs time (labels: rays per point)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer settings, no paper run")
    parser.add_argument("--json", default=str(ROOT / "bench" / "ao.json"))
    parser.add_argument("--png", default=str(ROOT / "docs" / "ao_accuracy.png"))
    args = parser.parse_args(argv)

    defaults = ao.AOOptions()
    out = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "load_average": os.getloadavg()},
           "defaults": dataclasses.asdict(defaults), "reference_rays": REFERENCE_RAYS}

    # --- variants on a mid-size tree -------------------------------------------------------
    ex = generate("demo", seed=0)
    trunk, leaves = ex.trunk, ex.leaves
    sub, ref, t_ref = reference(trunk, leaves, 400, seed=1)
    out["demo"] = {"tree": tree_stats(trunk, leaves), "reference_points": len(sub),
                   "reference_seconds": t_ref}
    ray_counts = [8, 32, 128] if args.quick else [8, 16, 32, 64, 128, 256]
    variants = [("random", 0), ("stratified", 0), ("stratified", 1), ("sobol", 0), ("sobol", 1)]
    results = []
    for sampling, smoothing in variants:
        for rays in ray_counts:
            row = run(trunk, leaves, dataclasses.replace(defaults, rays=rays, sampling=sampling,
                                                         smoothing=smoothing), sub, ref)
            results.append(row)
            print(f"demo {sampling:10s} smoothing={smoothing} rays={rays:4d} {row['seconds']:7.2f} s "
                  f"rms={100 * row['rms']:.2f}%", flush=True)
    default_row = run(trunk, leaves, defaults, sub, ref)
    default_row["points"] = out["demo"]["tree"]["baked_points"]
    out["demo"]["variants"] = results
    out["demo"]["default"] = default_row
    print(f"demo default {default_row['seconds']:.2f} s rms={100 * default_row['rms']:.2f}%", flush=True)
    chart(results, default_row, Path(args.png))

    # --- plain 1-ring averaging (no normal weight, no noise guard), for comparison ----------
    plain = []
    for rays in (16, 64):
        options = dataclasses.replace(defaults, rays=rays, smoothing=0)
        result = ao.bake_ao(trunk, leaves, options, Context(seed=0, progress=False))
        _, bias = ao.ray_lengths(trunk, leaves, options)
        for passes in (0, 1, 2):
            parts = [ao.smooth_vertex_values(m.positions, m.faces, v, passes, weld_tolerance=bias)
                     for m, v in ((trunk, result.trunk), (leaves, result.leaves_front),
                                  (leaves, result.leaves_back))]
            baked = np.concatenate(parts)[sub]
            plain.append({"rays": rays, "passes": passes,
                          "rms": float(np.sqrt(np.mean((baked - ref) ** 2)))})
            print(f"demo plain smoothing rays={rays} passes={passes} rms={100 * plain[-1]['rms']:.2f}%",
                  flush=True)
    out["demo"]["plain_smoothing"] = plain

    # --- max_distance=None: fraction of the bounding-box diagonal (same seed, 16 rays) -------
    diagonal = ao.ray_lengths(trunk, leaves, defaults)[0] / ao.MAX_DISTANCE_FRACTION
    baked, rows = {}, []
    for fraction in (1.0, 0.5, 0.25):
        options = dataclasses.replace(defaults, rays=16, max_distance=fraction * diagonal)
        result = ao.bake_ao(trunk, leaves, options, Context(seed=0, progress=False))
        baked[fraction] = np.concatenate([result.trunk, result.leaves_front, result.leaves_back])
        rows.append({"fraction": fraction, "seconds": result.seconds, "rays_cast": result.rays_cast,
                     "rms_vs_unlimited": float(np.sqrt(np.mean((baked[fraction] - baked[1.0]) ** 2))),
                     "mean_shift_vs_unlimited": float(np.mean(baked[fraction] - baked[1.0]))})
        print(f"demo max_distance {fraction} x diagonal: {result.seconds:.2f} s, "
              f"rms vs unlimited {100 * rows[-1]['rms_vs_unlimited']:.3f}%", flush=True)
    out["demo"]["max_distance"] = rows

    # --- the paper-size tree at the defaults (and at the 10 s budget) --------------------
    if not args.quick:
        ex = generate("paper", seed=0)
        trunk, leaves = ex.trunk, ex.leaves
        sub, ref, t_ref = reference(trunk, leaves, 200, seed=2)
        out["paper"] = {"tree": tree_stats(trunk, leaves), "reference_points": len(sub),
                        "reference_seconds": t_ref, "runs": []}
        for options in [defaults, dataclasses.replace(defaults, rays=32)]:
            row = run(trunk, leaves, options, sub, ref)
            out["paper"]["runs"].append(row)
            print(f"paper {options.sampling} rays={options.rays} {row['seconds']:.2f} s "
                  f"rms={100 * row['rms']:.2f}% {row['queries_per_s'] / 1e6:.2f} M queries/s "
                  f"{row['primary_rays_per_s'] / 1e6:.2f} M primary rays/s", flush=True)
    out["machine"]["load_average_end"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.json} and {args.png}")


if __name__ == "__main__":
    main()
