"""Forks on a second generator: Blender's Sapling Tree Gen against its own truth (issue 20).

Builds every tree of a Sapling corpus (``tools/sapling/generate.py``: Debian's Blender 3.4
Sapling add-on, its presets and seeds; or the trees committed under ``tests/data/sapling``)
through load, hierarchy and wind, and measures against the generator's truth
(``tests/sapling.py``, ``vegbake/metrics.py``), wind strength 3 at 21 times in 0-20 s:

* parents right per logical branch (splits count) and the wrong ones by truth kind,
* leaves on the right logical branch,
* the worst junction of any kind against the TRUE parent's animated surface, % of height,
* the worst ring-centre stretch of a branch piece and the worst length change of any trunk
  edge (``metrics.edge_change``), and the stems found.

Welded trees (``*_skin``: Sapling's curves skinned into one connected mesh by Blender's Skin
modifier, ``tools/sapling/skin.py``) are measured through the welded path
(``vegbake/metrics_weld.py``).

Prints the table (markdown) and writes ``bench/sapling.json``.

Run: python bench/bench_sapling.py [--dir CORPUS_DIR] [--committed] [--name STEM]...
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

#: Times (s) of the oracle: 21 in 0-20 s.
TIMES = tuple(float(t) for t in np.linspace(0.0, 20.0, 21))


def measure(entry):
    """Scores of one separate Sapling tree (a :class:`sapling.SaplingTree`)."""
    import sapling
    from vegbake import metrics

    t0 = time.perf_counter()
    tree, truth, ctx = sapling.build(entry)
    t_build = time.perf_counter() - t0
    kinds = sapling.kinds(entry.truth)
    h = metrics.hierarchy_scores(tree, truth)
    lf = metrics.leaf_scores(tree, truth)
    gap = metrics.true_tear_gaps(tree, truth, strength=3.0, times=TIMES)
    st = metrics.true_stretch(tree, truth, strength=3.0, times=TIMES)
    _, edge, _ = metrics.edge_change(tree, strength=3.0, times=TIMES)
    wrong = h["wrong_parent"]
    by_kind = {}
    for k in wrong:
        by_kind[str(kinds[k])] = by_kind.get(str(kinds[k]), 0) + 1
    return {
        "name": entry.name, "splines": int(truth.n_segments),
        "splits": int((kinds == "split").sum()), "logical": h["n_logical"],
        "parent": h["parent_frac"], "wrong_parent": wrong, "wrong_by_kind": by_kind,
        "leaf": lf["leaf_frac"], "leaves": lf["n_leaves"],
        "junction": float(gap.max()), "junction_branch": int(np.argmax(gap)),
        "junctions_over": int((gap > 1e-3).sum()),
        "stretch": float(st.max()), "edge": float(edge.max()),
        "edges_over": int((edge > 0.05).sum()), "stems": int(ctx.counts["roots"]),
        "impure": h["impure"], "missing": h["missing"], "build_s": round(t_build, 2),
    }


def measure_welded(entry):
    """Scores of one skinned (welded) Sapling tree through the welded metrics."""
    import sapling_skin
    from vegbake import metrics_weld as mw

    tree, truth, ctx = sapling_skin.build(entry)
    h = mw.weld_hierarchy_scores(tree, truth)
    lf = mw.weld_leaf_scores(tree, truth)
    gap = mw.weld_junction_gaps(tree, truth, strength=3.0, times=TIMES)
    st = mw.weld_stretch(tree, truth, strength=3.0, times=TIMES)
    edge = mw.edge_stretch(tree, strength=3.0, times=TIMES)
    return {
        "name": entry.name, "splines": int(truth.n_segments), "logical": h["n_logical"],
        "pieces": int(tree.branches.n_branches), "parent": h["parent_frac"],
        "wrong_parent": h["wrong_parent"], "leaf": lf["leaf_frac"],
        "junction": float(gap.max()), "stretch": float(st.max()), "edge": float(edge.max()),
        "edges_over": int((edge > 0.05).sum()), "stems": int(ctx.counts["roots"]),
    }


def _bold(v, ok):
    return v if ok else f"**{v}**"


def table(rows):
    """Markdown table of separate trees."""
    out = ["| tree | splines | splits | parents | leaves | junction (% of height) | stretch "
           "| trunk edge | stems |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        par = _bold(f"{100 * r['parent']:.2f} %", r["parent"] >= 0.995)
        leaf = _bold(f"{100 * r['leaf']:.2f} %", r["leaf"] >= 0.99)
        gap = _bold(f"{100 * r['junction']:.4f}", r["junction"] <= 1e-3)
        st = _bold(f"{100 * r['stretch']:.3f} %", r["stretch"] <= 0.01)
        edge = _bold(f"{100 * r['edge']:.2f} %", r["edge"] <= 0.05)
        out.append(f"| {r['name']} | {r['splines']} | {r.get('splits', '-')} | {par} | {leaf} "
                   f"| {gap} | {st} | {edge} | {r['stems']} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", action="append", default=[],
                    help="a corpus directory written by tools/sapling/generate.py or skin.py")
    ap.add_argument("--committed", action="store_true", help="the committed test trees")
    ap.add_argument("--name", action="append", default=[], help="only these trees (stems)")
    ap.add_argument("--out", default=str(HERE / "sapling.json"))
    args = ap.parse_args(argv)
    import tempfile

    import sapling

    entries = []
    tmp = tempfile.TemporaryDirectory()
    if args.committed or not args.dir:
        entries += sapling.unpack(Path(tmp.name) / "committed")
    for d in args.dir:
        entries += sapling._index(d)
    if args.name:
        entries = [e for e in entries if e.name in args.name]
    rows, wrows = [], []
    for e in entries:
        if e.name.endswith("_skin"):
            r = measure_welded(e)
            wrows.append(r)
        else:
            r = measure(e)
            rows.append(r)
        print(f"{r['name']:28s} parents {100 * r['parent']:.2f} % leaves {100 * r['leaf']:.2f} % "
              f"junction {100 * r['junction']:.4f} % stretch {100 * r['stretch']:.3f} % "
              f"edge {100 * r['edge']:.2f} % stems {r['stems']} "
              f"wrong {r.get('wrong_by_kind', len(r['wrong_parent']))}", flush=True)
        _write(args.out, rows, wrows)  # after every tree: a long run keeps what it measured
    tmp.cleanup()
    if rows:
        print(table(rows))
    if wrows:
        print(table(wrows))
    _write(args.out, rows, wrows)
    return 0


def _write(path, rows, wrows):
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(json.dumps({"separate": rows, "welded": wrows, "times": list(TIMES),
                               "strength": 3.0}, indent=1) + "\n")
    tmp.replace(path)


if __name__ == "__main__":
    raise SystemExit(main())
