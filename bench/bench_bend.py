"""Level bend exponents against the mesh: the 48 ez-tree trees, separate and welded, per variant.

Each tree is generated, welded (``joined``) and loaded + segmented once; then the wind stage
runs once per variant (a ``bend`` tuple: the extension's default exponents the data are made
for and the oracle animates with), interleaved tree by tree, and per variant it measures what
bench/bench_welded.py does for the wind: the worst trunk edge's length change, the worst
junction against the TRUE parent's animated surface and the worst piece stretch (strength 3,
times 0-17.9 s), separate and welded, with the stiffness limit's amplitude scale.

``--sapling``: the committed Sapling trees instead (tests/data/sapling, separate, and
tests/data/sapling_skin, welded by Blender's Skin modifier), at bench/bench_sapling.py's 21
times in 0-20 s.

Run: python bench/bench_bend.py [--preset "Ash Medium"]... [--seed 1]... [--variant 2,1.5,1.5,1.5]...
[--no-welded] [--sapling] [--out bench/bend.json]
(the committed bench/bend.json: the 48 trees at 1.2 / 1.5 / 2.0; bench/bend_sapling.json: --sapling)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

DEFAULT_VARIANTS = ("2,1.5,1.5,1.2", "2,1.5,1.5,1.5")
#: bench/bench_sapling.py's times: 21 in 0-20 s.
SAPLING_TIMES = tuple(float(t) for t in np.linspace(0.0, 20.0, 21))


def _segmented(path):
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context

    ctx = Context(verbosity=0)
    return hierarchy(load_tree(path, LoadOptions(), ctx), HierarchyOptions(), ctx)


def _wind(tree, bend):
    from vegbake.pipeline import Context
    from vegbake.wind.params import WindParams
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    out = wind(tree, WindOptions(noise_size=32, params=WindParams(bend=bend)), ctx)
    return out, ctx.counts.get("amplitude_scale")


def measure(tree, truth, bend, welded, times=None):
    """Wind figures of one segmented tree for one bend tuple (dict of floats)."""
    from vegbake import metrics
    from vegbake import metrics_weld as mw

    kw = {} if times is None else {"times": times}
    t, scale = _wind(tree, bend)
    e = mw.edge_stretch(t, **kw)
    if welded:
        junction = mw.weld_junction_gaps(t, truth, **kw).max()
        stretch = mw.weld_stretch(t, truth, **kw).max()
    else:
        junction = metrics.true_tear_gaps(t, truth, **kw).max()
        stretch = metrics.true_stretch(t, truth, **kw).max()
    return {"edge": float(e.max()), "edges_over": int((e > 0.05).sum()),
            "junction": float(junction), "stretch": float(stretch),
            "amplitude_scale": scale}


def _ez(tmp, args):
    """(name, [(kind, obj, truth_of)]) of each ez-tree tree, separate and welded."""
    import corpus
    import welded_corpus

    for e in corpus.generate(Path(tmp) / "ez", presets=args.preset, seeds=args.seed):
        kinds = [("separate", e.obj, lambda t, e=e: corpus.load_truth(e.truth, t))]
        if not args.no_welded:
            w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "welded", mode="joined")
            kinds.append(("welded", w.obj, lambda t, w=w: welded_corpus.load_truth(w, t)))
        yield e.name, kinds


def _sapling(tmp):
    """The same for the committed Sapling trees (separate) and skin trees (welded)."""
    import sapling
    import sapling_skin

    for e in sapling.unpack(Path(tmp) / "sapling"):
        yield e.name, [("separate", e.obj, lambda t, e=e: sapling.load_truth(e.truth, t))]
    for e in sapling_skin.unpack(Path(tmp) / "skin"):
        yield e.name, [("welded", e.obj, lambda t, e=e: sapling_skin.load_truth(e.truth, t))]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append")
    ap.add_argument("--seed", action="append", type=int)
    ap.add_argument("--variant", action="append")
    ap.add_argument("--no-welded", action="store_true")
    ap.add_argument("--sapling", action="store_true")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    variants = [tuple(float(x) for x in v.split(",")) for v in args.variant or DEFAULT_VARIANTS]

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, kinds in (_sapling(tmp) if args.sapling else _ez(tmp, args)):
            row = {"name": name}
            for kind, obj, truth_of in kinds:
                tree = _segmented(obj)
                truth = truth_of(tree)
                row[kind] = [measure(tree, truth, b, kind == "welded",
                                     SAPLING_TIMES if args.sapling else None) for b in variants]
            rows.append(row)
            print(name, " | ".join(
                f"{k[:3]} " + " ".join(f"{100 * m['edge']:.2f}/{100 * m['junction']:.3f}/"
                                       f"{100 * m['stretch']:.2f}" for m in row[k])
                for k, _, _ in kinds), flush=True)
    out = {"variants": [list(v) for v in variants], "trees": rows}
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    for kind in ("separate", "welded"):
        for i, v in enumerate(variants):
            ms = [r[kind][i] for r in rows if kind in r]
            if not ms:
                continue
            edge = np.array([m["edge"] for m in ms])
            jun = np.array([m["junction"] for m in ms])
            st = np.array([m["stretch"] for m in ms])
            print(f"{kind:8s} bend {v}: edge max {100 * edge.max():.2f} median "
                  f"{100 * np.median(edge):.2f} % ({(edge <= 0.05).sum()}/{len(edge)} <= 5 %); "
                  f"junction max {100 * jun.max():.3f} median {100 * np.median(jun):.3f} % "
                  f"({(jun <= 1e-3).sum()} <= 0.1 %); stretch max {100 * st.max():.2f} median "
                  f"{100 * np.median(st):.2f} % ({(st <= 0.01).sum()} <= 1 %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
