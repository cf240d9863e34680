"""Welded versions of the ez-tree corpus, with the ground truth carried over from the tubes.

Each ez-tree branch segment is an open tube of rings (``sections + 1`` rings of ``segments``
vertices, the seam vertex repeated).  :func:`weld` closes every tube (a fan cap at each
open end; a ring collapsed to a point, an evergreen's apex, becomes the cone's tip), hands
all of them to manifold3d as separate ``Manifold`` objects and takes their boolean union:
one closed, connected trunk surface, as a Skin modifier, MTree or a remesh would give.

Ground truth (:func:`load_truth`, a :class:`vegbake.metrics.GroundTruth` in the loaded
mesh's numbering):

* ``face_branch``: the tube each welded triangle came from, exact (manifold's
  ``face_id``: every output triangle keeps the face id of the input triangle it is part of, and each tube numbers its own);
* ``rings``: each tube's ring vertices, located in the welded mesh by position (manifold
  keeps every surviving input vertex, in float32); a vertex the union removed (inside
  another tube: a child's base ring sits on its parent's axis) is replaced by the nearest
  welded vertex of the same tube, or -1 where the tube has none (``rings_alive`` says which
  entries are the tube's own surviving vertices);
* parents, continuations, attachments and the leaves' branches: the generator's own.

Used by ``tests/test_welded.py`` (a subset) and ``bench/bench_welded.py`` (the whole corpus).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from vegbake.metrics import GroundTruth

__all__ = ["WeldedTree", "closed_tubes", "weld", "load_truth", "build"]


@dataclass(frozen=True)
class WeldedTree:
    """A welded corpus tree: ``obj`` (trunk = the union, leaves as generated), ``truth`` (npz)
    and the separate original it came from (``source_obj``, ``source_truth``)."""

    name: str
    obj: Path
    truth: Path
    source_obj: Path
    source_truth: Path


def _obj_blocks(obj):
    """Lines of a corpus OBJ split into the trunk's vertex lines and the leaves block."""
    lines = Path(obj).read_text(encoding="ascii").splitlines()
    cut = next(i for i, ln in enumerate(lines) if ln.startswith("o leaves"))
    trunk_v = [ln[2:] for ln in lines[:cut] if ln.startswith("v ")]
    return np.loadtxt(trunk_v, dtype=np.float64).reshape(-1, 3), lines[cut:]


def closed_tubes(positions, recs):
    """One closed, outward-oriented triangle mesh per ez-tree segment.

    Parameters
    ----------
    positions : (n, 3) float
        The corpus OBJ's trunk vertices.
    recs : list of dict
        The truth JSON's ``branches``.

    Returns
    -------
    list of (verts (v, 3) float64, tris (t, 3) int64, ring_ids (r, k) int64)
        ``ring_ids`` are the OBJ vertex ids of each ring (seam duplicate dropped).
    """
    out = []
    for r in recs:
        seg, n = r["segments"], r["segments"] + 1
        ids = r["vert_start"] + np.arange(r["sections"] + 1)[:, None] * n + np.arange(seg)[None]
        ring = positions[ids]                                     # (R, seg, 3)
        cen = ring.mean(axis=1)
        rad = np.linalg.norm(ring - cen[:, None], axis=2).max(axis=1)
        scale = max(float(rad.max()), 1e-9)
        point = rad <= 1e-6 * scale + 1e-9                        # collapsed ring: a cone tip
        keep = ~point
        kr = np.nonzero(keep)[0]
        verts = [ring[kr].reshape(-1, 3)]
        idx = np.full(ring.shape[:2], -1, np.int64)
        idx[kr] = np.arange(len(kr) * seg).reshape(len(kr), seg)
        tris = []
        j = np.arange(seg)
        j1 = (j + 1) % seg
        for a, b in zip(kr[:-1], kr[1:]):
            if b != a + 1:
                continue
            tris.append(np.stack([idx[a, j], idx[b, j], idx[a, j1]], 1))
            tris.append(np.stack([idx[a, j1], idx[b, j], idx[b, j1]], 1))
        nv = len(kr) * seg
        extra = []
        # caps: a flat fan at an open end ring; where the end rings collapsed to a point (an
        # evergreen's apex), a cone to the first of them.  Windings as the quads' (outward
        # or all inward; the signed volume below decides)
        first, last = kr[0], kr[-1]
        c = nv + len(extra)
        extra.append(cen[first - 1] if first > 0 else cen[first])
        tris.append(np.stack([np.full(seg, c), idx[first, j], idx[first, j1]], 1))
        c = nv + len(extra)
        extra.append(cen[last + 1] if last < len(ring) - 1 else cen[last])
        tris.append(np.stack([np.full(seg, c), idx[last, j1], idx[last, j]], 1))
        v = np.concatenate(verts + ([np.array(extra)] if extra else []))
        t = np.concatenate(tris)
        # outward: positive signed volume
        tri = v[t]
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
        if vol < 0:
            t = t[:, ::-1]
        out.append((v, t, ids))
    return out


def weld(obj, truth, outdir) -> WeldedTree:
    """Write the welded version of one corpus tree (OBJ + truth npz) into ``outdir``."""
    import manifold3d as m3

    obj, truth, outdir = Path(obj), Path(truth), Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = json.loads(truth.read_text())
    recs = data["branches"]
    pos, leaves_block = _obj_blocks(obj)
    tubes = closed_tubes(pos, recs)
    mans, off = [], [0]
    for v, t, _ in tubes:
        # a face id per input triangle: the union keeps them (and, unlike as_original(),
        # does not merge coplanar triangles, which would drop a straight tube's rings)
        mans.append(m3.Manifold(m3.Mesh(vert_properties=v.astype(np.float32),
                                        tri_verts=t.astype(np.uint32),
                                        face_id=(off[-1] + np.arange(len(t))).astype(np.uint32))))
        off.append(off[-1] + len(t))
    mesh = m3.Manifold.batch_boolean(mans, m3.OpType.Add).to_mesh()
    wv = np.asarray(mesh.vert_properties, np.float64)[:, :3]
    wt = np.asarray(mesh.tri_verts, np.int64)
    face_branch = np.searchsorted(np.asarray(off), np.asarray(mesh.face_id, np.int64),
                                  side="right") - 1
    # drop degenerate triangles (the loader would), keep the order
    tri = wv[wt]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    ok = (area > 1e-12 * max(float(np.ptp(wv, axis=0).max()), 1e-9) ** 2) & \
        (wt[:, 0] != wt[:, 1]) & (wt[:, 1] != wt[:, 2]) & (wt[:, 0] != wt[:, 2])
    wt, face_branch = wt[ok], face_branch[ok]
    used = np.unique(wt)
    remap = np.full(len(wv), -1, np.int64)
    remap[used] = np.arange(len(used))
    wv, wt = wv[used], remap[wt]
    name = obj.stem + "_welded"
    out_obj = outdir / f"{name}.obj"
    n_old = len(pos)
    lines = [f"# welded (manifold3d boolean union of the tubes) from {obj.name}", "o trunk"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in wv]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in wt]
    shift = len(wv) - n_old
    for ln in leaves_block:
        if ln.startswith("f "):
            parts = []
            for c in ln[2:].split():
                # v indices follow the new trunk; vt/vn lose the old trunk's (it has none now)
                f = c.split("/")
                f = [str(int(f[0]) + shift)] + [str(int(x) - n_old) if x else "" for x in f[1:]]
                parts.append("/".join(f))
            ln = "f " + " ".join(parts)
        lines.append(ln)
    tmp = out_obj.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="ascii")
    tmp.replace(out_obj)
    # ring positions (seam duplicate dropped) of every tube, flattened
    ring_pos = np.concatenate([pos[i].reshape(-1, 3) for _, _, i in tubes])
    ring_shape = np.array([i.shape for _, _, i in tubes], np.int64)
    out_truth = outdir / f"{name}.npz"
    np.savez_compressed(out_truth, face_branch=face_branch, ring_pos=ring_pos,
                        ring_shape=ring_shape, n_faces=len(wt),
                        meta=json.dumps({"preset": data["preset"], "seed": data["seed"]}))
    return WeldedTree(name, out_obj, out_truth, obj, truth)


def load_truth(welded: WeldedTree, tree) -> GroundTruth:
    """The welded tree's truth in the numbering of ``tree`` (loaded from ``welded.obj``).

    Also sets ``rings_alive`` (list of (r, k) bool) as an attribute of the returned truth's
    ``meta`` dict (see module docstring).
    """
    z = np.load(welded.truth)
    data = json.loads(Path(welded.source_truth).read_text())
    recs = data["branches"]
    faces = tree.trunk.faces
    assert len(faces) == int(z["n_faces"]), (len(faces), int(z["n_faces"]))
    face_branch = z["face_branch"]
    pos = tree.trunk.positions
    t = len(recs)
    # vertices of each tube: corners of its triangles
    vb = np.full(len(pos), -1, np.int64)
    vb[faces.ravel()] = np.repeat(face_branch, 3)
    kd = cKDTree(pos)
    size = float(np.linalg.norm(np.ptp(pos, axis=0)))
    d, hit = kd.query(z["ring_pos"])
    alive_all = d <= 1e-6 * size
    rings, alive = [], []
    start = 0
    seg_trees = {}
    for k, (r, m) in enumerate(z["ring_shape"]):
        n = r * m
        h = hit[start:start + n].copy()
        a = alive_all[start:start + n].copy()
        if not a.all():
            if k not in seg_trees:
                own = np.nonzero(vb == k)[0]
                seg_trees[k] = (own, cKDTree(pos[own]) if len(own) else None)
            own, tk = seg_trees[k]
            if tk is not None:
                _, j = tk.query(z["ring_pos"][start:start + n][~a])
                h[~a] = own[j]
            else:
                h[~a] = -1
        rings.append(h.reshape(r, m))
        alive.append(a.reshape(r, m))
        start += n
    leaf_face_branch = None
    if tree.leaves is not None:
        assert tree.leaves.n_faces == data["n_leaf_faces"]
        leaf_face_branch = np.full(tree.leaves.n_faces, -1, np.int64)
        for k, r in enumerate(recs):
            leaf_face_branch[r["leaf_face_start"]:r["leaf_face_end"]] = k
    parent = np.array([r["parent"] for r in recs], np.int64)
    cont = np.array([r["kind"] == "continuation" for r in recs])
    attach = np.array([np.nan if r["attach"] is None else float(r["attach"]) for r in recs])
    gt = GroundTruth(face_branch=face_branch, parent=parent, continuation=cont,
                     leaf_face_branch=leaf_face_branch, rings=rings, attach=attach,
                     name=f"{data['preset']} seed {data['seed']} welded")
    object.__setattr__(gt, "rings_alive", alive)
    assert len(parent) == t
    return gt


def build(welded: WeldedTree, *, noise_size: int = 32):
    """Load, segment, link and bind one welded tree; returns ``(tree, truth, ctx)``."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    ctx = Context(verbosity=0)
    tree = load_tree(welded.obj, LoadOptions(), ctx)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=noise_size), ctx)
    return tree, load_truth(welded, tree), ctx
