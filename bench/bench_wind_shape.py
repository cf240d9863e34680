"""How well the wind holds the tree's shape, before (the paper's displacement sway, the first
version in bench/legacy/) and after (length-preserving bend, rigid leaves), in one run, on
every example preset and on the ez-tree corpus (a generator we did not write, with its truth).

    python bench/bench_wind_shape.py [--strength 3] [--no-eztree] [--out bench/wind_shape.json]

Per tree and model, at the given strength over metrics.CHECK_TIMES:
* ``stretch_own``: worst relative length change of a branch's skeleton (vegbake's branches);
* ``stretch_true`` (ez-tree): of a true segment's ring-centre polyline;
* ``stretch_chain`` (ez-tree): of a whole logical branch (continuation chain) of the truth;
* ``tear_own`` / ``tear_true``: worst gap of a child's base from its (true) parent, / height;
* ``leaf_edge``: worst change of a leaf edge's length, / the leaf's size;
* ``amplitude_scale``: the wind stage's stiffness limit of each level's default amplitude.

Models: ``v1 sway`` and ``bend unlimited`` use the height-fraction default amplitudes (as
before the stiffness limit), ``bend`` and ``straight rod`` the amplitudes the wind stage wrote
(limited); ``straight rod`` is the bend without the curve offsets (the model before them).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))


def _models():
    from legacy import animate_v1

    from vegbake.wind import animate

    from vegbake.wind.params import WindParams

    full = WindParams()   # the height-fraction default amplitudes, not limited by stiffness
    return {"v1 sway": (animate_v1.branch_displacement, animate_v1.animate_leaves, full, False),
            "straight rod": (animate.branch_displacement, animate.animate_leaves, None, False),
            "bend unlimited": (animate.branch_displacement, animate.animate_leaves, full, True),
            "bend": (animate.branch_displacement, animate.animate_leaves, None, True)}


def _leaf_edge(tree, params, animate_leaves, times, curved):
    from vegbake.wind import animate

    w, lv = tree.wind, tree.leaves
    if lv is None or not lv.n_faces:
        return 0.0
    f = lv.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    leaf = w.leaf_of_vertex
    lo = np.full((leaf.max() + 1, 3), np.inf)
    hi = np.full((leaf.max() + 1, 3), -np.inf)
    for i in range(3):
        np.minimum.at(lo[:, i], leaf, lv.positions[:, i])
        np.maximum.at(hi[:, i], leaf, lv.positions[:, i])
    size = np.maximum(np.linalg.norm(hi - lo, axis=1)[leaf[e[:, 0]]], 1e-12)
    l0 = np.linalg.norm(lv.positions[e[:, 0]] - lv.positions[e[:, 1]], axis=1)
    worst = 0.0
    for t in times:
        extra = (w.leaf_curve,) if curved else ()
        p, _ = animate_leaves(lv.positions, lv.normals, w.leaf_weights, w.leaf_rows, w.leaf_pivot,
                              w.packed, animate.decode_noise(w.noise), params, t, w.levels, *extra)
        l1 = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
        worst = max(worst, float((np.abs(l1 - l0) / size).max()))
    return worst


def measure(tree, truth, strength, models):
    from vegbake import metrics, metrics_check, metrics_truth
    from vegbake.wind import animate

    patched = (metrics_check, metrics_truth)  # the modules whose metrics call _displace

    times = metrics.CHECK_TIMES
    out = {}
    real = metrics._displace
    for name, (disp, leaves, base, curved) in models.items():
        params = metrics.oracle_params(tree, strength, base)

        def displace(tr, weights, rows, p, t, curve=None, disp=disp, curved=curved):
            extra = (curve,) if curved else ()
            return disp(weights, rows, tr.wind.packed, animate.decode_noise(tr.wind.noise), p, t,
                        tr.wind.levels, *extra)


        for mod in patched:
            mod._displace = displace
        try:
            own, _ = metrics.skeleton_stretch(tree, strength=strength, params=base)
            tear, _, _ = metrics.own_tear_gaps(tree, strength=strength, params=base)
            r = {"stretch_own": float(own.max()), "branches_over_1pct_own": int((own > 0.01).sum()),
                 "tear_own": float(tear.max()),
                 "leaf_edge": _leaf_edge(tree, params, leaves, times, curved)}
            if truth is not None:
                st = metrics.true_stretch(tree, truth, strength=strength, params=base)
                ch = metrics.true_chain_stretch(tree, truth, strength=strength, params=base)
                r.update(stretch_true=float(st.max()), segments_over_1pct=int((st > 0.01).sum()),
                         segments=int(truth.n_segments), stretch_chain=float(ch.max()),
                         chains_over_1pct=int((ch > 0.01).sum()), chains=len(ch),
                         tear_true=float(metrics.true_tear_gaps(tree, truth, strength=strength,
                                                                params=base).max()))
        finally:
            for mod in patched:
                mod._displace = real
        out[name] = r
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strength", type=float, default=3.0)
    ap.add_argument("--no-eztree", action="store_true")
    ap.add_argument("--out", type=Path, default=HERE / "wind_shape.json")
    args = ap.parse_args(argv)

    from vegbake.examples import PRESETS, generate
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    models = _models()
    report = {"strength": args.strength, "presets": {}, "eztree": {}}
    t0 = time.perf_counter()
    for name in sorted(PRESETS):
        ctx = Context(verbosity=0)
        tree = wind(hierarchy(generate(name, seed=0).to_tree(), HierarchyOptions(), ctx),
                    WindOptions(), ctx)
        report["presets"][name] = measure(tree, None, args.strength, models)
        report["presets"][name]["amplitude_scale"] = ctx.counts["amplitude_scale"]
        print(name, json.dumps(report["presets"][name]), flush=True)
    if not args.no_eztree:
        import corpus

        tmp = tempfile.TemporaryDirectory()
        for entry in corpus.generate(Path(tmp.name)):
            tree, truth, ctx = corpus.build(entry)
            report["eztree"][entry.name] = measure(tree, truth, args.strength, models)
            report["eztree"][entry.name]["amplitude_scale"] = ctx.counts["amplitude_scale"]
            print(entry.name, json.dumps(report["eztree"][entry.name]), flush=True)
    report["seconds"] = time.perf_counter() - t0
    for group in ("presets", "eztree"):
        rows = report[group]
        if not rows:
            continue
        for model in models:
            keys = rows[next(iter(rows))][model].keys()
            summary = {k: max(r[model][k] for r in rows.values()) for k in keys
                       if not k.endswith("s") or k.startswith("stretch")}
            report.setdefault("worst", {}).setdefault(group, {})[model] = summary
            print(f"{group:8s} {model:8s} worst: " + ", ".join(
                f"{k} {v:.3g}" for k, v in summary.items()))
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")



def markdown(report) -> str:
    """The before/after tables of a bench_wind_shape report (for docs/bench.md)."""
    s = report["strength"]
    out = [f"Strength {s:g}, over metrics.CHECK_TIMES; `v1` is the paper's displacement sway "
           "(the first version, bench/legacy/), `bend` the length-preserving bend with rigid "
           "leaves. Stretch: worst relative length change of a branch; tear: worst gap of a "
           "child's base from its parent, / tree height; leaf edge: worst change of a leaf "
           "edge, / leaf size.", "",
           "| example preset | stretch v1 | stretch bend | branches > 1 % v1 / bend | "
           "tear bend | leaf edge v1 | leaf edge bend |", "|---|---|---|---|---|---|---|"]
    for name, r in report["presets"].items():
        a, b = r["v1 sway"], r["bend"]
        out.append(f"| {name} | {100 * a['stretch_own']:.2f} % | {100 * b['stretch_own']:.3f} % | "
                   f"{a['branches_over_1pct_own']} / {b['branches_over_1pct_own']} | "
                   f"{100 * b['tear_own']:.4f} % | {a['leaf_edge']:.2f} | {b['leaf_edge']:.0e} |")
    if report["eztree"]:
        out += ["", "ez-tree corpus (worst of the three seeds of each preset; true segments and "
                "logical branches from the generator's own truth). `straight` is the bend "
                "without the curve offsets (the model before them), `unlimited` the bend with "
                "the height-fraction default amplitudes, `bend` with the amplitudes the wind "
                "stage wrote (limited by each level's curvature, vegbake.wind.stiffness; "
                "scale: the smallest factor per level over the seeds, - where the tree has no "
                "such level):", "",
                "| ez-tree preset | chain stretch v1 / straight / unlimited / bend | "
                "segment stretch v1 / straight / unlimited / bend | segments > 1 % bend (of) | "
                "true tear bend | leaf edge bend | amplitude scale L0-L3 |",
                "|---|---|---|---|---|---|---|"]
        groups = {}
        for name, r in report["eztree"].items():
            groups.setdefault(name.rsplit("_s", 1)[0], []).append(r)
        for g, rs in groups.items():
            def worst(model, key):
                return max(r[model][key] for r in rs)

            def four(key):
                return (f"{100 * worst('v1 sway', key):.1f} / "
                        f"{100 * worst('straight rod', key):.2f} / "
                        f"{100 * worst('bend unlimited', key):.2f} / "
                        f"**{100 * worst('bend', key):.2f}** %")
            sc = np.min([r["amplitude_scale"] + [np.inf] * (4 - len(r["amplitude_scale"]))
                         for r in rs], axis=0)
            out.append(
                f"| {g} | {four('stretch_chain')} | {four('stretch_true')} | "
                f"{worst('bend', 'segments_over_1pct')} ({rs[0]['bend']['segments']}) | "
                f"{100 * worst('bend', 'tear_true'):.3f} % | {worst('bend', 'leaf_edge'):.0e} | "
                + " ".join(f"{x:.2f}" if np.isfinite(x) else "-" for x in sc) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
