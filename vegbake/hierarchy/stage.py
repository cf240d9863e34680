"""The segment + hierarchy stage: ``hierarchy(tree, options, ctx) -> tree``."""

from __future__ import annotations

import numpy as np

from ..errors import InvalidMeshError
from ..tree import Branches, Tree
from .parents import HierarchyOptions, order_and_link
from .segment import components, edge_graph, weld
from .forks import cut_folds, fold_rings, split_pinches
from .skeleton import ring_polylines, skeletonize
from .welded import blend_lengths, refine_cuts, split_welded
from .welded_islands import absorb_islands
from .welded_siblings import side_of_sibling
from .welded_skeleton import (orient_cut_pieces, parent_arc_lengths, piece_skeletons,
                              root_on_parent_axis, start_past_cut)

__all__ = ["hierarchy", "HierarchyOptions", "SINGLE_SEGMENT_FACES"]

#: A trunk this large that is a single segment was probably exported welded: warn.
SINGLE_SEGMENT_FACES = 2000


def hierarchy(tree: Tree, options: HierarchyOptions, ctx) -> Tree:
    """Segment the trunk into branches and link them into a hierarchy.

    Parameters
    ----------
    tree : Tree
        With ``trunk`` loaded.
    options : HierarchyOptions
    ctx : vegbake.pipeline.Context

    Returns
    -------
    Tree
        With ``branches`` set.
    """
    trunk = tree.trunk
    pos = trunk.positions
    if len(trunk.faces) == 0:
        raise InvalidMeshError("the trunk has no faces", stage="segment", path=tree.source,
                               fix="check the --trunk object")
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    size = float(np.linalg.norm(hi - lo)) or 1.0
    ctx.step("hierarchy", 0, 4)  # a live bar with ETA over weld, components, skeleton, links
    wid = weld(pos, options.weld_tolerance * size)
    ctx.step("hierarchy", 1, 4)
    wid, n_w, first, pos_w, faces_w, n_comp, comp, comp_w, graph, ring, forks = \
        _segment_cut_forks(pos, trunk.faces, wid)
    if forks:
        ctx.log("segment", f"{forks} fused fork(s) cut apart", level=2)
    ctx.counts["forks_cut"] = forks
    ctx.step("hierarchy", 2, 4)
    tube = np.zeros(n_comp, bool) if ring is None else ring[0]
    # welded trunks: branching components are cut into branch pieces (hierarchy/welded.py)
    split = split_welded(pos_w, comp_w, graph, faces_w, n_comp, tube)
    cut_dist = None
    if split is not None:
        n_cut = split.n_comp - n_comp + split.n_split
        ctx.log("segment", f"{split.n_split} welded component(s) cut into {n_cut} branches",
                level=2)
        comp_w, n_comp, graph, faces_w = split.comp_w, split.n_comp, split.graph, split.faces_w
        ctx.counts["welded_splits"] = split.n_split
    ctx.log("segment", f"{n_comp} branches ({len(pos) - n_w} seam vertices welded)", level=2)
    if n_comp == 1 and len(trunk.faces) >= SINGLE_SEGMENT_FACES:
        ctx.warn("segment", f"the trunk of {tree.source} is one connected segment in which no "
                            "junction was found (a welded trunk is cut where its level sets split, "
                            "docs/pipeline.md), so the whole tree sways as one branch; if it has "
                            "branches, check that they leave the trunk as tubes")
    if split is None:
        sk = skeletonize(pos_w, comp_w, graph, faces_w, n_comp, ring=ring)
    else:
        # welded pieces: level-set skeletons; the cuts moved down to where each child leaves
        # its parent's tube, then the skeletons again (hierarchy/welded*.py)
        sk = piece_skeletons(pos_w, comp_w, graph, faces_w, n_comp, ring, split)
        split = refine_cuts(pos_w, split, orient_cut_pieces(sk, split))
        comp_w, n_comp, graph, faces_w = split.comp_w, split.n_comp, split.graph, split.faces_w
        comp = comp_w[wid]
        cut_dist = split.cut_dist[wid]
        sk = piece_skeletons(pos_w, comp_w, graph, faces_w, n_comp, ring, split)
        sk = root_on_parent_axis(start_past_cut(orient_cut_pieces(sk, split), split), split)
        # islands inside another piece's capsule are part of its surface (welded_islands.py)
        sk, split, n_isl = absorb_islands(pos_w, sk, split)
        if n_isl:
            ctx.log("segment", f"{n_isl} island(s) inside another branch joined it", level=2)
            comp_w, n_comp = split.comp_w, split.n_comp
            comp, cut_dist = comp_w[wid], split.cut_dist[wid]
        ctx.counts["islands_absorbed"] = n_isl
        split = side_of_sibling(sk, split)
    ctx.step("hierarchy", 3, 4)
    link = order_and_link(sk, float(lo[1]), size, options,
                          forced=None if split is None else split.cut_parent)
    ctx.step("hierarchy", 4, 4)
    if link["orphans"]:
        ctx.warn("hierarchy", "twig touches no other branch; attached to the nearest (it sways "
                 "with that branch; if that is wrong, export the twig so its base sits inside "
                 "its parent, or check that a missing parent is in the --trunk object)",
                 link["orphans"])
    rank = link["rank"]
    vb = rank[comp]
    length = link["length"]
    flip = link["flip"]
    s_w = sk.s
    s = s_w[wid]
    s = np.where(flip[vb], length[vb] - s, s)
    pts = link["points"]
    count = link["count"]
    rows = np.arange(len(pts))
    base = pts[:, 0]
    tip = pts[rows, count - 1]
    axis = tip - base
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-12)[:, None]
    branches = Branches(
        vertex_branch=vb.astype(np.int64), base=base, tip=tip, axis=axis, length=length,
        radius=link["radius"], radius_tip=link["radius_tip"], parent=link["parent"].astype(np.int64),
        level=link["level"].astype(np.int64), continuation=link["continuation"],
        attach_s=link["attach_s"], vertex_s=np.clip(s, 0.0, None), skeleton=pts,
        skeleton_s=link["cum"], orphans=link["orphans"], skeleton_r=link["point_radius"],
        orphan=link["orphan"], ambiguous=link["ambiguous"], alternative=link["alternative"],
        weld_dist=cut_dist, weld_parent_s=None if cut_dist is None else parent_arc_lengths(
            pos, vb, link["parent"], pts, link["cum"], count, link["attach_s"],
            link["radius"], cut_dist,
            blend_lengths(link["radius"], length, vb, np.clip(s, 0.0, None), cut_dist)))
    ctx.counts["branches"] = branches.n_branches
    ctx.counts["levels"] = branches.n_levels
    ctx.counts["roots"] = int((branches.parent < 0).sum())
    ctx.counts["stems"] = ctx.counts["roots"]  # every root is a stem at the base (parents.py)
    ctx.counts["continuations"] = int(branches.continuation.sum())
    ctx.counts["orphans"] = int(link["orphans"])
    ctx.counts["ambiguous_parents"] = int(link["ambiguous"].sum())
    ctx.log("hierarchy", f"{branches.n_branches} branches, {branches.n_levels} levels, "
                         f"{ctx.counts['roots']} stem(s), {ctx.counts['continuations']} continuations")
    uncertain = dict(tree.meta.get("uncertain") or {})
    alternative, ambiguous, orphan = link["alternative"], link["ambiguous"], link["orphan"]
    uncertain["ambiguous_parents"] = [
        {"branch": int(b), "parent": int(branches.parent[b]),
         "alternative": int(alternative[b]), "at": [float(x) for x in base[b]]}
        for b in np.nonzero(ambiguous)[0]]
    uncertain["orphans"] = [
        {"branch": int(b), "parent": int(branches.parent[b]), "at": [float(x) for x in base[b]]}
        for b in np.nonzero(orphan)[0]]
    for e in uncertain["ambiguous_parents"]:
        ctx.log("hierarchy", f"ambiguous parent: branch {e['branch']} at {_xyz(e['at'])} hangs from "
                             f"{e['parent']}; {e['alternative']} fits almost as well", level=2)
    for e in uncertain["orphans"]:
        ctx.log("hierarchy", f"orphan: branch {e['branch']} at {_xyz(e['at'])} touches no other "
                             f"branch; attached to the nearest, {e['parent']}", level=2)
    return tree.replace(branches=branches, meta={**tree.meta, "uncertain": uncertain})


#: Passes of the fork cut (each cuts one fold per component: a V of V's needs more).
FORK_PASSES = 8


def _segment_cut_forks(pos, faces, wid):
    """Components of the welded trunk, with every fused fork cut apart (:mod:`.forks`).

    Returns
    -------
    tuple
        ``wid`` (n,), ``n_w``, ``first`` (w,) an input vertex of each welded one, ``pos_w``
        (w, 3), ``faces_w`` (m, 3), ``n_comp``, ``comp`` (n,), ``comp_w`` (w,), ``graph``,
        ``ring`` (:func:`skeleton.ring_polylines` of the final components) and ``forks`` (the
        number of fold rings cut).
    """
    forks = 0
    wid = split_pinches(wid, faces)
    for _ in range(FORK_PASSES + 1):
        n_w = int(wid.max()) + 1
        first = np.full(n_w, -1, np.int64)
        first[wid[::-1]] = np.arange(len(wid))[::-1]
        pos_w = pos[first]
        faces_w = wid[faces]
        n_comp, comp = components(wid, faces)
        comp_w = comp[first]
        graph = edge_graph(wid, faces, pos)
        ring = ring_polylines(pos_w, comp_w, graph, faces_w, n_comp)
        fc, fi, level = fold_rings(pos_w, comp_w, graph, faces_w, n_comp, ring=ring)
        if not len(fc) or forks >= FORK_PASSES * n_comp:
            break
        cut = cut_folds(wid, faces, comp_w, fc, fi, level)
        if cut is wid:
            break
        forks += len(np.unique(fc))
        wid = cut
    return wid, n_w, first, pos_w, faces_w, n_comp, comp, comp_w, graph, ring, forks


def _xyz(p):
    return "(" + ", ".join(f"{x:.3f}" for x in p) + ")"
