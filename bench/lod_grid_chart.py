"""The impostor's view grid, cost against accuracy (#21, docs/lod.md "The view grid"), charted
from bench_impostor_criteria.py's JSON (nothing is re-measured here): docs/lod_grid_chart.png.

    python bench/lod_grid_chart.py [--criteria bench/impostor_criteria_grids.json] \\
        [--out docs/lod_grid_chart.png]

Per tree, one line through its grids (the variants of the run: 12 x 12, 16 x 16 and 20 x 20
views), four panels:

* accuracy against bytes: the impostor's atlases (PNG bytes in the file) against the best
  rung's worst criterion over its limit (``min`` over the heights of ``max(C1 / 0.05, C2 / 2,
  C3 / 0.15, C4 / 1.5)``, C2 the worse of pixels and surface): at or under 1 the impostor
  passes there;
* C3 and C4 at 22.6 px against the views per side, with their limits;
* the bake's seconds against the views per side (one process, the load in the JSON).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def worst_over_limit(row: dict, limits: dict) -> float:
    """``max`` over C1-C4 of the row's value over its limit (C2: pixels and surface)."""
    c2 = max(row["c2_pixels"], row["c2_surface"])
    return max(row["c1"] / limits["c1"], c2 / limits["c2"], row["c3"] / limits["c3"],
               row["c4"] / limits["c4"])


def series(data: dict):
    """``{tree: [(views, atlas bytes, bake s, best ratio, {px: row}) ...]}`` sorted by views."""
    limits = data["limits"]
    out = {}
    for tree, res in data["trees"].items():
        pts = []
        for v in res["variants"].values():
            rows = {float(r["pixels"]): r for r in v["rows"]}
            best = min(worst_over_limit(r, limits) for r in rows.values())
            pts.append((int(v["views"]), int(v["atlasBytes"]), float(v["bakeSeconds"]), best, rows))
        out[tree.replace("eztree:", "")] = sorted(pts)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--criteria", type=Path, default=HERE / "impostor_criteria_grids.json")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "lod_grid_chart.png")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = json.loads(args.criteria.read_text())
    lim = data["limits"]
    s = series(data)
    fig, ax = plt.subplots(1, 4, figsize=(17, 4.2))
    for tree, pts in s.items():
        v = [p[0] for p in pts]
        line, = ax[0].plot([p[1] / 1e6 for p in pts], [p[3] for p in pts], "o-", label=tree)
        for p in pts:
            ax[0].annotate(f"{p[0]}", (p[1] / 1e6, p[3]), fontsize=7, xytext=(3, 3),
                           textcoords="offset points")
        for c, a in (("c3", ax[1]), ("c4", ax[2])):
            a.plot(v, [p[4].get(22.6, {}).get(c, float("nan")) for p in pts], "o-",
                   color=line.get_color(), label=tree)
        ax[3].plot(v, [p[2] for p in pts], "o-", color=line.get_color(), label=tree)
    ax[0].axhline(1.0, color="k", lw=0.8, ls="--")
    ax[0].set(xlabel="impostor atlases, MB in the file (labels: views per side)",
              ylabel="best rung (32 / 22.6 / 16 px): worst criterion / limit",
              title="accuracy against bytes (<= 1 passes)")
    ax[1].axhline(lim["c3"], color="k", lw=0.8, ls="--")
    ax[1].set(xlabel="views per side", ylabel="C3 at 22.6 px", title="C3 (limit 0.15)")
    ax[2].axhline(lim["c4"], color="k", lw=0.8, ls="--")
    ax[2].set(xlabel="views per side", ylabel="C4 at 22.6 px", title="C4 (limit 1.5)")
    load, after = data.get("load", [0, 0, 0]), data.get("load_after", data.get("load", [0]))
    ax[3].set(xlabel="views per side", ylabel="bake seconds",
              title=f"bake time (one process, load {load[0]:.1f}-{after[0]:.1f})")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")
    for tree, pts in s.items():
        for p in pts:
            print(f"{tree:14s} {p[0]:2d}x{p[0]:<2d} atlases {p[1]:9d} B  bake {p[2]:6.1f} s  "
                  f"best worst/limit {p[3]:.2f}  " + "  ".join(
                      f"{h:g}px C1 {r['c1']:.3f} C2 {r['c2_pixels']:.2f}/{r['c2_surface']:.2f} "
                      f"C3 {r['c3']:.3f} C4 {r['c4']:.2f}" for h, r in sorted(p[4].items(),
                                                                             reverse=True)))


if __name__ == "__main__":
    main()
