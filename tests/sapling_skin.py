"""Welded Sapling trees: the curves skinned into one connected mesh (Blender's Skin modifier).

``tools/sapling/skin.py`` (run in Debian's Blender) writes each tree's skin OBJ and a JSON with
the skeleton the skin was made from (a point per evaluated curve point, with the curve's
radius; edges along each spline and from each child to its parent) and the separate tree's
truth.  Here the truth is carried over to the skin's triangles and rings
(:func:`load_truth`, a :class:`vegbake.metrics.GroundTruth` for ``vegbake/metrics_weld.py``):

* ``face_branch``: the spline of the skeleton edge whose capsule surface (radii linear along
  the edge) is nearest the triangle's centroid;
* ``rings``: per spline and curve point, the 4 vertices of that spline's triangles nearest
  the point (the skin's square frame there); ``rings_alive`` is false where such a vertex is
  more than 2 radii away (a junction's hull took the frame);
* parents, kinds, attachments and the leaves: Sapling's own (``tools/sapling/generate.py``).

Small trees are committed under ``tests/data/sapling_skin/``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import sapling
from vegbake.metrics import GroundTruth

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "sapling" / "skin.py"
DATA = ROOT / "tests" / "data" / "sapling_skin"

__all__ = ["committed", "unpack", "generate", "load_truth", "build"]


def committed() -> list[dict]:
    """The index of the committed skin trees."""
    return json.loads((DATA / "index.json").read_text())


def unpack(outdir) -> list:
    """Decompress the committed skin trees into ``outdir``."""
    import lzma

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    index = []
    for e in committed():
        obj = outdir / (e["name"] + ".obj")
        obj.write_bytes(lzma.decompress((DATA / e["obj"]).read_bytes()))
        (outdir / e["truth"]).write_bytes(lzma.decompress((DATA / (e["truth"] + ".xz"))
                                                          .read_bytes()))
        index.append({**e, "obj": obj.name})
    (outdir / "index.json").write_text(json.dumps(index, indent=1))
    return sapling._index(outdir)


def generate(outdir, presets=(), seeds=(0,), levels=None) -> list:
    """Run ``tools/sapling/skin.py`` in Blender (headless) into ``outdir``."""
    return sapling.generate(outdir, presets, seeds, levels, script=SCRIPT)


def carry_over(data, positions, faces):
    """The skeleton's truth on a skin mesh: ``face_branch`` (m,), ``rings`` and ``alive``.

    Parameters
    ----------
    data : dict
        The skin JSON.
    positions : (n, 3) float
        Skin vertices (vegbake's Y-up frame: Blender's ``(x, z, -y)``).
    faces : (m, 3) int
    """
    from scipy.spatial import cKDTree

    sk = data["skeleton"]
    pts = np.asarray(sk["points"], float)
    pts = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)  # as the OBJ writes them
    rad = np.asarray(sk["radii"], float)
    e = np.asarray(sk["edges"], np.int64).reshape(-1, 2)
    ek = np.asarray(sk["edge_spline"], np.int64)
    a, b, ra, rb = pts[e[:, 0]], pts[e[:, 1]], rad[e[:, 0]], rad[e[:, 1]]
    cen = positions[faces].mean(axis=1)
    # candidate edges per centroid: the k nearest edge midpoints (a k-d tree), exact distances
    mid = 0.5 * (a + b)
    kd = cKDTree(mid)
    k = min(24, len(mid))
    _, cand = kd.query(cen, k=k)
    cand = cand.reshape(len(cen), k)
    face_branch = np.empty(len(faces), np.int64)
    for lo in range(0, len(cen), 4096):
        c = cand[lo:lo + 4096]
        p = cen[lo:lo + 4096]
        d = b[c] - a[c]
        l2 = np.maximum((d * d).sum(-1), 1e-30)
        t = np.clip(np.einsum("nej,nej->ne", p[:, None] - a[c], d) / l2, 0.0, 1.0)
        q = a[c] + t[..., None] * d
        dist = np.abs(np.linalg.norm(p[:, None] - q, axis=-1) - (ra[c] + (rb[c] - ra[c]) * t))
        face_branch[lo:lo + 4096] = ek[c[np.arange(len(c)), np.argmin(dist, axis=1)]]
    rings, alive = [], []
    for s, own in enumerate(sk["spline_points"]):
        mine = np.unique(faces[face_branch == s])
        if not len(mine):
            mine = np.unique(faces)
        tree = cKDTree(positions[mine])
        q = pts[np.asarray(own, np.int64)]
        dd, j = tree.query(q, k=min(4, len(mine)))
        dd, j = dd.reshape(len(q), -1), j.reshape(len(q), -1)
        rings.append(mine[j])
        alive.append(dd <= 2.0 * rad[np.asarray(own)][:, None] + 1e-9)
    return face_branch, rings, alive


def load_truth(path, tree) -> GroundTruth:
    """The truth of a skin tree in the numbering of ``tree`` (loaded from its OBJ); sets
    ``rings_alive`` on the returned truth (``vegbake/metrics_weld.py`` reads it)."""
    path = Path(path)
    data = json.loads(path.read_text())
    assert tree.trunk.n_faces == data["n_trunk_faces"], (tree.trunk.n_faces, data["n_trunk_faces"])
    face_branch, rings, alive = carry_over(data, tree.trunk.positions, tree.trunk.faces)
    gt = sapling.branch_truth(data, tree, face_branch, rings, " skin")
    object.__setattr__(gt, "rings_alive", alive)
    return gt


def build(entry, *, noise_size: int = 32):
    """Load, segment, link and bind one skin tree; returns ``(tree, truth, ctx)``."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(entry.obj, LoadOptions(), ctx)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=noise_size), ctx)
    return tree, load_truth(entry.truth, tree), ctx
