"""The impostor bake (#21, docs/lod.md "Impostor"): seconds per tree before and after, run
interleaved in one process, and how far the atlases moved.

    python bench/bench_impostor.py [--tree paper] [--tree eztree:oak_large] [--rounds 2] \\
        [--before b8ec63d] [--tile 32] [--out bench/impostor.json]

``--before REV``: the ``lod/impostor.py`` of that commit (one frame per view: 144 frames,
each with its own shadow map, exposure pass and read-backs), imported beside the current one
and run on the same tree, alternating with it ``--rounds`` times.  Each bake's atlases are
hashed (the PNG bytes the file gets): the current bake must repeat them byte for byte; the
difference to the old bake is printed (coverage and colour, 8-bit steps).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))


def old_module(rev: str):
    """``vegbake/lod/impostor.py`` of commit ``rev`` (or the file ``rev``), imported as a
    sibling module."""
    if rev.endswith(".py"):
        src = Path(rev).read_text()
    else:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:vegbake/lod/impostor.py"],
                             capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "impostor_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("vegbake.lod._impostor_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def digest(imp) -> str:
    from vegbake.io.images import encode_png

    h = hashlib.sha256()
    h.update(encode_png(imp.color))
    h.update(encode_png(imp.normal_depth))
    return h.hexdigest()[:16]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--before", default="b8ec63d")
    ap.add_argument("--tile", type=int, default=None)
    ap.add_argument("--out", type=Path, default=HERE / "impostor.json")
    args = ap.parse_args(argv)

    from bench_lod_criteria import _obj
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod import impostor as new
    from vegbake.pipeline import Context
    from vegbake.run import build_tree
    from vegbake.viewer.gpu import get_device

    old = old_module(args.before) if args.before else None
    get_device()                                   # the device's start-up is nobody's
    tmp = Path(tempfile.mkdtemp())
    out = {"load": os.getloadavg(), "before": args.before, "trees": {}}
    for name in args.tree or ["paper"]:
        tree = build_tree(_obj(name, tmp), ctx=Context(verbosity=0))
        glb = write_glb_bytes(tree)
        kw = {} if args.tile is None else {"tile": args.tile}
        runs = {"after": [], "before": []}
        digests = {"after": set(), "before": set()}
        last = {}
        for _ in range(args.rounds):
            for label, mod in (("before", old), ("after", new)):
                if mod is None:
                    continue
                t0 = time.perf_counter()
                imp = mod.bake_impostor(tree, glb, **kw)
                runs[label].append(time.perf_counter() - t0)
                digests[label].add(digest(imp))
                last[label] = imp
        row = {"seconds": {k: v for k, v in runs.items() if v},
               "atlas": list(last["after"].color.shape[:2]),
               "repeatable": {k: len(v) == 1 for k, v in digests.items() if v},
               "digest": sorted(digests["after"])}
        if "before" in last:
            a, b = last["after"].color, last["before"].color
            da = np.abs(a[..., 3] - b[..., 3])
            dc = np.abs(a[..., :3] - b[..., :3])[(a[..., 3] > 0) | (b[..., 3] > 0)]
            row["vs_before"] = {
                "coverage_sum_ratio": float(a[..., 3].sum() / max(b[..., 3].sum(), 1e-12)),
                "alpha_max_steps": float(da.max() * 255), "alpha_mean_steps": float(da.mean() * 255),
                "color_p99_steps": float(np.percentile(dc, 99) * 255),
                "color_mean_steps": float(dc.mean() * 255)}
            row["speedup"] = float(np.median(runs["before"]) / np.median(runs["after"]))
        out["trees"][name] = row
        print(f"{name}: after {' '.join(f'{s:.1f}' for s in runs['after'])} s"
              + (f", before {' '.join(f'{s:.1f}' for s in runs['before'])} s, "
                 f"{row['speedup']:.1f}x" if runs["before"] else "")
              + f"; repeatable {row['repeatable']}"
              + (f"; vs before {row['vs_before']}" if "vs_before" in row else ""), flush=True)
    out["load_after"] = os.getloadavg()
    args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
