"""Welded trunks: the ez-tree corpus welded into one surface (manifold3d), against its truth.

Generates the ez-tree corpus (every preset ez-tree 1.1.0 ships, 3 seeds; or a subset with
``--preset``/``--seed``), welds each tree's tubes (tests/welded_corpus.py; ``--mode joined``:
each tube with its parent and children, where the generator joined them, the corpus the
targets are measured on; ``union``: all tubes at once, so that unrelated branches that cross
are glued) and builds both the separate and the welded tree (load, hierarchy, wind).  Per
tree it measures, separate and welded:

* parents right per logical branch and leaves on the right logical branch
  (vegbake/metrics_weld.py: a piece stands for the logical branch holding most of its area;
  for the separate tree the stricter vegbake/metrics.py scores),
* the worst junction gap from the TRUE parent's animated surface (strength 3, times 0-17.9 s;
  welded: every vertex where a child's triangles meet its parent's; separate: base rings),
* the worst stretch of a branch piece (ring-centre lines of the true segments),
* the worst length change of any trunk edge and the share above 5 %,
* the hierarchy + wind time, welded over separate (interleaved, medians of ``--repeat``).

Prints a table and writes bench/welded.json (``joined``) or bench/welded_union.json.

Run: python bench/bench_welded.py [--mode joined|union] [--preset "Oak Medium"]... [--seed 1]...
[--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def _stages(path):
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(path, LoadOptions(), ctx)
    t0 = time.perf_counter()
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=32), ctx)
    return tree, time.perf_counter() - t0, ctx


def measure(entry, welded, repeat=1):
    import corpus
    import welded_corpus
    from vegbake import metrics
    from vegbake import metrics_weld as mw

    t_sep, t_wel = [], []
    for _ in range(repeat):
        sep, ts, _ = _stages(entry.obj)
        wel, tw, ctx = _stages(welded.obj)
        t_sep.append(ts)
        t_wel.append(tw)
    gs = corpus.load_truth(entry.truth, sep)
    gw = welded_corpus.load_truth(welded, wel)
    hs = metrics.hierarchy_scores(sep, gs)
    hw = mw.weld_hierarchy_scores(wel, gw)
    es, ew = mw.edge_stretch(sep), mw.edge_stretch(wel)
    row = {
        "name": entry.name, "pieces": wel.branches.n_branches, "logical": hw["n_logical"],
        "levels_sep": sep.branches.n_levels, "levels_welded": wel.branches.n_levels,
        "parents_sep": hs["parent_frac"], "parents_welded": hw["parent_frac"],
        "area_right_welded": hw["area_right"], "crossing_branches": hw["n_crossing"],
        "parents_welded_clear": hw["parent_frac_clear"],
        "leaves_sep": metrics.leaf_scores(sep, gs)["leaf_frac"],
        "leaves_welded": mw.weld_leaf_scores(wel, gw)["leaf_frac"],
        "junction_sep": float(metrics.true_tear_gaps(sep, gs).max()),
        "junction_welded": float(mw.weld_junction_gaps(wel, gw).max()),
        "stretch_sep": float(metrics.true_stretch(sep, gs).max()),
        "stretch_welded": float(mw.weld_stretch(wel, gw).max()),
        "edge_sep": float(es.max()), "edge_welded": float(ew.max()),
        "edge_over5_welded": float((ew > 0.05).mean()),
        "edge_welded_no_crossing": float(ew[~mw.crossing_edges(wel, gw)].max()),
        "time_sep": statistics.median(t_sep), "time_welded": statistics.median(t_wel),
        # a level held still by the stretch limit would make every wind figure look good
        "amplitude_scale_welded": ctx.counts.get("amplitude_scale"),
    }
    row["time_ratio"] = row["time_welded"] / max(row["time_sep"], 1e-12)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append")
    ap.add_argument("--seed", action="append", type=int)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--mode", choices=("joined", "union"), default="joined")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    out = args.out or str(HERE / ("welded.json" if args.mode == "joined" else "welded_union.json"))
    import corpus
    import welded_corpus

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        entries = corpus.generate(Path(tmp) / "ez", presets=args.preset, seeds=args.seed)
        for e in entries:
            w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "welded", mode=args.mode)
            r = measure(e, w, args.repeat)
            rows.append(r)
            print(f"{r['name']:22s} pieces {r['pieces']:4d}/{r['logical']:4d} "
                  f"parents {r['parents_sep']:.3f}/{r['parents_welded']:.3f} "
                  f"(clear {r['parents_welded_clear']:.3f}, {r['crossing_branches']} crossing) "
                  f"leaves {r['leaves_sep']:.3f}/{r['leaves_welded']:.3f} "
                  f"junction {100 * r['junction_sep']:.3f}/{100 * r['junction_welded']:.3f} % "
                  f"stretch {100 * r['stretch_sep']:.2f}/{100 * r['stretch_welded']:.2f} % "
                  f"edge {100 * r['edge_sep']:.1f}/{100 * r['edge_welded']:.1f} % "
                  f"(>5 %: {100 * r['edge_over5_welded']:.2f} %) "
                  f"time x{r['time_ratio']:.2f} amplitude x"
                  + ",".join(f"{a:.2f}" for a in r["amplitude_scale_welded"] or ()), flush=True)
    Path(out).write_text(json.dumps(rows, indent=1) + "\n")
    # min / median / max of each welded column and the trees that meet issue 20's target
    targets = {"parents_welded": (">=", 0.995), "leaves_welded": (">=", 0.99),
               "junction_welded": ("<=", 1e-3), "stretch_welded": ("<=", 0.01),
               "edge_welded": ("<=", 0.05), "time_ratio": ("<=", 3.0)}
    for k, (op, lim) in targets.items():
        v = np.array([r[k] for r in rows])
        met = int((v >= lim).sum() if op == ">=" else (v <= lim).sum())
        print(f"{k:18s} min {v.min():.4g} median {np.median(v):.4g} max {v.max():.4g}; "
              f"{met}/{len(v)} trees {op} {lim:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
