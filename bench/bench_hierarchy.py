"""Hierarchy accuracy on a generator we did not write: the ez-tree corpus, before and after.

Generates every preset ez-tree 1.1.0 ships with 3 seeds (tools/eztree/generate.mjs), builds
each tree (load, segment, hierarchy, wind) and measures against the generator's own truth
(vegbake/metrics.py): parent and level right (logical branches), leaves on the right
branch, the worst child-base gap from the true parent's surface and the worst stretch of a
segment's ring-centre line in the numpy oracle at wind strength 3 (times 0-17.9 s), plus
the hierarchy stage's time.  The "before" figures (bench/hierarchy_before.json) were
measured with the same metrics on main at c43e36d, before issue 7's changes.

Prints the table and writes bench/hierarchy.json.

Run: python bench/bench_hierarchy.py [--preset NAME]...
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def measure(entry):
    from corpus import load_truth
    from vegbake import metrics
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(entry.obj, LoadOptions(), ctx)
    t0 = time.perf_counter()
    tree = hierarchy(tree, HierarchyOptions(), ctx)
    t_h = time.perf_counter() - t0
    tree = wind(tree, WindOptions(noise_size=32), ctx)
    truth = load_truth(entry.truth, tree)
    h = metrics.hierarchy_scores(tree, truth)
    lf = metrics.leaf_scores(tree, truth)
    gap = metrics.true_tear_gaps(tree, truth, strength=3.0)
    st = metrics.true_stretch(tree, truth, strength=3.0)
    own, _, _ = metrics.own_tear_gaps(tree, strength=3.0)
    return {
        "preset": entry.preset, "seed": entry.seed, "logical_branches": h["n_logical"],
        "branches_found": h["n_found"], "segments": truth.n_segments,
        "trunk_triangles": int(tree.trunk.n_faces),
        "parent": round(100 * h["parent_frac"], 2), "level": round(100 * h["level_frac"], 2),
        "leaf": round(100 * lf["leaf_frac"], 2), "tear": round(100 * float(gap.max()), 4),
        "stretch": round(100 * float(st.max()), 2), "own_gap": round(100 * float(own.max()), 4),
        "ambiguous": ctx.counts.get("ambiguous_parents", 0), "orphans": ctx.counts["orphans"],
        "far_leaves": ctx.counts.get("far_leaves", 0), "hierarchy_s": round(t_h, 4),
    }


def main():
    from corpus import generate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append", default=[])
    args = ap.parse_args()
    before = {(r["preset"], r["seed"]): r
              for r in json.loads((HERE / "hierarchy_before.json").read_text())["trees"]}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        corpus = generate(tmp, presets=args.preset or None)
        t_gen = time.perf_counter() - t0
        rows = [measure(e) for e in corpus]
    print(f"ez-tree corpus: {len(rows)} trees generated in {t_gen:.2f} s")
    head = ("| preset | seed | branches | parent % before -> after | level % | leaf % "
            "| tear % of height | stretch % | hierarchy s |")
    print(head)
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        b = before.get((r["preset"], r["seed"]), {})

        def ba(key, fmt):
            old = f"{b[key]:{fmt}}" if key in b else "?"
            return f"{old} -> {r[key]:{fmt}}"

        print(f"| {r['preset']} | {r['seed']} | {r['logical_branches']} | {ba('parent', '.1f')} "
              f"| {ba('level', '.1f')} | {ba('leaf', '.1f')} | {ba('tear', '.3f')} "
              f"| {ba('stretch', '.1f')} | {r['hierarchy_s']:.3f} |")
    worst = {k: (min if k in ("parent", "level", "leaf") else max)(r[k] for r in rows)
             for k in ("parent", "level", "leaf", "tear", "stretch")}
    print("worst over the corpus: " + ", ".join(f"{k} {v}" for k, v in worst.items()))
    out = {"trees": rows, "worst": worst, "generate_s": t_gen,
           "command": "python bench/bench_hierarchy.py"}
    (HERE / "hierarchy.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
