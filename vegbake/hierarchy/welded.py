"""Welded trunks: cut one connected trunk surface into branch pieces at its junctions.

A Skin modifier, MTree, web generators, a boolean union or a remesh give a tree as ONE
connected surface.  Such a component is cut into branches by **ring tracking along the
surface** (a sampled Reeb graph of the geodesic distance from the tree's base):

1. ``f`` = geodesic distance (Dijkstra on the welded edge graph) from the component's lowest
   vertex.
2. Level sets ``f = k h`` (``h`` = :data:`LEVEL_STEP` times the median edge length): the level set
   crosses every edge whose ends lie on both sides; two crossed edges of one triangle belong
   to the same loop, so the loops of *all* levels are the connected components of one graph
   of (edge, level) nodes (any edge length works: a long edge is crossed by many levels).
3. Each loop's parent is the loop one level below that its edges' lower ends reach (through
   the Dijkstra predecessors).  The loops form a tree; a loop with several child loops is a
   junction (the level set splits where a branch leaves).
4. Arms shorter than ``PRUNE`` times their radius beyond the split are bumps of the surface,
   not branches.  At a junction, of the arms at least ``MAIN_RATIO`` as thick as the
   thickest (mean loop radius over their first loops), the one most aligned with the way the
   parent came (loop centres over a few parent radii) carries on the parent's branch and every other arm starts a
   branch of its own; when the two best arms are about as thick (``FORK_RATIO``) and as
   aligned (``FORK_ALIGN``) as each other (a dichotomous fork), every arm does.
5. Every vertex joins the loop its descent path crosses first (so every vertex belongs to
   exactly one branch), then the edges between branches are removed: each piece is a
   component of its own, which the existing skeleton and hierarchy stages link.

The cut runs where the level set separates, on the upper side of the junction's crotch; the
child's underside below that saddle starts on the parent's side.  The wind stage blends the
weights across every cut (:data:`BLEND_RADII`), so that the welded surface moves as one: a
child vertex near its cut takes the parent's weights at its projection on the parent
skeleton, eased into its own over a band (docs/pipeline.md, "Welded trunks").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

__all__ = ["WeldSplit", "split_welded", "refine_cuts", "PRUNE", "FORK_RATIO",
           "BLEND_RADII"]

#: Spacing of the level sets, in median edge lengths of the welded components.
LEVEL_STEP = 0.2
#: An arm must reach this many of its radii beyond the split to be a branch.
PRUNE = 2.0
#: Arms at least this thick relative to the thickest may carry the parent on.
MAIN_RATIO = 0.7
#: Second-thickest arm over the thickest at or above which a junction is a fork.
FORK_RATIO = 0.9
#: ... and whose alignment with the parent (cosine) differs by at most this.
FORK_ALIGN = 0.05
#: Width of the weight blend past a cut, in the child's base radii (wind stage).
BLEND_RADII = 4.0
#: Directions in and out of a junction are measured over this many of the loop's radii ...
_DIR_RADII = 4.0
#: ... and at most this many levels.
_MAX_DIR_LOOPS = 48
#: Loops over which an arm's radius is averaged.
_ARM_LOOPS = 6


@dataclass(frozen=True, eq=False)
class WeldSplit:
    """Pieces of the welded components.

    Attributes
    ----------
    comp_w : (w,) int64
        Piece of each welded vertex (unsplit components keep one piece).
    n_comp : int
    graph : (w, w) sparse
        The edge graph without the edges between pieces.
    faces_w : (m', 3) int64
        Faces inside one piece.
    cut_parent : (n_comp,) int64
        Piece that each piece was cut from (-1: not cut, a stem or an unsplit component).
    cut_dist : (w,) float64
        Geodesic distance of each vertex from its piece's cut (inf: no cut).
    welded : (n_comp,) bool
        Pieces of a split component (their skeletons are never ring tubes: a piece's cut is
        not one of the generator's rings).
    cut_centre : (n_comp, 3) float64
        Centroid of each cut piece's vertices on its cut (NaN where none).
    n_split : int
        Components that were split.
    """

    comp_w: np.ndarray
    n_comp: int
    graph: sparse.csr_matrix
    faces_w: np.ndarray
    cut_parent: np.ndarray
    cut_dist: np.ndarray
    welded: np.ndarray
    cut_centre: np.ndarray
    n_split: int
    full_graph: sparse.csr_matrix = None
    all_faces: np.ndarray = None
    levels: dict = None


def _levels_graph(f, h, edges, faces_w):
    """Loops of all level sets ``f = k h`` (k >= 1) at once.

    Returns
    -------
    node_edge, node_level : (q,) int64
        Crossed edge and level of each node.
    loop : (q,) int64
        Loop of each node.
    n_loops : int
    node_of : callable (edge, level) -> node
    """
    a, b = edges[:, 0], edges[:, 1]
    lo = np.minimum(f[a], f[b])
    hi = np.maximum(f[a], f[b])
    ka = np.floor(lo / h).astype(np.int64)
    kb = np.floor(hi / h).astype(np.int64)
    ncross = kb - ka
    start = np.cumsum(ncross) - ncross
    q = int(ncross.sum())
    node_edge = np.repeat(np.arange(len(edges)), ncross)
    node_level = np.arange(q) - start[node_edge] + ka[node_edge] + 1
    w = int(f.shape[0])
    key_sorted = np.minimum(a, b) * w + np.maximum(a, b)

    def edge_id(u, v):
        return np.searchsorted(key_sorted, np.minimum(u, v) * w + np.maximum(u, v))

    def node_of(e, k):
        return start[e] + (k - ka[e] - 1)

    # faces: corners sorted by f; level k crosses (0,2) with (0,1) or (1,2)
    fo = np.take_along_axis(faces_w, np.argsort(f[faces_w], axis=1, kind="stable"), axis=1)
    e02 = edge_id(fo[:, 0], fo[:, 2])
    e01 = edge_id(fo[:, 0], fo[:, 1])
    e12 = edge_id(fo[:, 1], fo[:, 2])
    rows, cols = [], []
    for e_side, e_low, e_high in ((e01, fo[:, 0], fo[:, 1]), (e12, fo[:, 1], fo[:, 2])):
        k0 = np.floor(f[e_low] / h).astype(np.int64)
        k1 = np.floor(f[e_high] / h).astype(np.int64)
        n = k1 - k0
        fi = np.repeat(np.arange(len(fo)), n)
        kk = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + np.repeat(k0, n) + 1
        rows.append(node_of(e02[fi], kk))
        cols.append(node_of(e_side[fi], kk))
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    g = sparse.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(q, q))
    n_loops, loop = csgraph.connected_components(g, directed=False)
    return node_edge, node_level, loop.astype(np.int64), int(n_loops), node_of, ka


def _subtree_max(value, parent):
    """Max of ``value`` over each node's subtree (itself and all descendants), by doubling.

    After step ``k`` a node holds the max over its descendants fewer than ``2^k`` levels down:
    each step hands every node's value to its ``2^k``-th ancestor, which then doubles.
    """
    out = value.copy()
    anc = parent.copy()
    for _ in range(64):
        ok = np.nonzero(anc >= 0)[0]
        if not len(ok):
            break
        nxt = out.copy()
        np.maximum.at(nxt, anc[ok], out[ok])
        out = nxt
        anc = np.where(anc >= 0, anc[np.maximum(anc, 0)], -1)
    return out


def _pointer_jump(ptr):
    for _ in range(64):
        nxt = ptr[ptr]
        if np.array_equal(nxt, ptr):
            break
        ptr = nxt
    return ptr


def split_welded(positions_w, comp_w, graph, faces_w, n_comp, is_tube):
    """Cut every branching non-tube component into branch pieces (module docstring).

    Parameters
    ----------
    positions_w : (w, 3) float
    comp_w : (w,) int
    graph : (w, w) sparse
        Welded edge graph weighted by length.
    faces_w : (m, 3) int
    n_comp : int
    is_tube : (n_comp,) bool
        Components that are tubes of rings (never split).

    Returns
    -------
    WeldSplit or None
        None when no component branches (the input is then used as it is).
    """
    cand = ~np.asarray(is_tube, bool)
    if not cand.any():
        return None
    w = len(positions_w)
    fw = faces_w[cand[comp_w[faces_w[:, 0]]]]
    fw = fw[(fw[:, 0] != fw[:, 1]) & (fw[:, 1] != fw[:, 2]) & (fw[:, 0] != fw[:, 2])]
    if not len(fw):
        return None
    # 1. geodesic distance from each candidate's lowest vertex
    vc = np.nonzero(cand[comp_w])[0]
    order = np.lexsort((positions_w[vc, 1], comp_w[vc]))
    firsts = np.r_[0, np.nonzero(np.diff(comp_w[vc][order]))[0] + 1]
    src = vc[order][firsts]
    f, pred, _ = csgraph.dijkstra(graph, directed=False, indices=src, min_only=True,
                                  return_predecessors=True)
    f = np.where(np.isfinite(f), f, 0.0)
    # 2. level sets: edges of the candidate faces, unique, sorted by key
    e = np.concatenate([fw[:, [0, 1]], fw[:, [1, 2]], fw[:, [2, 0]]])
    e = np.sort(e, axis=1)
    key = np.unique(e[:, 0] * w + e[:, 1])
    edges = np.stack([key // w, key % w], axis=1)
    elen = np.linalg.norm(positions_w[edges[:, 0]] - positions_w[edges[:, 1]], axis=1)
    h = LEVEL_STEP * float(np.median(elen))
    if h <= 0:
        return None
    node_edge, node_level, loop, n_loops, node_of, ka = _levels_graph(f, h, edges, fw)
    if n_loops == 0:
        return None
    # each vertex's anchor: the node where its descent path crosses its own level
    kv = np.floor(f / h).astype(np.int64)
    pv = np.where(pred >= 0, pred, np.arange(w))
    crossed = (kv > kv[pv]) & (pred >= 0)
    ptr = _pointer_jump(np.where(crossed, np.arange(w), pv))
    # loops: 0..n_loops-1; one base loop per candidate component: n_loops + comp rank
    base_of_comp = np.full(n_comp, -1, np.int64)
    base_of_comp[np.nonzero(cand)[0]] = n_loops + np.arange(int(cand.sum()))
    n_all = n_loops + int(cand.sum())
    esearch = edges[:, 0] * w + edges[:, 1]

    def anchor_loop(v):
        p = ptr[v]
        has = (kv[v] >= 1) & (pred[p] >= 0) & (kv[p] > kv[np.maximum(pred[p], 0)])
        u = np.maximum(pred[p], 0)
        eid = np.searchsorted(esearch, np.minimum(u, p) * w + np.maximum(u, p))
        eid = np.minimum(eid, len(edges) - 1)
        ok = has & (esearch[eid] == np.minimum(u, p) * w + np.maximum(u, p))
        nd = node_of(eid, np.maximum(kv[v], 1))
        nd = np.clip(nd, 0, len(loop) - 1)
        return np.where(ok, loop[nd], base_of_comp[comp_w[v]])

    # 3. parent loop of every loop: through the lower ends of its crossed edges
    le = edges[node_edge]
    low = np.where(f[le[:, 0]] <= f[le[:, 1]], le[:, 0], le[:, 1])
    lvl = node_level
    below_in_edge = lvl - 1 > ka[node_edge]                  # the edge crosses level k-1 too
    cand_par = np.where(below_in_edge, loop[np.clip(node_of(node_edge, lvl - 1), 0, len(loop) - 1)],
                        -1)
    need = ~below_in_edge
    cand_par[need] = anchor_loop(low[need])
    # a level-1 loop's parent is the base loop (anchor_loop gives it for kv == 0)
    pair = np.unique(loop * n_all + cand_par, return_counts=True)
    pl, pc = pair[0] // n_all, pair[0] % n_all
    cnt = pair[1]
    o = np.lexsort((-cnt, pl))
    firstp = np.r_[0, np.nonzero(np.diff(pl[o]))[0] + 1]
    loop_parent = np.full(n_all, -1, np.int64)
    loop_parent[pl[o][firstp]] = pc[o][firstp]
    loop_parent[loop_parent == np.arange(n_all)] = -1
    loop_level = np.zeros(n_all, np.int64)
    np.maximum.at(loop_level, loop, node_level)
    # geometry of each loop: crossing points
    fa, fb = f[le[:, 0]], f[le[:, 1]]
    c = lvl * h
    tt = np.clip((c - fa) / np.where(fb != fa, fb - fa, 1.0), 0.0, 1.0)
    xp = positions_w[le[:, 0]] + tt[:, None] * (positions_w[le[:, 1]] - positions_w[le[:, 0]])
    ncnt = np.maximum(np.bincount(loop, minlength=n_all), 1)
    cen = np.stack([np.bincount(loop, weights=xp[:, i], minlength=n_all) for i in range(3)],
                   axis=-1) / ncnt[:, None]
    rad = np.bincount(loop, weights=np.linalg.norm(xp - cen[loop], axis=1),
                      minlength=n_all) / ncnt
    # 4. subtree extent (highest level below each loop) and arm radius
    kids = np.bincount(np.maximum(loop_parent, 0), weights=(loop_parent >= 0).astype(float),
                       minlength=n_all).astype(np.int64)
    top = _subtree_max(loop_level, loop_parent)
    only = np.full(n_all, -1, np.int64)                         # the single child, if one
    single = loop_parent >= 0
    single &= kids[np.maximum(loop_parent, 0)] == 1
    only[loop_parent[single]] = np.nonzero(single)[0]
    acc, num, cur = rad.copy(), np.ones(n_all), only.copy()
    for _ in range(_ARM_LOOPS - 1):
        ok = cur >= 0
        acc[ok] += rad[cur[ok]]
        num[ok] += 1
        cur = np.where(ok, only[np.maximum(cur, 0)], -1)
    arm_r = acc / num
    # directions over a few parent radii: an arm's way on follows, at later junctions, the
    # child with the highest subtree; the way in follows the parents back
    heavy = np.full(n_all, -1, np.int64)
    hc = np.nonzero(loop_parent >= 0)[0]
    o = np.lexsort((-top[hc], loop_parent[hc]))
    hc = hc[o]
    fh = np.r_[True, loop_parent[hc][1:] != loop_parent[hc][:-1]] if len(hc) else hc
    heavy[loop_parent[hc][fh]] = hc[fh]
    steps = np.clip(np.ceil(_DIR_RADII * rad / h), _ARM_LOOPS, _MAX_DIR_LOOPS).astype(np.int64)
    fwd = np.arange(n_all)
    back = np.arange(n_all)
    for i in range(int(steps.max())):
        go = i < steps
        nf = heavy[fwd]
        fwd = np.where(go & (nf >= 0), nf, fwd)
        nb = loop_parent[back]
        back = np.where(go & (nb >= 0), nb, back)
    arm_dir = cen[fwd] - cen
    arm_dir /= np.maximum(np.linalg.norm(arm_dir, axis=1), 1e-30)[:, None]
    in_dir = cen - cen[back]
    in_dir /= np.maximum(np.linalg.norm(in_dir, axis=1), 1e-30)[:, None]
    extent = (top - loop_level + 1) * h
    real = extent >= PRUNE * np.maximum(arm_r, h)
    # 5. branches, top-down: a loop keeps its parent's branch unless it starts an arm
    branch = np.full(n_all, -1, np.int64)
    roots = loop_parent < 0
    branch[roots] = np.arange(int(roots.sum()))
    n_branch = int(roots.sum())
    # siblings: per parent, the real children and the thickest of them
    par = loop_parent
    is_real_child = (par >= 0) & real
    n_real = np.bincount(np.maximum(par, 0), weights=is_real_child.astype(float),
                         minlength=n_all).astype(np.int64)
    # the arm that carries the parent on is the one most aligned with the way the parent came
    # (generators' leaders are often thinner than the limbs leaving them)
    align = np.einsum("ij,ij->i", arm_dir, in_dir[np.maximum(par, 0)])
    thick = np.zeros(n_all)
    np.maximum.at(thick, np.maximum(par[is_real_child], 0), arm_r[is_real_child])
    # among the arms about as thick as the thickest (a side branch is thinner than the
    # parent it leaves), the most aligned carries on
    cand_main = is_real_child & (arm_r >= MAIN_RATIO * thick[np.maximum(par, 0)])
    score = np.where(cand_main, align, np.where(is_real_child, -2.0 + arm_r / np.maximum(
        thick[np.maximum(par, 0)], 1e-30), -np.inf))
    o = np.lexsort((-score, np.maximum(par, 0)))
    o = o[is_real_child[o]]
    firsts = np.r_[0, np.nonzero(np.diff(par[o]))[0] + 1] if len(o) else np.zeros(0, np.int64)
    main = np.full(n_all, -1, np.int64)
    second = np.full(n_all, -1, np.int64)
    if len(o):
        main[par[o][firsts]] = o[firsts]
        nxt = firsts + 1
        okn = (nxt < len(o))
        okn[okn] &= par[o][np.minimum(nxt[okn], len(o) - 1)] == par[o][firsts[okn]]
        second[par[o][firsts[okn]]] = o[nxt[okn]]
    # a fork: the two best arms about as thick and as aligned as each other
    m_, s_ = np.maximum(main, 0), np.maximum(second, 0)
    ratio = np.minimum(arm_r[m_], arm_r[s_]) / np.maximum(np.maximum(arm_r[m_], arm_r[s_]), 1e-30)
    fork = (n_real >= 2) & (second >= 0) & (ratio >= FORK_RATIO) & \
        (align[m_] - align[s_] <= FORK_ALIGN)
    starts = is_real_child & (n_real[np.maximum(par, 0)] >= 2) & \
        ((main[np.maximum(par, 0)] != np.arange(n_all)) | fork[np.maximum(par, 0)])
    new_id = np.full(n_all, -1, np.int64)
    new_id[starts] = n_branch + np.arange(int(starts.sum()))
    n_branch += int(starts.sum())
    # each loop: the branch of its nearest ancestor-or-self that starts one (or is a root)
    head = np.where(starts | roots, np.arange(n_all), par)
    head = _pointer_jump(head)
    branch = np.where(starts[head], new_id[head], branch[head])
    # branch of each branch's parent (where it was cut from)
    bpar = np.full(n_branch, -1, np.int64)
    sl = np.nonzero(starts)[0]
    bpar[new_id[sl]] = branch[par[sl]]
    # vertices
    vbranch_c = branch[anchor_loop(vc)]
    # the components that split: more than one branch
    comp_of_branch = np.full(n_branch, -1, np.int64)
    comp_of_branch[vbranch_c] = comp_w[vc]
    nb_comp = np.bincount(comp_of_branch[comp_of_branch >= 0], minlength=n_comp)
    split = nb_comp >= 2
    if not split.any():
        return None
    # new piece numbering: unsplit components keep one piece; split ones get their branches,
    # in order of each component, then branch id (stable)
    vb_all = np.full(w, -1, np.int64)
    vb_all[vc] = vbranch_c
    key = np.where(split[comp_w], comp_w * (n_branch + 1) + vb_all + 1, comp_w * (n_branch + 1))
    _, first_idx, inv = np.unique(key, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first_idx, kind="stable"), kind="stable")
    new_comp = rank[inv].astype(np.int64)
    n_new = int(new_comp.max()) + 1
    # parent piece of each piece
    piece_of_branch = np.full(n_branch, -1, np.int64)
    piece_of_branch[vb_all[vc]] = new_comp[vc]
    cut_parent = np.full(n_new, -1, np.int64)
    has_bp = (bpar >= 0) & (piece_of_branch >= 0)
    bp = np.nonzero(has_bp)[0]
    okp = piece_of_branch[bpar[bp]] >= 0
    cut_parent[piece_of_branch[bp[okp]]] = piece_of_branch[bpar[bp[okp]]]
    welded_piece = np.zeros(n_new, bool)
    welded_piece[new_comp[split[comp_w]]] = True
    del vbranch_c
    levels = {"node_ends": le, "node_level": node_level, "node_x": xp, "f": f, "h": h}
    return _finish(positions_w, graph, faces_w, new_comp, cut_parent, welded_piece,
                   int(split.sum()), levels)


def _finish(positions_w, graph, faces_w, new_comp, cut_parent, welded_piece, n_split, levels):
    """The WeldSplit of a labelling: the cut graph, the faces inside pieces, the cuts.

    A piece without a triangle of its own (a sliver between cuts, or a piece whose vertices
    all moved to its children) joins the piece it was cut from; pieces are renumbered.
    """
    w = len(positions_w)
    new_comp, cut_parent, welded_piece = _compact(new_comp, cut_parent, welded_piece, faces_w)
    n_new = len(cut_parent)
    gc = graph.tocoo()
    keep = new_comp[gc.row] == new_comp[gc.col]
    cut_edge = ~keep
    g2 = sparse.coo_matrix((gc.data[keep], (gc.row[keep], gc.col[keep])), shape=(w, w)).tocsr()
    fk = faces_w[(new_comp[faces_w[:, 0]] == new_comp[faces_w[:, 1]]) &
                 (new_comp[faces_w[:, 1]] == new_comp[faces_w[:, 2]])]
    # distance from the cut: sources are the vertices of a child piece on a cut edge
    on_cut = np.zeros(w, bool)
    r_, c_ = gc.row[cut_edge], gc.col[cut_edge]
    child_side = cut_parent[new_comp[r_]] == new_comp[c_]
    on_cut[r_[child_side]] = True
    if on_cut.any():
        cd = csgraph.dijkstra(g2, directed=False, indices=np.nonzero(on_cut)[0], min_only=True)
    else:
        cd = np.full(w, np.inf)
    cd = np.where(cut_parent[new_comp] >= 0, cd, np.inf)
    src_v = np.nonzero(on_cut)[0]
    cnt_c = np.bincount(new_comp[src_v], minlength=n_new)
    centre = np.stack([np.bincount(new_comp[src_v], weights=positions_w[src_v, i],
                                   minlength=n_new) for i in range(3)], axis=-1)
    centre = np.where(cnt_c[:, None] > 0, centre / np.maximum(cnt_c, 1)[:, None], np.nan)
    return WeldSplit(comp_w=new_comp, n_comp=n_new, graph=g2, faces_w=fk,
                     cut_parent=cut_parent, cut_dist=cd, welded=welded_piece,
                     cut_centre=centre, n_split=n_split, full_graph=graph, all_faces=faces_w,
                     levels=levels)


def _compact(comp, cut_parent, welded_piece, faces_w):
    """Merge pieces without an inner triangle into their cut parent; renumber stably."""
    n = len(cut_parent)
    inner = (comp[faces_w[:, 0]] == comp[faces_w[:, 1]]) & \
        (comp[faces_w[:, 1]] == comp[faces_w[:, 2]])
    has = np.zeros(n, bool)
    has[comp[faces_w[inner, 0]]] = True
    has_v = np.bincount(comp, minlength=n) > 0
    drop = ~has & (cut_parent >= 0)
    if not (drop.any() or (~has_v).any()):
        return comp, cut_parent, welded_piece
    target = np.where(drop, cut_parent, np.arange(n))
    for _ in range(n + 1):                       # a dropped piece's parent may be dropped too
        nxt = target[target]
        if np.array_equal(nxt, target):
            break
        target = nxt
    comp = target[comp]
    keep = (target == np.arange(n)) & (np.bincount(comp, minlength=n) > 0)
    new_id = np.full(n, -1, np.int64)
    new_id[keep] = np.arange(int(keep.sum()))
    par = np.where(cut_parent >= 0, target[np.maximum(cut_parent, 0)], -1)
    cut_parent = np.where(par >= 0, new_id[np.maximum(par, 0)], -1)[keep]
    return new_id[comp], cut_parent, welded_piece[keep]


def refine_cuts(positions_w, split: WeldSplit, sk) -> WeldSplit:
    """Move each cut down to where the child leaves its parent's tube.

    The level sets separate on the upper side of a junction's crotch, so the child's
    underside below that saddle (and, on a coarse mesh, the vertices where the tubes meet)
    start on the parent's side.  A parent vertex near a child's cut moves to the child when
    it is relatively deeper in the child's capsule than in the parent's (distance to the
    axis over the radius; the child's axis extended from its base to the parent's axis, where
    generators start it): the child's surface, not the parent's.

    Parameters
    ----------
    sk : Skeletons
        Of the pieces, oriented by :func:`orient_cut_pieces`.

    Returns
    -------
    WeldSplit
    """
    from scipy.spatial import cKDTree

    from ..geometry.capsules import segment_distance
    from .skeleton import project_on_polylines

    comp = split.comp_w
    kids = np.nonzero(split.cut_parent >= 0)[0]
    if not len(kids):
        return split
    n, k = sk.cum.shape
    par = split.cut_parent[kids]
    sp, _, _ = project_on_polylines(sk.points[kids, 0], par, sk.points, sk.count, extend=False)
    seg = np.clip((sk.cum[par] < sp[:, None]).sum(axis=1), 1, k - 1)
    c0, c1 = sk.cum[par, seg - 1], sk.cum[par, seg]
    a = np.where(c1 > c0, (sp - c0) / np.maximum(c1 - c0, 1e-30), 0.0)[:, None]
    foot = (1 - a) * sk.points[par, seg - 1] + a * sk.points[par, seg]
    r_c = np.maximum(sk.radius0[kids], 1e-12)
    reach = np.linalg.norm(sk.points[kids, 0] - foot, axis=1) + 3.0 * r_c
    tree = cKDTree(positions_w)
    hits = tree.query_ball_point(foot, reach)
    lens = np.array([len(h) for h in hits], np.int64)
    if not lens.sum():
        return split
    v = np.concatenate([np.asarray(h, np.int64) for h in hits])
    ki = np.repeat(np.arange(len(kids)), lens)
    on_par = comp[v] == par[ki]
    v, ki = v[on_par], ki[on_par]
    if not len(v):
        return split
    # child axis: the foot, then the child's skeleton
    ext = np.concatenate([foot[:, None], sk.points[kids]], axis=1)        # (c, k + 1, 3)
    x = positions_w[v][:, None, :]
    d, _ = segment_distance(x, ext[ki, :-1], ext[ki, 1:])
    d_c = d.min(axis=1) / r_c[ki]
    # depth in the parent: distance to its polyline over its radius near the vertex
    pr = sk.point_radius[par[ki]]
    idx = np.clip((sk.cum[par[ki]] < sk.s[v][:, None]).sum(axis=1), 0, k - 1)
    r_p = np.maximum(pr[np.arange(len(v)), idx], 1e-12)
    d_p = sk.dist[v] / r_p
    take = d_c <= d_p
    v, ki, d_c = v[take], ki[take], d_c[take]
    if not len(v):
        return split
    o = np.lexsort((d_c, v))
    first = np.r_[True, v[o][1:] != v[o][:-1]]
    v, ki = v[o][first], ki[o][first]
    new_comp = comp.copy()
    new_comp[v] = kids[ki]
    return _finish(positions_w, split.full_graph, split.all_faces, new_comp, split.cut_parent,
                   split.welded, split.n_split, split.levels)
