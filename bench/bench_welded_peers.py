"""Skeletons of welded trunks: vegbake's ring tracking against maintained libraries.

On welded ez-tree trees (tests/welded_corpus.py) it times and counts the junctions of:

* vegbake's ring tracking (``hierarchy/welded.py``: the pieces it cuts, minus one),
* skeletor 1.7 ``by_wavefront`` (waves from the base along the surface) and ``by_teasar``
  (after ``contract``: mesh contraction, Au et al. 2008, as skeletor implements it) - a
  junction is a skeleton node with two or more children,
* PyGEL3D 0.8 ``graph.LS_skeleton`` (local separators) on the mesh's edge graph - a
  junction is a node of degree 3 or more,

against the true number of side branches (logical branches that are not stems).  Neither
library cuts the surface into branches: that would still have to be built on their graphs.
Run: python bench/bench_welded_peers.py   (needs pip packages skeletor and pygel3d)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def _ours(tree):
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context

    ctx = Context(verbosity=0)
    t0 = time.perf_counter()
    out = hierarchy(tree, HierarchyOptions(), ctx)
    return time.perf_counter() - t0, int(out.branches.n_branches - 1)


def _skeletor(tree, method):
    import skeletor as sk
    import trimesh

    mesh = trimesh.Trimesh(tree.trunk.positions, tree.trunk.faces, process=True)
    t0 = time.perf_counter()
    if method == "wavefront":
        s = sk.skeletonize.by_wavefront(mesh, waves=1, step_size=1, progress=False)
    else:
        cont = sk.pre.contract(mesh, epsilon=1e-3, iter_lim=10, progress=False)
        s = sk.skeletonize.by_teasar(cont, inv_dist=float(np.ptp(mesh.vertices, axis=0).max())
                                     * 0.01, progress=False)
    dt = time.perf_counter() - t0
    swc = s.swc
    kids = swc.groupby("parent_id").size()
    return dt, int((kids[kids.index >= 0] >= 2).sum())


def _pygel(tree):
    from pygel3d import graph, hmesh

    m = hmesh.Manifold.from_triangles(tree.trunk.positions, tree.trunk.faces)
    t0 = time.perf_counter()
    g = graph.from_mesh(m)
    s = graph.LS_skeleton(g)
    dt = time.perf_counter() - t0
    deg = np.array([len(s.neighbors(n)) for n in s.nodes()])
    return dt, int((deg >= 3).sum())


def main():
    import corpus
    import welded_corpus
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.metrics import logical_branches
    from vegbake.pipeline import Context

    presets = ["Aspen Small", "Ash Medium", "Oak Small", "Pine Small"]
    with tempfile.TemporaryDirectory() as tmp:
        for e in corpus.generate(Path(tmp) / "ez", presets=presets, seeds=[1]):
            w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "w")
            tree = load_tree(w.obj, LoadOptions(), Context(verbosity=0))
            truth = welded_corpus.load_truth(w, tree)
            logical, _, _ = logical_branches(truth.parent, truth.continuation)
            heads = np.unique(logical)
            n_side = int((truth.parent[heads] >= 0).sum())
            row = [f"{e.name:18s} faces {tree.trunk.n_faces:6d} true side branches {n_side:4d}"]
            for name, fn in (("vegbake", _ours), ("skeletor wavefront",
                                                 lambda t: _skeletor(t, "wavefront")),
                             ("skeletor contract+teasar", lambda t: _skeletor(t, "teasar")),
                             ("pygel3d LS_skeleton", _pygel)):
                try:
                    dt, n = fn(tree)
                    row.append(f"{name}: {n} junctions in {dt:.2f} s")
                except Exception as exc:  # a peer failing is a result too
                    row.append(f"{name}: failed ({type(exc).__name__}: {str(exc)[:60]})")
            print(" | ".join(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
