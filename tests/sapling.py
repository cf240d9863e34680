"""The Sapling corpus: Blender's Sapling Tree Gen trees with the generator's own ground truth.

``tools/sapling/generate.py`` runs inside Blender (Debian's ``blender`` ships the
``add_curve_sapling`` add-on) and writes one OBJ (``trunk`` + ``leaves``, triangles) and one truth
JSON per tree.  Small trees of it are committed under ``tests/data/sapling/`` (so the tests need
no Blender); :func:`generate` makes more where Blender is installed.  This module loads a tree
through vegbake's own loader and turns its JSON into a :class:`vegbake.metrics.GroundTruth` in
the loaded meshes' numbering.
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
SCRIPT = ROOT / "tools" / "sapling" / "generate.py"
DATA = ROOT / "tests" / "data" / "sapling"

__all__ = ["SaplingTree", "committed", "unpack", "generate", "load_truth", "build", "blender",
           "kinds"]


@dataclass(frozen=True)
class SaplingTree:
    """One generated tree: ``name`` (``small_maple_s0``), preset, seed and file paths."""

    name: str
    preset: str
    seed: int
    obj: Path
    truth: Path


def _index(outdir):
    outdir = Path(outdir)
    index = json.loads((outdir / "index.json").read_text())
    return [SaplingTree(e["name"], e["preset"], int(e["seed"]), outdir / e["obj"],
                        outdir / e["truth"]) for e in index]


def committed() -> list[dict]:
    """The index of the trees committed as test data (``tests/data/sapling/index.json``)."""
    return json.loads((DATA / "index.json").read_text())


def unpack(outdir) -> list[SaplingTree]:
    """Decompress the committed trees (``.obj.xz``, 1.6 MB in all) into ``outdir``."""
    import lzma

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    index = []
    for e in committed():
        obj = outdir / (e["name"] + ".obj")
        obj.write_bytes(lzma.decompress((DATA / e["obj"]).read_bytes()))
        truth = outdir / e["truth"]
        truth.write_bytes((DATA / e["truth"]).read_bytes())
        index.append({**e, "obj": obj.name})
    (outdir / "index.json").write_text(json.dumps(index, indent=1))
    return _index(outdir)


def blender():
    """Path of a Blender with the Sapling add-on, or None."""
    return shutil.which("blender")


def generate(outdir, presets=(), seeds=(0,), levels=None, *, script=SCRIPT) -> list[SaplingTree]:
    """Run ``script`` (``tools/sapling/generate.py``, or ``skin.py``) in Blender (headless) into
    ``outdir``."""
    exe = blender()
    if exe is None:
        raise RuntimeError("blender is not on PATH: apt-get install blender (Debian ships Sapling)")
    cmd = [exe, "-b", "--factory-startup", "--python", str(script), "--", str(outdir)]
    for p in presets:
        cmd += ["--preset", p]
    cmd += ["--seeds", ",".join(str(int(s)) for s in seeds)]
    if levels is not None:
        cmd += ["--levels", str(int(levels))]
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True, text=True)
    return _index(outdir)


def _obj_trunk_triangles(obj):
    """Triangles of the ``trunk`` object of a Sapling corpus OBJ, 0-based, as written."""
    from corpus import obj_trunk_rows

    return obj_trunk_rows(obj, "f ", np.int64).reshape(-1, 3) - 1


def load_truth(path, tree) -> GroundTruth:
    """The truth JSON of a Sapling tree, in the numbering of ``tree`` (loaded from its OBJ)."""
    path = Path(path)
    data = json.loads(path.read_text())
    recs = data["branches"]
    faces = tree.trunk.faces
    assert len(faces) == data["n_trunk_faces"], (len(faces), data["n_trunk_faces"])
    face_branch = np.concatenate([np.full(r["face_end"] - r["face_start"], k, np.int64)
                                  for k, r in enumerate(recs)])
    obj_tris = _obj_trunk_triangles(path.with_suffix(".obj"))
    vmap = np.full(data["n_trunk_vertices"], -1, np.int64)
    vmap[obj_tris.ravel()] = faces.ravel()
    rings = []
    for r in recs:
        ids = r["vert_start"] + np.arange(r["rings"])[:, None] * r["sections"] \
            + np.arange(r["sections"])[None]
        m = vmap[ids]
        # a ring vertex used by no kept triangle (a closed tip): a kept neighbour of its ring
        m = np.where(m >= 0, m, np.max(m, axis=1, keepdims=True))
        rings.append(m)
    return branch_truth(data, tree, face_branch, rings)


def branch_truth(data, tree, face_branch, rings, suffix: str = "") -> GroundTruth:
    """The truth of a Sapling index record (``data``), its ``face_branch`` and ``rings`` already
    in ``tree``'s numbering: parents, kinds, attachments and the leaves' branches."""
    recs = data["branches"]
    leaf_face_branch = None
    if tree.leaves is not None:
        assert tree.leaves.n_faces == data["n_leaf_faces"]
        leaf_face_branch = np.repeat(np.asarray(data["leaf_branch"], np.int64),
                                     np.asarray(data["leaf_faces"], np.int64))
    parent = np.array([r["parent"] for r in recs], np.int64)
    cont = np.array([r["kind"] == "continuation" for r in recs])
    attach = np.array([np.nan if r["attach"] is None else float(r["attach"]) for r in recs])
    return GroundTruth(face_branch=face_branch, parent=parent, continuation=cont,
                       leaf_face_branch=leaf_face_branch, rings=rings, attach=attach,
                       name=f"sapling {data['preset']} seed {data['seed']}{suffix}")


def kinds(path) -> np.ndarray:
    """(t,) the truth ``kind`` of every spline (root, lateral, split, continuation)."""
    return np.array([r["kind"] for r in json.loads(Path(path).read_text())["branches"]])


def build(entry: SaplingTree, *, noise_size: int = 32):
    """Load, segment, link and bind one Sapling tree; returns ``(tree, truth, ctx)``."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(entry.obj, LoadOptions(), ctx)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=noise_size), ctx)
    return tree, load_truth(entry.truth, tree), ctx
