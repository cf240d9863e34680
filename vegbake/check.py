"""``vegbake check``: does a baked tree hold together in strong wind?

Only the file is read.  Its bark mesh is segmented and linked again (the same hierarchy
stage as the build: an independent look at the geometry), and the numpy oracle
(:mod:`vegbake.wind.animate`) animates the file's own weights, rows, curve offsets, branch table and noise
at a strong wind over some seconds.  Two numbers come out, each with the branch and the
place where it is worst:

* the **child-base gap**: how far a child's base ring leaves the rendered surface of its
  parent (:func:`vegbake.metrics.own_tear_gaps`), as a fraction of the tree height;
* the **stretch**: how much a branch's centre line grows or shrinks
  (:func:`vegbake.metrics.surface_stretch`);
* every **junction kind** apart (``lateral``; ``split``: two or more children leave one ring of
  the parent; ``continuation``; ``weld``: a child whose surface is welded to its parent's),
  each with its worst gap;
* every **root**: the file's stems (the level-0 rows of its branch table) and where each one's
  base is; a stem whose base is not at the tree's base (within max(2 % of the trunk's
  diagonal, twice the stem's radius) of the lowest bark point, or of the lowest thick branch
  end where the lowest point is a hanging tip: ``hierarchy/base.py``) is a **floating root**;
* the **mesh**: the length change of every bark edge (:func:`vegbake.metrics.edge_change`),
  which weights that jump inside one surface show and no skeleton does, and the gap between
  the copies of every welded point (:func:`vegbake.metrics.weld_gaps`: a torn weld, where a
  surface written with split vertices comes apart).

The file fails (exit 1) on a gap (of a child's base or of a weld) or stretch over its limit, a
floating root, or an edge that changes length by more than ``max_edge`` (5 %).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError, OptionsError, VegbakeError
from .tree import Mesh, Tree, WindData
from .hierarchy.base import base_height

__all__ = ["CheckOptions", "check_file", "junction_kinds", "DEFAULT_MAX_GAP",
           "DEFAULT_MAX_STRETCH", "DEFAULT_MAX_EDGE"]

#: Default limit of the child-base gap (fraction of the tree height): 0.1 %.
DEFAULT_MAX_GAP = 1e-3
#: Default limit of the branch stretch (relative length change): 5 %.
DEFAULT_MAX_STRETCH = 0.05
#: Default limit of any bark edge's length change (relative): 5 %.
DEFAULT_MAX_EDGE = 0.05
#: A stem's base is at the tree's base within max(this x the trunk's diagonal, 2 x its radius).
ROOT_TOLERANCE = 0.02


@dataclass(frozen=True)
class CheckOptions:
    """``strength``: wind strength; ``seconds`` and ``steps``: the times sampled in
    ``[0, seconds]``; ``max_gap`` (fraction of the height), ``max_stretch`` and ``max_edge``
    (relative)."""

    strength: float = 3.0
    seconds: float = 20.0
    steps: int = 21
    max_gap: float = DEFAULT_MAX_GAP
    max_stretch: float = DEFAULT_MAX_STRETCH
    max_edge: float = DEFAULT_MAX_EDGE

    def __post_init__(self):
        for name in ("strength", "seconds", "max_gap", "max_stretch", "max_edge"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise OptionsError(f"--{name.replace('_', '-')} must be a finite number >= 0, "
                                   f"got {v}", stage="check", fix="pass e.g. 3")
        if self.steps < 1:
            raise OptionsError(f"--steps must be >= 1, got {self.steps}", stage="check",
                               fix="pass e.g. 21")


def _read(path: Path):
    from .viewer.gltf import load_scene

    from .io.source import check_regular_file

    # missing, a folder, a FIFO...: each named as what it is (a folder was "file not found")
    check_regular_file(path, stage="check", fix="pass the .glb or .gltf that `vegbake build` wrote")
    try:
        scene = load_scene(path)
    except VegbakeError as exc:  # InputError, and InvalidMeshError for a malformed document
        raise InputError(exc.message, stage="check", path=str(path),
                         fix="pass a .glb or .gltf written by `vegbake build`") from None
    except Exception as exc:  # a reader of untrusted bytes fails in many ways
        raise InputError(f"not a readable glTF ({type(exc).__name__})", stage="check",
                         path=str(path), fix="pass a .glb or .gltf written by `vegbake build`") \
            from None
    if scene.wind is None:
        raise InputError("the file has no VEGBAKE_wind extension (a static tree)", stage="check",
                         path=str(path), fix="pass a file written by `vegbake build`")
    bark = [p for p in scene.primitives if not p.is_leaves and p.weights is not None]
    if not bark:
        raise InputError("the file has no bark primitive with wind weights", stage="check",
                         path=str(path), fix="re-export it with `vegbake build`")
    return scene, bark[0]


def check_file(path, options: CheckOptions = CheckOptions(), ctx=None) -> dict:
    """Animate a baked file in strong wind and measure tears and stretch.

    Returns
    -------
    dict
        ``file``, ``strength``, ``times``, ``height``, ``branches``; ``gap`` and ``stretch``
        each ``{"worst", "branch", "where", "time", "limit", "ok"}`` (``where``: rest
        position of the worst vertex, resp. the branch's base); ``ok``.
    """
    from . import metrics
    from .hierarchy.stage import HierarchyOptions, hierarchy
    from .pipeline import Context

    ctx = ctx or Context(verbosity=0)
    path = Path(path)
    scene, bark = _read(path)
    w = scene.wind
    pos = bark.positions.astype(np.float64)
    faces = bark.indices.reshape(-1, 3).astype(np.int64)
    mesh = Mesh(positions=pos, normals=bark.normals.astype(np.float64),
                uvs=bark.uvs.astype(np.float64), faces=faces, name="bark")
    leaves = None
    leaf = [p for p in scene.primitives if p.is_leaves]
    if leaf:  # for the height only (the gap is a fraction of the whole tree's height)
        lp = leaf[0]
        leaves = Mesh(positions=lp.positions.astype(np.float64), normals=lp.normals,
                      uvs=lp.uvs, faces=lp.indices.reshape(-1, 3).astype(np.int64), name="leaves")
    tree = Tree(source=str(path), trunk=mesh, leaves=leaves)
    quiet = Context(verbosity=0)
    tree = hierarchy(tree, HierarchyOptions(), quiet)
    rows_n = int(w.rows)
    packed_full = w.branch_table.reshape(-1, 16)[:rows_n].astype(np.float64)
    packed = packed_full[:, :4]
    wd = WindData(levels=int(w.levels), row_of_branch=np.zeros(0, np.int64),
                  weights=bark.weights.astype(np.float64), rows=bark.rows.astype(np.int64),
                  leaf_weights=np.zeros((0, 4)), leaf_rows=np.zeros((0, 4), np.int64),
                  leaf_pivot=np.zeros((0, 4)), leaf_branch=np.zeros(0, np.int64),
                  leaf_of_vertex=np.zeros(0, np.int64), phase=np.zeros(0), up=np.zeros((0, 3)),
                  right=np.zeros((0, 3)), table=np.zeros((0, 16)), packed=packed,
                  noise=np.asarray(w.noise, np.float64), params=w.params,
                  curve=None if bark.curve is None
                  else bark.curve.transpose(0, 2, 1).astype(np.float64))  # as the shaders bend
    tree = tree.replace(wind=wd)
    times = tuple(float(t) for t in np.linspace(0.0, options.seconds, options.steps))
    ctx.log("check", f"{tree.branches.n_branches} branches, strength {options.strength:g}, "
                     f"{len(times)} times in [0, {options.seconds:g}] s", level=2)
    # the oracle once per time, shared by the four measures
    from .metrics_oracle import sampled_displacements

    disp = sampled_displacements(tree, strength=options.strength, times=times)
    kw = {"strength": options.strength, "times": times, "displaced": disp}
    gap, where, when = metrics.own_tear_gaps(tree, **kw)
    stretch, s_when = metrics.surface_stretch(tree, **kw)
    edges, change, e_when = metrics.edge_change(tree, **kw)
    from .hierarchy.parents import HierarchyOptions
    from .hierarchy.segment import weld

    size = float(np.linalg.norm(np.ptp(tree.trunk.positions, axis=0))) or 1.0
    wg, wv, w_when = metrics.weld_gaps(tree, weld(tree.trunk.positions,
                                                  HierarchyOptions().weld_tolerance * size),
                                       **kw)
    br = tree.branches
    g = int(np.argmax(gap)) if len(gap) else 0
    s = int(np.argmax(stretch)) if len(stretch) else 0
    gap_ok = bool(gap.max(initial=0.0) <= options.max_gap)
    st_ok = bool(stretch.max(initial=0.0) <= options.max_stretch)
    kinds = junction_kinds(tree)
    junctions = {}
    for kind, v in metrics.junction_gaps_by_kind(gap, kinds).items():
        b = v["branch"]
        junctions[kind] = {**v, "parent": int(br.parent[b]), "where": [float(x) for x in where[b]],
                           "time": float(when[b]), "ok": bool(v["worst"] <= options.max_gap),
                           "over": int(((kinds == kind) & (gap > options.max_gap)).sum())}
    roots = _roots(tree, packed_full)
    e = int(np.argmax(change)) if len(change) else 0
    pos = tree.trunk.positions
    edge_ok = bool(change.max(initial=0.0) <= options.max_edge)
    edge_rep = {"count": int(len(change)), "worst": float(change[e]) if len(change) else 0.0,
                "where": [float(x) for x in (0.5 * (pos[edges[e, 0]] + pos[edges[e, 1]])
                                             if len(change) else np.zeros(3))],
                "branch": int(br.vertex_branch[edges[e, 0]]) if len(change) else -1,
                "time": float(e_when[e]) if len(change) else 0.0, "limit": options.max_edge,
                "over": int((change > options.max_edge).sum()), "ok": edge_ok}
    k = int(np.argmax(wg)) if len(wg) else 0
    weld_ok = bool(wg.max(initial=0.0) <= options.max_gap)
    weld_rep = {"count": int(len(wg)), "worst": float(wg[k]) if len(wg) else 0.0,
                "where": [float(x) for x in (pos[wv[k]] if len(wg) else np.zeros(3))],
                "branch": int(br.vertex_branch[wv[k]]) if len(wg) else -1,
                "time": float(w_when[k]) if len(wg) else 0.0, "limit": options.max_gap,
                "over": int((wg > options.max_gap).sum()), "ok": weld_ok}
    return {
        "file": str(path), "strength": options.strength, "times": [times[0], times[-1]],
        "steps": len(times), "height": float(tree.height), "branches": int(br.n_branches),
        "gap": {"worst": float(gap[g]) if len(gap) else 0.0, "branch": g,
                "parent": int(br.parent[g]) if len(gap) else -1,
                "where": [float(x) for x in where[g]], "time": float(when[g]),
                "limit": options.max_gap, "ok": gap_ok,
                "over": int((gap > options.max_gap).sum())},
        "stretch": {"worst": float(stretch[s]) if len(stretch) else 0.0, "branch": s,
                    "where": [float(x) for x in br.base[s]], "time": float(s_when[s]),
                    "limit": options.max_stretch, "ok": st_ok,
                    "over": int((stretch > options.max_stretch).sum())},
        "junctions": junctions, "roots": roots, "edges": edge_rep, "welds": weld_rep,
        "ok": gap_ok and st_ok and roots["ok"] and edge_ok and weld_ok,
    }


def junction_kinds(tree: Tree) -> np.ndarray:
    """Kind of every branch's junction with its parent.

    ``root`` for a stem; ``continuation`` (a chain's next piece: where it also has another
    child at its tip, that child is a ``split``); ``weld`` for a child whose surface is one welded
    piece with its parent's (its vertices and the parent's are in one connected component of
    the position-welded mesh, joined along edges: surfaces that only touch at a vertex are
    not welded, :func:`vegbake.hierarchy.forks.split_pinches`); ``split`` for a child that
    leaves a ring of its parent from which another branch leaves too (attachments closer than
    the parent's radius there: the arms of a fork); ``lateral`` for the others.  (Thickness
    does not tell a fork's arm from a side branch: Sapling's and ez-tree's side branches start
    0.4-1.2x as thick as their parent there.)

    Returns
    -------
    (b,) str (object array)
    """
    from .hierarchy.forks import split_pinches
    from .hierarchy.parents import HierarchyOptions
    from .hierarchy.segment import components, weld

    br = tree.branches
    n = br.n_branches
    kinds = np.full(n, "lateral", dtype=object)
    par = np.maximum(br.parent, 0)
    # the parent's radius where the child leaves
    if br.skeleton_r is not None and n:
        ss, sr = br.skeleton_s[par], br.skeleton_r[par]
        k = ss.shape[1]
        hi = np.clip((ss < br.attach_s[:, None]).sum(axis=1), 1, k - 1)
        rows = np.arange(n)
        s0, s1 = ss[rows, hi - 1], ss[rows, hi]
        f = np.clip((br.attach_s - s0) / np.maximum(s1 - s0, 1e-12), 0.0, 1.0)
        prad = (1 - f) * sr[rows, hi - 1] + f * sr[rows, hi]
    else:
        prad = br.radius[par]
    # two or more children leaving one ring of the parent: within the parent's radius there
    kid = np.nonzero(br.parent >= 0)[0]
    o = kid[np.lexsort((br.attach_s[kid], br.parent[kid]))]
    same = (br.parent[o][1:] == br.parent[o][:-1]) & \
        (np.abs(br.attach_s[o][1:] - br.attach_s[o][:-1]) <= np.maximum(prad[o][1:], prad[o][:-1]))
    fork = np.zeros(n, bool)
    fork[o[1:][same]] = True
    fork[o[:-1][same]] = True
    kinds[fork] = "split"
    pos = tree.trunk.positions
    size = float(np.linalg.norm(np.ptp(pos, axis=0))) or 1.0
    wid = split_pinches(weld(pos, HierarchyOptions().weld_tolerance * size), tree.trunk.faces)
    _, comp = components(wid, tree.trunk.faces)
    comp_b = np.zeros(n, np.int64)
    comp_b[br.vertex_branch] = comp
    kinds[(br.parent >= 0) & (comp_b == comp_b[par])] = "weld"
    kinds[(br.parent >= 0) & br.continuation] = "continuation"
    kinds[br.parent < 0] = "root"
    return kinds


def _roots(tree: Tree, table: np.ndarray) -> dict:
    """The file's stems (level-0 rows of its branch table) and whether each stands on the base.

    Parameters
    ----------
    table : (r, 16) float64
        The branch table (texel 1: base and length, texel 3: level).
    """
    pos = tree.trunk.positions
    br = tree.branches
    # the base, not a branch tip hanging below it (hierarchy/base.py)
    ground = base_height(np.stack([br.base[:, 1], br.tip[:, 1]], axis=1),
                         np.stack([br.radius, br.radius_tip], axis=1), float(pos[:, 1].min()))
    size = float(np.linalg.norm(np.ptp(pos, axis=0))) or 1.0
    stems = np.nonzero(np.round(table[:, 15]) == 0)[0]
    out = []
    for r in stems:
        base = table[r, 4:7]
        # the stem's radius: the branch of the re-derived hierarchy whose base is nearest
        b = int(np.argmin(np.linalg.norm(br.base - base, axis=1))) if br.n_branches else 0
        tol = max(ROOT_TOLERANCE * size, 2.0 * float(br.radius[b]) if br.n_branches else 0.0)
        h = float(base[1] - ground)
        out.append({"row": int(r), "at": [float(x) for x in base], "height": h,
                    "tolerance": tol, "floating": bool(h > tol)})
    floating = [x for x in out if x["floating"]]
    return {"stems": len(out), "floating": len(floating), "list": out, "ok": not floating}
