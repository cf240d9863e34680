"""Markdown tables of bench/bench_welded.py's results (for docs/accuracy.md, "Welded trunks").

Run: python bench/welded_table.py [bench/welded.json] [bench/welded_union.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

#: Column, label, unit scale, format, target (op, limit) of the summary.
SUMMARY = (
    ("parents_welded", "parents right per logical branch", 1, ".3f", (">=", 0.995)),
    ("leaves_welded", "leaves on the right branch", 1, ".3f", (">=", 0.99)),
    ("junction_welded", "worst junction vs the true parent's surface (% of the height)", 100,
     ".3f", ("<=", 1e-3)),
    ("stretch_welded", "worst stretch of a branch piece (%)", 100, ".2f", ("<=", 0.01)),
    ("edge_welded", "worst trunk edge length change (%)", 100, ".1f", ("<=", 0.05)),
    ("edge_over5_welded", "share of trunk edges changing > 5 % (%)", 100, ".2f", None),
    ("time_ratio", "build time (hierarchy + wind) welded / separate", 1, ".2f", ("<=", 3.0)),
)


def summary(rows):
    out = ["| | min / median / max | trees meeting the target |", "|---|---|---|"]
    for key, label, k, fmt, target in SUMMARY:
        v = np.array([r[key] for r in rows], float) * k
        cell = " / ".join(format(x, fmt) for x in (v.min(), np.median(v), v.max()))
        met = ""
        if target:
            op, lim = target
            n = int((v / k >= lim).sum() if op == ">=" else (v / k <= lim).sum())
            met = f"{n} of {len(v)} ({op} {lim * k:g})"
        out.append(f"| {label} | {cell} | {met} |")
    return "\n".join(out)


def per_tree(rows):
    out = ["| tree | pieces / logical | parents sep / welded | leaves sep / welded | junction "
           "sep / welded (% h) | stretch sep / welded (%) | worst edge sep / welded (%) | "
           "edges > 5 % welded | time welded / sep | amplitude scale welded |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        amp = ", ".join(f"{a:.2f}" for a in r.get("amplitude_scale_welded") or ())
        out.append(
            f"| {r['name']} | {r['pieces']} / {r['logical']} | {r['parents_sep']:.3f} / "
            f"{r['parents_welded']:.3f} | {r['leaves_sep']:.3f} / {r['leaves_welded']:.3f} | "
            f"{100 * r['junction_sep']:.3f} / {100 * r['junction_welded']:.3f} | "
            f"{100 * r['stretch_sep']:.2f} / {100 * r['stretch_welded']:.2f} | "
            f"{100 * r['edge_sep']:.1f} / {100 * r['edge_welded']:.1f} | "
            f"{100 * r['edge_over5_welded']:.2f} % | {r['time_ratio']:.2f} | {amp} |")
    return "\n".join(out)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    joined = Path(argv[0]) if argv else HERE / "welded.json"
    union = Path(argv[1]) if len(argv) > 1 else HERE / "welded_union.json"
    rows = json.loads(joined.read_text())
    print("Joined corpus (the targets' corpus), 48 trees:\n")
    print(summary(rows))
    if union.is_file():
        urows = json.loads(union.read_text())
        print("\nUnion corpus (all tubes at once; crossing branches glued):\n")
        print(summary(urows))
        cross = np.array([r["crossing_branches"] for r in urows])
        clear = np.array([r["parents_welded_clear"] for r in urows])
        print(f"\nUnion: logical branches glued to an unrelated one per tree {cross.min()} / "
              f"{int(np.median(cross))} / {cross.max()}; parents right among the others "
              f"{clear.min():.3f} / {np.median(clear):.3f} / {clear.max():.3f}")
    print("\nPer tree (joined):\n")
    print(per_tree(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
