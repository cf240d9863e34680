"""Issue #25's charts from the benches' own JSON (nothing is re-measured here): docs/forest_speed.png.

Four panels, each from the file its bench wrote:

* the `paper` build's stages, each round of ``bench/speed.json`` (bench_speed.py): the default
  build, ``--lods 1`` and ``--lods 1 --no-ao``, stacked stage seconds and the wall time;
* every stage's CPU seconds against triangles (``bench/bigtree_cpu.json``, else the wall
  seconds of ``bench/bigtree.json``; bench_bigtree.py), log-log, with the fitted exponents;
* trees per minute of `vegbake batch` against workers, beside the serial loop and 0.9 N times
  one worker's rate (``bench/batch.json``, bench_batch.py);
* the bake cache (``bench/cache.json``, bench_cache.py): the leaf stage cold, warm and off, and
  100 up-to-date trees skipped by `vegbake batch` against `vegbake stale`.

Run: python bench/speed_charts.py [--out docs/forest_speed.png].
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
STAGES = ("load", "hierarchy", "wind", "leaf", "bark", "ao", "lod", "export")


def _load(name):
    p = HERE / name
    return json.loads(p.read_text()) if p.exists() else None


def stages_panel(ax, speed):
    p = speed["paper"]
    bars = []
    for label, rows in (("defaults", p["runs"]), ("--lods 1", p.get("one_level", [])),
                        ("--lods 1 --no-ao", p["no_ao"])):
        for i, r in enumerate(rows):
            bars.append((f"{label}, round {i + 1}", r))
    colours = dict(zip(STAGES, ["#8c564b", "#9467bd", "#1f77b4", "#2ca02c", "#bcbd22", "#d62728", "#ff7f0e",
                                "#7f7f7f"]))
    y = np.arange(len(bars))
    left = np.zeros(len(bars))
    for k in STAGES:
        w = np.array([r["times"].get(k, 0.0) for _, r in bars])
        ax.barh(y, w, left=left, color=colours[k], label=k)
        left += w
    ax.scatter([r["wall_s"] for _, r in bars], y, marker="|", s=300, color="k", label="wall (fresh process)")
    ax.axvline(5.0, color="k", ls=":", lw=1)
    ax.text(5.0, len(bars) - 0.4, " 5 s target", fontsize=7, va="top")
    ax.set_yticks(y, [b for b, _ in bars], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("seconds (stages overlap: the AO runs beside hierarchy, wind and bark)")
    la = speed["load_average_before"][0], speed["load_average_after"][0]
    ax.set_title(f"`paper` build's stages (bench_speed, load {la[0]:.1f} -> {la[1]:.1f})", fontsize=9)
    ax.legend(fontsize=6, ncol=3, loc="lower right")


def scaling_panel(ax, big):
    """Per-stage CPU seconds where the series has them (bigtree_cpu.json, session 9), else wall."""
    cpu = _load("bigtree_cpu.json")
    if cpu and cpu.get("cpu_exponents"):
        big, key, exps, what = cpu, "cpu_times", cpu["cpu_exponents"], "CPU seconds"
    else:
        key, exps, what = "times", big["exponents"], "seconds"
    tri = np.array([s["triangles"] for s in big["series"]], float)
    for k in ("ao", "lod", "load", "hierarchy", "wind", "export"):
        if k not in exps:
            continue
        t = np.array([s[key].get(k, np.nan) for s in big["series"]], float)
        ax.loglog(tri, t, "o-", ms=3, label=f"{k} (exponent {exps.get(k, float('nan')):.2f})")
    total = np.array([sum(s[key].values()) if key == "cpu_times" else s["wall_s"] for s in big["series"]], float)
    ax.loglog(tri, total, "k--", lw=1, label="all stages" if key == "cpu_times" else "wall")
    ax.loglog(tri, total[0] * tri / tri[0], color="0.7", lw=1, label="linear from 1 copy")
    ax.set_xlabel("triangles (copies of `paper` side by side)")
    ax.set_ylabel(what)
    la = big["load_average_before"][0], big["load_average_after"][0]
    lods = f", --lods {big['series_lods']}" if big.get("series_lods") is not None else ""
    ax.set_title(f"stage {what} vs triangles (bench_bigtree{lods}, load {la[0]:.0f}-{la[1]:.0f})", fontsize=9)
    ax.legend(fontsize=6)


def batch_panel(ax, batch):
    rows = batch["batch"]
    n = np.array([r["workers"] for r in rows])
    rate = np.array([r["trees_per_minute"] for r in rows])
    ax.plot(n, rate, "o-", label="vegbake batch (dask worker processes)")
    ax.plot(n, 0.9 * n * rate[0], ":", color="0.5", label="0.9 N x one worker (target)")
    ax.axhline(batch["loop"]["trees_per_minute"], color="0.5", lw=1, label="loop (AO on every vCPU)")
    serial = batch.get("serial_loop")  # one AO thread per tree (bench_batch since session 9)
    base = serial or batch["loop"]
    name = "serial loop" if serial else "loop"
    if serial:
        ax.axhline(serial["trees_per_minute"], color="k", lw=1, label="serial loop (one AO thread)")
    ax.axhline(1.8 * base["trees_per_minute"], color="k", ls=":", lw=1, label=f"1.8x the {name} (target)")
    ax.set_xticks(n)
    ax.set_xlabel(f"workers ({batch['cpus']} vCPUs)")
    ax.set_ylabel("trees per minute")
    ax.set_title(f"batch scaling (bench_batch, {batch['trees']} trees, {batch['options']})", fontsize=9)
    cores = _load("cores.json")
    if cores and cores.get("rounds") and "dask_x_loop" in cores["rounds"][0]:
        med = lambda k: float(np.median([r[k] for r in cores["rounds"]]))  # noqa: E731
        la = cores["load_average_before"][0], cores["load_average_after"][0]
        ax.text(0.98, 0.55, f"bench_cores, one run (load {la[0]:.1f}-{la[1]:.1f}):\n"
                f"2 processes' ceiling x{med('numpy'):.2f} (numpy), x{med('python'):.2f} (python)\n"
                f"batch, 2 workers x{med('dask_x_loop'):.2f} the loop; 2 plain processes x{med('plain_x_loop'):.2f}",
                transform=ax.transAxes, ha="right", fontsize=6)
    ax.legend(fontsize=6)


def cache_panel(ax, cache):
    leaf = cache["leaf_cache"]["rows"]
    labels, vals = [], []
    for k in ("off", "cold", "warm"):
        if k in leaf:
            labels.append(f"leaf stage, cache {k}")
            vals.append([r["leaf_s"] for r in leaf[k]])
    up = cache["up_to_date"]
    labels += [f"{up['trees']} up-to-date trees: vegbake batch", f"{up['trees']} up-to-date trees: vegbake stale"]
    vals += [up["batch_s"], up["stale_s"]]
    y = np.arange(len(labels))
    ax.barh(y, [float(np.median(v)) for v in vals], color="#1f77b4")
    for i, v in enumerate(vals):
        ax.scatter(v, [i] * len(v), color="k", s=8, zorder=3)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("seconds (bars: median; dots: each round)")
    ax.set_title(f"nothing done twice (bench_cache, load {cache['load_before'][0]:.1f})", fontsize=9)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "forest_speed.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    panels = ((stages_panel, "speed.json"), (scaling_panel, "bigtree.json"), (batch_panel, "batch.json"),
              (cache_panel, "cache.json"))
    for ax, (draw, name) in zip(axes.ravel(), panels):
        data = _load(name)
        if data is None:
            ax.set_axis_off()
            ax.text(0.5, 0.5, f"bench/{name} not written yet", ha="center")
            continue
        draw(ax, data)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
