"""``vegbake check``: does a baked tree hold together in strong wind?

Only the file is read.  Its bark mesh is segmented and linked again (the same hierarchy
stage as the build: an independent look at the geometry), and the numpy oracle
(:mod:`vegbake.wind.animate`) animates the file's own weights, rows, curve offsets, branch table and noise
at a strong wind over some seconds.  Two numbers come out, each with the branch and the
place where it is worst:

* the **child-base gap**: how far a child's base ring leaves the rendered surface of its
  parent (:func:`vegbake.metrics.own_tear_gaps`), as a fraction of the tree height;
* the **stretch**: how much a branch's centre line grows or shrinks
  (:func:`vegbake.metrics.surface_stretch`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError, OptionsError, VegbakeError
from .tree import Mesh, Tree, WindData

__all__ = ["CheckOptions", "check_file", "DEFAULT_MAX_GAP", "DEFAULT_MAX_STRETCH"]

#: Default limit of the child-base gap (fraction of the tree height): 0.1 %.
DEFAULT_MAX_GAP = 1e-3
#: Default limit of the branch stretch (relative length change): 5 %.
DEFAULT_MAX_STRETCH = 0.05


@dataclass(frozen=True)
class CheckOptions:
    """``strength``: wind strength; ``seconds`` and ``steps``: the times sampled in
    ``[0, seconds]``; ``max_gap`` (fraction of the height) and ``max_stretch`` (relative)."""

    strength: float = 3.0
    seconds: float = 20.0
    steps: int = 21
    max_gap: float = DEFAULT_MAX_GAP
    max_stretch: float = DEFAULT_MAX_STRETCH

    def __post_init__(self):
        for name in ("strength", "seconds", "max_gap", "max_stretch"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise OptionsError(f"--{name.replace('_', '-')} must be a finite number >= 0, "
                                   f"got {v}", stage="check", fix="pass e.g. 3")
        if self.steps < 1:
            raise OptionsError(f"--steps must be >= 1, got {self.steps}", stage="check",
                               fix="pass e.g. 21")


def _read(path: Path):
    from .viewer.gltf import load_scene

    if not path.is_file():
        raise InputError("file not found", stage="check", path=str(path),
                         fix="pass the .glb or .gltf that `vegbake build` wrote")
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
    packed = w.branch_table.reshape(-1, 16)[:rows_n, :4].astype(np.float64)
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
    gap, where, when = metrics.own_tear_gaps(tree, strength=options.strength, times=times)
    stretch, s_when = metrics.surface_stretch(tree, strength=options.strength, times=times)
    br = tree.branches
    g = int(np.argmax(gap)) if len(gap) else 0
    s = int(np.argmax(stretch)) if len(stretch) else 0
    gap_ok = bool(gap.max(initial=0.0) <= options.max_gap)
    st_ok = bool(stretch.max(initial=0.0) <= options.max_stretch)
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
        "ok": gap_ok and st_ok,
    }
