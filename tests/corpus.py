"""The ez-tree corpus: third-party generator trees with the generator's own ground truth.

``tools/eztree/generate.mjs OUTDIR`` runs @dgreenheck/ez-tree (npm, package.json) headless and
writes one OBJ (``trunk`` + ``leaves``) and one truth JSON per tree, for every preset it ships
with three seeds each.  This module runs it, loads a tree through vegbake's own loader and
turns the JSON into a :class:`vegbake.metrics.GroundTruth` in the loaded meshes' numbering.

Used by the tests (session fixtures ``eztree_corpus`` and ``eztree_built`` in conftest.py) and
by ``bench/bench_hierarchy.py``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vegbake.metrics import GroundTruth

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "eztree" / "generate.mjs"

__all__ = ["generate", "CorpusTree", "load_truth", "build", "ROOT", "SCRIPT"]


@dataclass(frozen=True)
class CorpusTree:
    """One generated tree: ``name`` (``oak_large_s1``), preset, seed and file paths."""

    name: str
    preset: str
    seed: int
    obj: Path
    truth: Path


def generate(outdir, presets=None, seeds=None, textures=False) -> list[CorpusTree]:
    """Run the Node generator into ``outdir`` and list what it wrote.

    Parameters
    ----------
    outdir : path
    presets : list of str, optional
        ez-tree preset names (default: all it ships).
    seeds : list of int, optional
        Default: each preset's own seed, 1 and 2.
    textures : bool, optional
        Also write each tree's .mtl with ez-tree's own bark and leaf textures beside it
        (``generate.mjs --textures``), as a user's OBJ export would.
    """
    node = shutil.which("node")
    if node is None:
        raise RuntimeError("node is not on PATH: install Node.js 20 (see README)")
    outdir = Path(outdir)
    cmd = [node, str(SCRIPT), str(outdir)]
    for p in presets or ():
        cmd += ["--preset", p]
    if seeds:
        cmd += ["--seeds", ",".join(str(int(s)) for s in seeds)]
    if textures:
        cmd.append("--textures")
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True, text=True)
    index = json.loads((outdir / "index.json").read_text())
    return [CorpusTree(e["name"], e["preset"], int(e["seed"]), outdir / e["obj"],
                       outdir / e["truth"]) for e in index]


def _truth_faces(rec):
    """The generator's triangles of one branch (generateBranchIndices), truth vertex ids."""
    seg, sec, v0 = rec["segments"], rec["sections"], rec["vert_start"]
    n = seg + 1
    i, j = np.meshgrid(np.arange(sec), np.arange(seg), indexing="ij")
    v1 = v0 + i * n + j
    v2 = v1 + 1
    v3, v4 = v1 + n, v2 + n
    return np.stack([np.stack([v1, v3, v2], -1), np.stack([v2, v3, v4], -1)], 2).reshape(-1, 3)


def obj_trunk_rows(obj, prefix: str, dtype) -> np.ndarray:
    """The ``prefix`` lines (``"v "`` positions, ``"f "`` faces) of the ``trunk`` object of a
    corpus OBJ (ez-tree's or Sapling's: the trunk comes before ``o leaves``), as written."""
    rows = []
    with open(obj, encoding="ascii") as fh:
        for line in fh:
            if line.startswith(prefix):
                rows.append(line[len(prefix):])
            elif line.startswith("o leaves"):
                break
    return np.loadtxt(rows, dtype=dtype)


def _obj_trunk_positions(obj):
    """Vertex positions of the ``trunk`` object of a corpus OBJ (as written, in order)."""
    return obj_trunk_rows(obj, "v ", np.float64).reshape(-1, 3)


def _match_in_order(truth_tris, loaded_tris):
    """Index of the truth triangle each loaded triangle is (a subsequence, same order)."""
    scale = max(float(np.abs(truth_tris).max()), 1e-12)
    key_t = [tuple(r) for r in np.round(truth_tris.reshape(len(truth_tris), -1) / scale, 5)]
    key_l = [tuple(r) for r in np.round(loaded_tris.reshape(len(loaded_tris), -1) / scale, 5)]
    out = np.empty(len(key_l), np.int64)
    j = 0
    for i, k in enumerate(key_l):
        while key_t[j] != k:
            j += 1
        out[i] = j
        j += 1
    return out


def load_truth(path, tree) -> GroundTruth:
    """The truth JSON of a corpus tree, in the numbering of ``tree`` (loaded from its OBJ).

    Raises
    ------
    AssertionError
        If the loader changed the triangle count or order (the truth would not line up).
    """
    data = json.loads(Path(path).read_text())
    recs = data["branches"]
    faces = tree.trunk.faces
    t = len(recs)
    truth_faces = np.concatenate([_truth_faces(r) for r in recs])
    seg_of = np.concatenate([np.full(r["face_end"] - r["face_start"], k) for k, r in
                             enumerate(recs)])
    assert len(truth_faces) == data["n_trunk_faces"]
    kept = np.arange(len(truth_faces))
    if len(faces) != len(truth_faces):
        # the loader dropped degenerate triangles (an evergreen's tip ring has radius 0):
        # line the kept ones up in order by their corner positions
        kept = _match_in_order(_obj_trunk_positions(Path(path).with_suffix(".obj"))[truth_faces],
                               tree.trunk.positions[faces])
    face_branch = seg_of[kept]
    vmap = np.full(data["n_trunk_vertices"], -1, np.int64)
    vmap[truth_faces[kept].ravel()] = faces.ravel()
    rings = []
    for r in recs:
        seg, n = r["segments"], r["segments"] + 1
        ids = r["vert_start"] + np.arange(r["sections"] + 1)[:, None] * n + np.arange(seg)[None]
        m = vmap[ids]
        # a ring vertex only in dropped triangles (a collapsed tip): use a kept neighbour
        m = np.where(m >= 0, m, np.max(m, axis=1, keepdims=True))
        rings.append(m)
    leaf_face_branch = None
    if tree.leaves is not None:
        assert tree.leaves.n_faces == data["n_leaf_faces"]
        leaf_face_branch = np.full(tree.leaves.n_faces, -1, np.int64)
        for k, r in enumerate(recs):
            leaf_face_branch[r["leaf_face_start"]:r["leaf_face_end"]] = k
    parent = np.array([r["parent"] for r in recs], np.int64)
    cont = np.array([r["kind"] == "continuation" for r in recs])
    attach = np.array([np.nan if r["attach"] is None else float(r["attach"]) for r in recs])
    return GroundTruth(face_branch=face_branch, parent=parent, continuation=cont,
                       leaf_face_branch=leaf_face_branch, rings=rings, attach=attach,
                       name=f"{data['preset']} seed {data['seed']}")


def build(entry: CorpusTree, *, noise_size: int = 32):
    """Load, segment, link and bind one corpus tree; returns ``(tree, truth, ctx)``."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(entry.obj, LoadOptions(), ctx)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=noise_size), ctx)
    return tree, load_truth(entry.truth, tree), ctx
