"""What goes wrong on welded trees: the wrong parents and the worst trunk edges, classified.

For each welded ez-tree tree (tests/welded_corpus.py, joined; ``--preset``/``--seed`` pick a
subset) it builds the hierarchy (``--edges``: and the wind) and prints, per tree:

* the wrong logical branches (vegbake/metrics_weld.py) by class: ``fused-into-parent`` (no
  piece of its own: the arm that carried its parent on), ``fused-into-*`` (its area inside a
  child's, a sibling's or another's piece), ``split-k-sliver/small/big`` (k first pieces, the
  smallest under 2 % / 15 % / more of its area), ``parent=sibling/child/grandparent/uncle/
  other`` (one first piece hung from that relative), ``root`` (a stem that is not the trunk);
* with ``--edges``, the trunk edges changing by more than 5 % (strength 3) by class: across a
  cut between child and parent, across a cut between other pieces (nested cuts, siblings),
  inside a blend band, elsewhere in a piece; ``[micro]``: shorter than 0.1 % of the height;
* with ``--terms`` too, which level's data makes the 20 worst of them change
  (:func:`edge_terms`).

Run: python bench/welded_errors.py [--preset "Oak Small"]... [--seed 1]... [--edges [--terms]] [-v]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def parent_classes(tree, truth, verbose=False):
    """Class of every wrong logical branch (module docstring), ``{class: count}``."""
    from vegbake import metrics_weld as mw
    from vegbake.metrics import logical_branches

    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    lp, _, area = mw.piece_logical(tree, truth)
    par = tree.branches.parent
    par_l = np.where(par >= 0, lp[np.maximum(par, 0)], -1)
    hp = np.where(truth.parent >= 0, logical[np.maximum(truth.parent, 0)], -1)
    out: dict[str, int] = {}
    for L in mw.weld_hierarchy_scores(tree, truth)["wrong_parent"]:
        P = hp[L]
        pieces = np.nonzero(lp == L)[0]
        if not len(pieces):
            host = lp[int(np.argmax(area[:, L]))]
            k = ("fused-into-parent" if host == P else "fused-into-child" if hp[host] == L
                 else "fused-into-sibling" if hp[host] == P else "fused-into-other")
        else:
            firsts = pieces[par_l[pieces] != L]
            if len(firsts) > 1:
                share = np.sort(area[firsts, L] / area[:, L].sum())[0]
                k = f"split-{len(firsts)}-" + ("sliver" if share < 0.02 else
                                              "small" if share < 0.15 else "big")
            else:
                q = par_l[firsts[0]] if len(firsts) else -2
                k = ("root" if q == -1 else "parent=sibling" if hp[q] == P else
                     "parent=child" if hp[q] == L else "parent=grandparent" if q == hp[P]
                     else "parent=uncle" if P >= 0 and hp[P] >= 0 and hp[q] == hp[P]
                     else "parent=other")
        if verbose:
            print(f"    logical {L} (true parent {P}): {k}, pieces {pieces.tolist()}")
        out[k] = out.get(k, 0) + 1
    return out


def edge_classes(tree):
    """Trunk edges over 5 % at strength 3 by class (module docstring), and the worst."""
    from vegbake import metrics_weld as mw
    from vegbake.wind.weld_blend import blend_length

    es = mw.edge_stretch(tree)
    e = mw.trunk_edges(tree)
    br = tree.branches
    vb = br.vertex_branch
    pos = tree.trunk.positions
    l0 = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
    band = blend_length(br)
    wd = np.where(np.isfinite(br.weld_dist), br.weld_dist, np.inf) if br.weld_dist is not None \
        else np.full(len(vb), np.inf)
    a, b = e[:, 0], e[:, 1]
    cls = np.full(len(e), "in-piece", object)
    cls[(wd[a] < band[vb[a]]) | (wd[b] < band[vb[b]])] = "in-piece-blend-band"
    cross = vb[a] != vb[b]
    pc = (br.parent[vb[a]] == vb[b]) | (br.parent[vb[b]] == vb[a])
    cls[cross & pc] = "cut child-parent"
    cls[cross & ~pc] = "cut other"
    micro = l0 < 1e-3 * tree.height
    cls[micro] = np.array([c + " [micro]" for c in cls[micro]], object)
    u, c = np.unique(cls[es > 0.05], return_counts=True)
    i = int(np.argmax(es))
    return {str(k): int(n) for k, n in zip(u, c)}, float(es[i]), str(cls[i])


def edge_terms(tree, top=20):
    """Which level's data makes each of the ``top`` worst trunk edges (over 5 %) change.

    For each edge, the level whose weight, row and curve offset copied from one end to the
    other removes most of its length change (strength 3, the oracle's times); ``same row``:
    both ends on the same branch at that level (a weight step along it: the blend's ramp of
    the parent's weight from its value at the vertex's projection on the parent to the one at
    the child's attachment, or the child's own), ``other row``: different branches there.

    Returns
    -------
    counts : dict
        ``{"level k same row" | "level k other row": edges}``.
    worst : tuple
        ``(change, change with that level equalised, level, |delta w| per level, l0 / height)``
        of the worst edge.
    """
    from vegbake import metrics_weld as mw
    from vegbake.metrics_oracle import CHECK_TIMES, _displace, oracle_params

    es = mw.edge_stretch(tree)
    e = mw.trunk_edges(tree)
    bad = np.argsort(-es)[:int(min(top, (es > 0.05).sum()))]
    if not len(bad):
        return {}, None
    w = tree.wind
    p = oracle_params(tree, 3.0, None)
    pos = tree.trunk.positions
    a, b = e[bad, 0], e[bad, 1]
    l0 = np.linalg.norm(pos[a] - pos[b], axis=1)

    def change(wb, rb, cb):
        out = np.zeros(len(a))
        for t in CHECK_TIMES:
            da = _displace(tree, w.weights[a], w.rows[a], p, t, w.curve[a])
            db = _displace(tree, wb, rb, p, t, cb)
            out = np.maximum(out, np.abs(np.linalg.norm(pos[a] + da - pos[b] - db, axis=1) / l0 - 1))
        return out

    full = change(w.weights[b], w.rows[b], w.curve[b])
    eq = []
    for k in range(4):
        wb, rb, cb = w.weights[b].copy(), w.rows[b].copy(), w.curve[b].copy()
        wb[:, k], rb[:, k], cb[:, k] = w.weights[a][:, k], w.rows[a][:, k], w.curve[a][:, k]
        eq.append(change(wb, rb, cb))
    eq = np.array(eq)
    term = np.argmin(eq, axis=0)
    same = w.rows[a, term] == w.rows[b, term]
    counts: dict[str, int] = {}
    for k, sm in zip(term, same):
        key = f"level {k} {'same row' if sm else 'other row'}"
        counts[key] = counts.get(key, 0) + 1
    dw = np.abs(w.weights[a[0]].astype(float) - w.weights[b[0]]).round(3).tolist()
    return counts, (float(full[0]), float(eq[term[0], 0]), int(term[0]), dw,
                    float(l0[0] / tree.height))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append")
    ap.add_argument("--seed", action="append", type=int)
    ap.add_argument("--edges", action="store_true")
    ap.add_argument("--terms", action="store_true", help="with --edges: which level's data "
                    "makes the 20 worst edges change (edge_terms)")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    import corpus
    import welded_corpus
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    total: dict[str, int] = {}
    terms: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for e in corpus.generate(Path(tmp) / "ez", presets=args.preset, seeds=args.seed):
            w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "welded")
            ctx = Context(verbosity=0)
            tree = hierarchy(load_tree(w.obj, LoadOptions(), ctx), HierarchyOptions(), ctx)
            if args.edges:
                tree = wind(tree, WindOptions(noise_size=32), ctx)
            truth = welded_corpus.load_truth(w, tree)
            cls = parent_classes(tree, truth, args.verbose)
            for k, n in cls.items():
                total[k] = total.get(k, 0) + n
            line = f"{e.name:22s} wrong parents {sum(cls.values()):3d} {dict(sorted(cls.items()))}"
            if args.edges:
                ec, worst, wcls = edge_classes(tree)
                line += f"\n{'':22s} edges > 5 %: {ec}; worst {100 * worst:.1f} % ({wcls})"
                if args.terms:
                    tc, tw = edge_terms(tree)
                    for k, n in tc.items():
                        terms[k] = terms.get(k, 0) + n
                    if tw is not None:
                        line += (f"\n{'':22s} terms: {tc}; worst {100 * tw[0]:.1f} % -> "
                                 f"{100 * tw[1]:.1f} % with level {tw[2]} equalised (|dw| "
                                 f"{tw[3]}, length {tw[4]:.2g} of the height)")
            print(line, flush=True)
    print("all:", dict(sorted(total.items(), key=lambda kv: -kv[1])))
    if terms:
        print("terms:", dict(sorted(terms.items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
