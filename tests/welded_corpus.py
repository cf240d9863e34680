"""Welded versions of the ez-tree corpus, with the ground truth carried over from the tubes.

Each ez-tree branch segment is an open tube of rings (``sections + 1`` rings of ``segments``
vertices, the seam vertex repeated).  :func:`weld` closes every tube (a fan cap at each
open end; a ring collapsed to a point, an evergreen's apex, becomes the cone's tip), hands
all of them to manifold3d as separate ``Manifold`` objects and welds them, in one of two
ways (``mode``):

* ``"joined"`` (the corpus the targets are measured on): each tube's surface outside its
  **parent and children only** (its triangles of the union of it with its relatives), so the
  surface is welded exactly where the generator joined two branches.  ez-tree's tubes also
  cross unrelated ones (a twig through a neighbour's limb, siblings whose bases overlap):
  those pass through each other, as a Skin modifier's or MTree's branches do.  One
  connected trunk surface; where two siblings' bases overlap on their parent, each keeps
  its part inside the other, so a few slits of boundary edges remain (36 edges on
  oak_small_s1's 6 000 triangles).
* ``"union"``: the boolean union of all tubes, as a remesh or a voxel sculpt gives.  Where
  tubes of unrelated branches cross, the union glues them into one surface: there the
  generator's answer ("this twig hangs from that limb only") is no longer a property of the
  mesh (the glued branches cannot sway apart without tearing the surface), so the
  generator's truth cannot be carried over.  :func:`vegbake.metrics_weld.crossing_branches`
  counts the branches so glued (0-122 per tree); bench/bench_welded.py measures both modes.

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

__all__ = ["WeldedTree", "closed_tubes", "weld", "load_truth", "build", "MODES"]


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


def _ring_ids(r):
    """OBJ vertex ids of one segment's rings, (sections + 1, segments) (seam dropped)."""
    seg, n = r["segments"], r["segments"] + 1
    return r["vert_start"] + np.arange(r["sections"] + 1)[:, None] * n + np.arange(seg)[None]


def _tube_mesh(ring, band_owner):
    """A closed, outward-oriented tube through ``ring`` (R, seg, 3).

    ``band_owner`` (R - 1,) names the segment of each band between two rings; the start
    cap belongs to the first band's, the end cap to the last's.

    Returns
    -------
    verts (v, 3), tris (t, 3), owner (t,)
    """
    seg = ring.shape[1]
    cen = ring.mean(axis=1)
    rad = np.linalg.norm(ring - cen[:, None], axis=2).max(axis=1)
    scale = max(float(rad.max()), 1e-9)
    point = rad <= 1e-6 * scale + 1e-9                        # collapsed ring: a cone tip
    kr = np.nonzero(~point)[0]
    idx = np.full(ring.shape[:2], -1, np.int64)
    idx[kr] = np.arange(len(kr) * seg).reshape(len(kr), seg)
    tris, owner = [], []
    j = np.arange(seg)
    j1 = (j + 1) % seg
    for a, b in zip(kr[:-1], kr[1:]):
        if b != a + 1:
            continue
        tris.append(np.stack([idx[a, j], idx[b, j], idx[a, j1]], 1))
        tris.append(np.stack([idx[a, j1], idx[b, j], idx[b, j1]], 1))
        owner.append(np.full(2 * seg, band_owner[a]))
    nv = len(kr) * seg
    # caps: a flat fan at an open end ring; where the end rings collapsed to a point (an
    # evergreen's apex), a cone to the first of them.  Windings as the quads' (outward or
    # all inward; the signed volume below decides)
    first, last = kr[0], kr[-1]
    extra = [cen[first - 1] if first > 0 else cen[first],
             cen[last + 1] if last < len(ring) - 1 else cen[last]]
    tris.append(np.stack([np.full(seg, nv), idx[first, j], idx[first, j1]], 1))
    owner.append(np.full(seg, band_owner[0]))
    tris.append(np.stack([np.full(seg, nv + 1), idx[last, j1], idx[last, j]], 1))
    owner.append(np.full(seg, band_owner[-1]))
    v = np.concatenate([ring[kr].reshape(-1, 3), np.array(extra)])
    t = np.concatenate(tris)
    tri = v[t]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        t = t[:, ::-1]
    return v, t, np.concatenate(owner)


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
    for k, r in enumerate(recs):
        ids = _ring_ids(r)
        v, t, _ = _tube_mesh(positions[ids], np.full(len(ids) - 1, k))
        out.append((v, t, ids))
    return out


def closed_chains(positions, recs):
    """One closed tube per chain of continuations (a logical branch), bands owned by segment.

    A continuation's first ring is its parent's last: two capped tubes would only touch
    there (a union leaves them two shells), so a chain's rings are joined into one tube
    (the shared ring once); a continuation with another ring count or not starting on its
    parent's last ring starts a tube of its own.

    Returns
    -------
    list of (verts (v, 3), tris (t, 3), owner (t,) segment of each triangle, segments)
    """
    nxt = {}
    for k, r in enumerate(recs):
        if r["kind"] == "continuation" and r["parent"] >= 0:
            nxt.setdefault(r["parent"], k)
    joined_to = {}
    out = []
    for k, r in enumerate(recs):
        if k in joined_to:
            continue
        rings, owner, segs = [positions[_ring_ids(r)]], [np.full(r["sections"], k)], [k]
        cur = k
        while cur in nxt:
            c = nxt[cur]
            ring_c = positions[_ring_ids(recs[c])]
            last = rings[-1][-1]
            if ring_c.shape[1] != last.shape[0] or \
                    np.abs(ring_c[0] - last).max() > 1e-6 * max(float(np.ptp(last)), 1e-9):
                break
            rings.append(ring_c[1:])
            owner.append(np.full(len(ring_c) - 1, c))
            segs.append(c)
            joined_to[c] = k
            cur = c
        v, t, o = _tube_mesh(np.concatenate(rings), np.concatenate(owner))
        out.append((v, t, o, segs))
    return out


#: Ways of welding a corpus tree (:func:`weld`).
MODES = ("joined", "union")


def _manifolds(tubes):
    """One manifold3d ``Manifold`` per closed tube ``(verts, tris, ...)``, and each tube's
    first face id."""
    import manifold3d as m3

    mans, off = [], [0]
    for v, t, *_ in tubes:
        # a face id per input triangle: the union keeps them (and, unlike as_original(),
        # does not merge coplanar triangles, which would drop a straight tube's rings)
        mans.append(m3.Manifold(m3.Mesh(vert_properties=v.astype(np.float32),
                                        tri_verts=t.astype(np.uint32),
                                        face_id=(off[-1] + np.arange(len(t))).astype(np.uint32))))
        off.append(off[-1] + len(t))
    return mans, np.asarray(off, np.int64)


def _union_all(mans, off):
    """The boolean union of every tube: ``(verts (v, 3), tris (t, 3), face_tube (t,))``."""
    import manifold3d as m3

    mesh = m3.Manifold.batch_boolean(mans, m3.OpType.Add).to_mesh()
    wv = np.asarray(mesh.vert_properties, np.float64)[:, :3]
    wt = np.asarray(mesh.tri_verts, np.int64)
    return wv, wt, np.searchsorted(off, np.asarray(mesh.face_id, np.int64), side="right") - 1


def _union_joined(positions, recs):
    """Each chain's surface outside its parent's and its children's chains only.

    Chain ``i``'s triangles are those of ``C_i`` in the union of ``C_i`` with its relatives
    (the chain its head leaves, the chains leaving it); the pieces share the vertices of the
    curves where relatives meet (the same edge-face intersections in both unions, float32:
    merged where equal).

    Returns
    -------
    verts (v, 3), tris (t, 3), face_tube (t,) segment of each triangle
    """
    chains = closed_chains(positions, recs)
    chain_of = np.empty(len(recs), np.int64)
    for i, (_, _, _, segs) in enumerate(chains):
        chain_of[segs] = i
    rel = [set() for _ in chains]
    for k, r in enumerate(recs):
        if r["parent"] >= 0 and chain_of[r["parent"]] != chain_of[k]:
            rel[chain_of[k]].add(int(chain_of[r["parent"]]))
            rel[chain_of[r["parent"]]].add(int(chain_of[k]))
    mans, off = _manifolds([c[:2] for c in chains])
    return join_relatives(mans, off, rel, np.concatenate([c[2] for c in chains]))


def join_relatives(mans, off, rel, face_owner):
    """Each manifold's surface outside its relatives only, the pieces merged where they meet.

    Parameters
    ----------
    mans : list of manifold3d.Manifold
        From :func:`_manifolds`.
    off : (n + 1,) int
        Each manifold's first face id (:func:`_manifolds`).
    rel : list of set of int
        The manifolds each one is unioned with (its parent's and its children's).
    face_owner : (off[-1],) int
        The owner recorded for each input face id.

    Returns
    -------
    verts (v, 3) float64, tris (t, 3) int, owner (t,) of each triangle
    """
    import manifold3d as m3

    verts, tris, owner, nv = [], [], [], 0
    for i, man in enumerate(mans):
        others = sorted(rel[i])
        m = m3.Manifold.batch_boolean([man] + [mans[r] for r in others], m3.OpType.Add) \
            if others else man
        mesh = m.to_mesh()
        vv = np.asarray(mesh.vert_properties, np.float32)[:, :3]
        fid = np.asarray(mesh.face_id, np.int64)
        mine = (fid >= off[i]) & (fid < off[i + 1])
        tt = np.asarray(mesh.tri_verts, np.int64)[mine]
        used = np.unique(tt)
        remap = np.full(len(vv), -1, np.int64)
        remap[used] = np.arange(len(used))
        verts.append(vv[used])
        tris.append(remap[tt] + nv)
        owner.append(face_owner[fid[mine]])
        nv += len(used)
    v = np.concatenate(verts)
    # one vertex per float32 position (first occurrence order)
    _, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return (v[first[order]].astype(np.float64), rank[inv.ravel()][np.concatenate(tris)],
            np.concatenate(owner))


def weld(obj, truth, outdir, mode: str = "joined") -> WeldedTree:
    """Write the welded version of one corpus tree (OBJ + truth npz) into ``outdir``.

    ``mode``: ``"joined"`` welds each tube to its parent and children only (unrelated tubes
    that cross pass through each other, as a Skin modifier's do); ``"union"`` is the union of
    all tubes (as a remesh: crossing branches glued, see the module docstring).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    obj, truth, outdir = Path(obj), Path(truth), Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = json.loads(truth.read_text())
    recs = data["branches"]
    pos, leaves_block = _obj_blocks(obj)
    tubes = closed_tubes(pos, recs)
    if mode == "union":
        wv, wt, face_branch = _union_all(*_manifolds(tubes))
    else:
        wv, wt, face_branch = _union_joined(pos, recs)
    # drop degenerate and duplicate triangles as the loader would (vegbake/io/mesh.py; the
    # OBJ's 9 significant digits hold manifold's float32 positions exactly), keep the order
    from vegbake.io.mesh import DEGENERATE_RTOL

    tri = wv[wt]
    e1, e2, e3 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], tri[:, 2] - tri[:, 1]
    cross = np.linalg.norm(np.cross(e1, e2), axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (e1, e2, e3)]), axis=0)
    ok = (cross > DEGENERATE_RTOL * longest) & \
        (wt[:, 0] != wt[:, 1]) & (wt[:, 1] != wt[:, 2]) & (wt[:, 0] != wt[:, 2])
    srt = np.sort(wt, axis=1)
    _, first = np.unique(srt, axis=0, return_index=True)
    uniq = np.zeros(len(wt), bool)
    uniq[first] = True
    ok &= uniq
    wt, face_branch = wt[ok], face_branch[ok]
    used = np.unique(wt)
    remap = np.full(len(wv), -1, np.int64)
    remap[used] = np.arange(len(used))
    wv, wt = wv[used], remap[wt]
    name = obj.stem + ("_welded" if mode == "union" else "_joined")
    out_obj = outdir / f"{name}.obj"
    n_old = len(pos)
    how = "of the tubes" if mode == "union" else "of each tube with its parent and children"
    lines = [f"# welded (manifold3d boolean union {how}) from {obj.name}", "o trunk"]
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
                        meta=json.dumps({"preset": data["preset"], "seed": data["seed"],
                                         "mode": mode}))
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


def welded_hierarchy(corpus, name: str, outdir):
    """The ez-tree corpus tree ``name`` welded (:func:`weld`), loaded and segmented at the
    default options: ``(tree, truth, ctx)``, the truth carried over to the tree's numbering."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.pipeline import Context

    e = next(x for x in corpus if x.name == name)
    w = weld(e.obj, e.truth, outdir)
    ctx = Context(verbosity=0)
    tree = hierarchy(load_tree(w.obj, LoadOptions(), ctx), HierarchyOptions(), ctx)
    return tree, load_truth(w, tree), ctx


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
