"""Welded trunks: cut one connected trunk surface into branch pieces at its junctions.

The modules: this one (the segmentation: which loops start a branch), ``welded_levels``
(the level-set loops), ``welded_pieces`` (the pieces of a labelling, the cuts moved down),
``welded_skeleton`` (their skeletons).

A Skin modifier, MTree, web generators, a boolean union or a remesh give a tree as ONE
connected surface.  Such a component is cut into branches by **ring tracking along the
surface** (a sampled Reeb graph of the geodesic distance from the tree's base):

1. ``f`` = geodesic distance (Dijkstra on the welded edge graph) from the component's lowest
   vertex (unless that is a hanging tip beside a wider foot: :func:`base_sources`), or from
   its whole base where several stems leave it (``welded_base``).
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
   aligned (``FORK_ALIGN``) as each other (a dichotomous fork), every arm does.  Two cues
   blind to direction vote too: reach (the arm whose subtree goes furthest along the
   surface) and diameter (the arm whose radius is closest to the parent's a few radii below
   the junction).  Where both name the same other arm, it carries on instead (a leader that
   bends or curls past a straighter side branch); where that arm and the aligned one are
   about as thick, it is a fork.  Direction and reach outvote thickness: the arm most aligned
   of all that also reaches furthest (by more than ``PRUNE`` junction radii) and is at least
   ``MAIN_RATIO`` as thick as the parent below carries on (a limb's tapered end past a twig
   thicker than it).
5. Every vertex joins the loop its descent path crosses first (so every vertex belongs to
   exactly one branch; a step along an edge that only degenerate slivers hold has no loop
   and is walked past, :func:`descent_anchors`), then the edges between branches are
   removed: each piece is a component of its own, which the existing skeleton and hierarchy
   stages link.

The cut runs where the level set separates, on the upper side of the junction's crotch; the
child's underside below that saddle starts on the parent's side.  The wind stage blends the
weights across every cut (:data:`BLEND_RADII`), so that the welded surface moves as one: a
child vertex near its cut takes the parent's weights at its projection on the parent
skeleton, eased into its own over a band (docs/pipeline.md, "Welded trunks").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from .welded_base import base_to_stems, geodesic_from_base, stems_on_base
from .welded_levels import best_child, levels_graph, pointer_jump, subtree_max
from .welded_pieces import WeldSplit, finish, refine_cuts

__all__ = ["WeldSplit", "split_welded", "descent_anchors", "refine_cuts", "PRUNE", "FORK_RATIO",
           "BLEND_RADII", "BLEND_FOOT", "blend_lengths"]

#: Height above a welded component's lowest point, as a share of its size (bounding-box
#: diagonal), within which its foot (the geodesic source) is sought (:func:`base_sources`; the
#: ground tolerance of ``parents.order_and_link`` is the same share).
BASE_BAND = 0.02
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
#: Width of the weight blend past a cut, in the child's base radii (wind stage) ...
BLEND_RADII = 4.0
#: ... and at least this share of the arc length at which the child's cut lies (its
#: skeleton starts on its parent's axis, :func:`blend_lengths`).
BLEND_FOOT = 0.5
#: Directions in and out of a junction are measured over this many of the loop's radii ...
_DIR_RADII = 4.0
#: ... and at most this many levels.
_MAX_DIR_LOOPS = 48
#: Loops over which an arm's radius is averaged.
_ARM_LOOPS = 6

def _centroids(x, comp, sel, n):
    """Centroid of each component's selected points, (n, 3) float64 (0 where none)."""
    c = comp[sel]
    cnt = np.maximum(np.bincount(c, minlength=n), 1)
    return np.stack([np.bincount(c, weights=x[sel, i], minlength=n) for i in range(3)],
                    axis=-1) / cnt[:, None]


def blend_lengths(radius, length, vertex_branch, vertex_s, weld_dist):
    """Width of the weight blend past each piece's cut, (b,) float64.

    :data:`BLEND_RADII` child radii, at least :data:`BLEND_FOOT` of the arc length at which the
    piece's cut lies, at most half the piece's length.  A cut piece's skeleton starts on its
    parent's axis (``welded_skeleton.root_on_parent_axis``), so a thin twig on a thick limb
    has its cut a parent radius or more along, where its own sway has begun: blended over
    4 of its own radii only, its weight rose from the parent's to its own within millimetres
    (ash_medium_s2: a 2 cm edge on a 9 mm twig's cut changed by 32 %, 5.1 % so).

    Parameters
    ----------
    radius, length : (b,) float
    vertex_branch : (n,) int
    vertex_s : (n,) float
    weld_dist : (n,) float
        Geodesic distance from the vertex's cut (0 on it, inf where none).
    """
    radius = np.asarray(radius, np.float64)
    s_cut = np.zeros(len(radius))
    on = np.isfinite(weld_dist) & (weld_dist == 0)
    np.maximum.at(s_cut, vertex_branch[on], vertex_s[on])
    return np.minimum(np.maximum(BLEND_RADII * radius, BLEND_FOOT * s_cut),
                      0.5 * np.asarray(length, np.float64))


def descent_anchors(f, h, pred, edges):
    """Where each vertex's descent path (Dijkstra predecessors) first crosses a level set.

    A step ``v -> pred[v]`` crosses the levels ``kv[pred[v]] + 1 .. kv[v]`` (``kv`` = floor of
    ``f / h``); its loop node exists only when the step is an edge of the level-set graph,
    i.e. of a non-degenerate candidate triangle.  A step along an edge that only degenerate
    triangles hold (a sliver whose two corners the weld merged: ez-tree Bush 3's twig tips)
    has no node: such a step is walked past, to the next crossing further down, instead of
    ending the walk at the component's base loop (its root branch: bush_3_s2's twig tip went
    to the stem's piece, then to a 16 m limb's, and swayed with it; one 1 mm edge there
    changed length by 14 444 %).

    Parameters
    ----------
    f : (w,) float
        Geodesic distance from the component's base.
    h : float
        Level spacing.
    pred : (w,) int
        Dijkstra predecessors (negative at the sources and unreached vertices).
    edges : (e, 2) int
        Level-set graph edges, smaller id first, sorted by ``edges[:, 0] * w + edges[:, 1]``.

    Returns
    -------
    kv : (w,) int64
        Level below each vertex.
    ptr : (w,) int64
        The first vertex on each vertex's descent path (itself included) whose step crosses a
        level through an edge of ``edges``; a source where there is none.
    edge : (w,) int64
        Index into ``edges`` of each vertex's own step (valid where ``crossed``).
    crossed : (w,) bool
        The vertex's step crosses a level through an edge of ``edges``.
    """
    w = len(f)
    kv = np.floor(f / h).astype(np.int64)
    has_pred = pred >= 0
    pv = np.where(has_pred, pred, np.arange(w))
    key = np.minimum(pv, np.arange(w)) * w + np.maximum(pv, np.arange(w))
    esearch = edges[:, 0] * w + edges[:, 1]
    edge = np.minimum(np.searchsorted(esearch, key), max(len(edges) - 1, 0))
    crossed = has_pred & (kv > kv[pv])
    if len(edges):
        crossed &= esearch[edge] == key
    else:
        crossed[:] = False
    ptr = pointer_jump(np.where(crossed, np.arange(w), pv))
    return kv, ptr, edge, crossed


def base_sources(positions_w, comp_w, faces_w, vc):
    """The geodesic source of each candidate component: the lowest vertex of its foot.

    The foot is the widest part of the surface within :data:`BASE_BAND` of the component's
    size above its lowest point: of the pieces the faces join among those vertices, the one
    whose vertices spread furthest along their middle principal axis (the middle eigenvalue
    of their covariance: a trunk's base, a disc, spreads as far as its radius; a branch tip,
    a thin tube lying any way, as its own).  A drooping limb whose tip hangs below the trunk's
    foot (ez-tree Pine Small seed 1: 4 cm below, 0.1 % of the height) was the source, so the
    limb was the stem, its surface the stem's piece and the trunk's skeleton started 5.9 m
    out at its tip.  Where the lowest vertex lies in the widest piece it is the source.

    Parameters
    ----------
    positions_w : (w, 3) float
    comp_w : (w,) int
    faces_w : (m, 3) int
        Faces of the candidate components.
    vc : (c,) int
        Vertices of the candidate components, ascending.

    Returns
    -------
    (k,) int64
        One source vertex per candidate component, in component order.
    """
    from scipy import sparse

    y = positions_w[:, 1]
    comp = comp_w[vc]
    n = int(comp_w.max()) + 1
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    for i in range(3):
        np.minimum.at(lo[:, i], comp, positions_w[vc, i])
        np.maximum.at(hi[:, i], comp, positions_w[vc, i])
    size = np.linalg.norm(hi - lo, axis=1)
    band = vc[y[vc] <= lo[comp, 1] + BASE_BAND * size[comp]]
    local = np.full(len(positions_w), -1, np.int64)
    local[band] = np.arange(len(band))
    e = local[np.concatenate([faces_w[:, [0, 1]], faces_w[:, [1, 2]], faces_w[:, [2, 0]]])]
    e = e[(e >= 0).all(axis=1)]
    adj = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(band),) * 2)
    n_p, lab = csgraph.connected_components(adj, directed=False)
    cnt = np.bincount(lab, minlength=n_p).astype(np.float64)
    x = positions_w[band]
    mean = np.stack([np.bincount(lab, weights=x[:, i], minlength=n_p) for i in range(3)], 1)
    d = x - (mean / cnt[:, None])[lab]
    cov = np.stack([np.stack([np.bincount(lab, weights=d[:, i] * d[:, j], minlength=n_p)
                              for j in range(3)], -1) for i in range(3)], -2) / cnt[:, None, None]
    width = np.linalg.eigvalsh(cov)[:, 1]
    # per component the widest piece (ties: the one holding the lower vertex), then its
    # lowest vertex (ties: the lowest id, as the plain lowest vertex)
    o = np.lexsort((band, y[band], -width[lab], comp_w[band]))
    firsts = np.r_[0, np.nonzero(np.diff(comp_w[band][o]))[0] + 1]
    return band[o][firsts]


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
    # 1. level step: edges of the candidate faces, unique, sorted by key
    e = np.concatenate([fw[:, [0, 1]], fw[:, [1, 2]], fw[:, [2, 0]]])
    e = np.sort(e, axis=1)
    key = np.unique(e[:, 0] * w + e[:, 1])
    edges = np.stack([key // w, key % w], axis=1)
    elen = np.linalg.norm(positions_w[edges[:, 0]] - positions_w[edges[:, 1]], axis=1)
    h = LEVEL_STEP * float(np.median(elen))
    if h <= 0:
        return None
    # 2. geodesic distance from each candidate's base: the lowest vertex of its foot (not a
    # hanging tip beside a wider foot), or the whole base where several stems leave it
    # (welded_base.py)
    vc = np.nonzero(cand[comp_w])[0]
    foot = base_sources(positions_w, comp_w, fw, vc)
    f, pred, multi, near_base, base_reach = geodesic_from_base(
        positions_w, comp_w, graph, vc, n_comp, h, MAIN_RATIO, edges, fw, foot)
    # level sets
    node_edge, node_level, loop, n_loops, node_of, ka = levels_graph(f, h, edges, fw)
    if n_loops == 0:
        return None
    # each vertex's anchor: the node where its descent path first crosses a level
    kv, ptr, anchor_edge, crossed = descent_anchors(f, h, pred, edges)
    # loops: 0..n_loops-1; one base loop per candidate component: n_loops + comp rank
    base_of_comp = np.full(n_comp, -1, np.int64)
    base_of_comp[np.nonzero(cand)[0]] = n_loops + np.arange(int(cand.sum()))
    n_all = n_loops + int(cand.sum())

    def anchor_loop(v):
        p = ptr[v]
        nd = node_of(anchor_edge[p], np.maximum(kv[p], 1))
        nd = np.clip(nd, 0, len(loop) - 1)
        return np.where(crossed[p], loop[nd], base_of_comp[comp_w[v]])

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
    top = subtree_max(loop_level, loop_parent)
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
    # two more cues of which arm carries the parent on, each blind to direction: reach (the
    # arm whose subtree goes furthest along the surface: a side branch ends, the parent goes
    # on bearing the rest) and diameter (the arm whose radius is closest to the parent's a
    # few radii below the junction); where both name the same other arm, they outvote
    # direction (generators' leaders bend and curl; their side branches can be as thick)
    pp = np.maximum(par, 0)
    dev = np.abs(np.log(np.maximum(arm_r, 1e-30) / np.maximum(rad[back[pp]], 1e-30)))
    by_reach = best_child(np.where(is_real_child, top.astype(np.float64), -np.inf), par)
    by_diam = best_child(np.where(is_real_child, -dev, -np.inf), par)
    outvoted = (by_reach >= 0) & (by_reach == by_diam) & (by_reach != main) & ~fork
    # direction and reach also outvote thickness: an arm the MAIN_RATIO gate left out (a
    # thick side branch leaves beside it) carries on where it is the most aligned of all the
    # arms, reaches further than the thick one by more than a bump (PRUNE junction radii)
    # and is at least MAIN_RATIO as thick as the parent below the junction (ez-tree's oak
    # twigs, cones thicker than the tapered limb end they leave: welded, the twig carried
    # the limb on and the limb's end hung from it)
    by_align = best_child(np.where(is_real_child, align, -np.inf), par)
    ra = np.maximum(by_reach, 0)
    outvoted |= (by_reach >= 0) & (by_reach == by_align) & (by_reach != main) & ~fork & \
        (arm_r[ra] >= MAIN_RATIO * rad[back]) & ((top[ra] - top[m_]) * h >= PRUNE * rad)
    # ... and where they disagree with direction between two arms about as thick
    # (FORK_RATIO), neither carries on: a fork
    r_o, r_m = arm_r[np.maximum(by_reach, 0)], arm_r[m_]
    fork |= outvoted & (np.minimum(r_o, r_m) >= FORK_RATIO * np.maximum(r_o, r_m))
    main = np.where(outvoted, by_reach, main)
    # the base: where two or more stems as thick as each other (MAIN_RATIO) leave it, each
    # starts a branch of its own (a multi-stem base: ez-tree's Bush 2, ten stems on the
    # trunk's stub; none carries the base on)
    loop_comp = np.zeros(n_all, np.int64)
    loop_comp[loop] = comp_w[le[:, 0]]
    loop_comp[n_loops:] = np.nonzero(cand)[0]
    at_base = multi[loop_comp] & (loop_level * h <= base_reach[loop_comp])
    # ... where two of its real arms are about as thick as each other (MAIN_RATIO): a twig
    # leaving a stem near the base is a side branch as anywhere
    rc = np.nonzero(is_real_child)[0]
    o2 = rc[np.lexsort((-arm_r[rc], par[rc]))]
    nx = np.r_[par[o2][1:] == par[o2][:-1], False]
    fst = np.r_[True, ~nx[:-1]] & nx                   # the thickest arm, with a second one
    second_r = np.zeros(n_all)
    second_r[par[o2][fst]] = arm_r[o2[np.nonzero(fst)[0] + 1]]
    at_base &= second_r >= MAIN_RATIO * thick
    fork |= at_base
    starts = is_real_child & (n_real[np.maximum(par, 0)] >= 2) & \
        ((main[np.maximum(par, 0)] != np.arange(n_all)) | fork[np.maximum(par, 0)])
    new_id = np.full(n_all, -1, np.int64)
    new_id[starts] = n_branch + np.arange(int(starts.sum()))
    n_branch += int(starts.sum())
    # each loop: the branch of its nearest ancestor-or-self that starts one (or is a root)
    head = np.where(starts | roots, np.arange(n_all), par)
    head = pointer_jump(head)
    branch = np.where(starts[head], new_id[head], branch[head])
    # branch of each branch's parent (where it was cut from)
    bpar = np.full(n_branch, -1, np.int64)
    sl = np.nonzero(starts)[0]
    bpar[new_id[sl]] = branch[par[sl]]
    # vertices
    anchor_c = anchor_loop(vc)
    vbranch_c = branch[anchor_c]
    stem_arm = starts & at_base[pp]
    if stem_arm.any():
        vbranch_c = base_to_stems(positions_w[vc], vbranch_c, branch, par, stem_arm, cen,
                                  arm_dir, arm_r, new_id, _DIR_RADII)
        bpar = stems_on_base(bpar, vbranch_c, near_base[vc], comp_w[vc], branch[n_loops:],
                             np.nonzero(cand)[0], n_comp, _centroids(positions_w, comp_w,
                                                                     near_base, n_comp),
                             base_reach, new_id[sl], cen[sl], arm_dir[sl], loop_comp[sl])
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
    arm_radius = np.full(n_new, np.nan)
    pb = piece_of_branch[new_id[sl]]
    arm_radius[pb[pb >= 0]] = arm_r[sl[pb >= 0]]
    welded_piece = np.zeros(n_new, bool)
    welded_piece[new_comp[split[comp_w]]] = True
    del vbranch_c
    levels = {"node_ends": le, "node_level": node_level, "node_x": xp, "f": f, "h": h,
              "near_base": near_base}
    return finish(positions_w, graph, faces_w, new_comp, cut_parent, welded_piece,
                   int(split.sum()), levels, arm_radius)
