"""The pieces of a cut welded surface (``hierarchy/welded.py``, step 5 and after): the
:class:`WeldSplit` of a labelling (the graph without the cut edges, the faces inside pieces,
each piece's cut), merging pieces without a triangle of their own, and moving each cut
down to where the child leaves its parent's tube (:func:`refine_cuts`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

__all__ = ["WeldSplit", "finish", "refine_cuts", "SEAM_EDGE"]

#: A cut edge longer than this fraction of its child piece's geodesic span (its highest
#: level ``f`` less its lowest) does not place the cut: it is a long triangle's edge from the
#: piece's far end down to the parent (ez-tree Oak's one-segment twigs, welded: every tip
#: vertex has one; on oak_medium_s2 1.02-1.64 spans, median 1.07), not where the piece meets
#: its parent's surface.  0.5 also took cut vertices 0.5-0.8 spans out on oak_medium_s1 and
#: its junction went 0.600 -> 0.832 % (bench_welded, docs/accuracy.md).
SEAM_EDGE = 0.8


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
        Centroid of each cut piece's vertices on its cut (NaN where none), of those with a
        cut edge no longer than :data:`SEAM_EDGE` times the piece's geodesic span where it
        has any (:func:`_on_seam`).
    n_split : int
        Components that were split.
    arm_radius : (n_comp,) float64 or None
        Each cut piece's radius on its own level sets past the split (the arm's mean loop
        radius, ``welded.py`` step 4; NaN where not cut): the skeleton's radius at the cut
        is measured where the slanted cut takes in the parent's surface (a 0.6 mm twig at
        the 4 mm tip of ez-tree Pine Small's trunk had 4 mm there).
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
    arm_radius: np.ndarray = None


def finish(positions_w, graph, faces_w, new_comp, cut_parent, welded_piece, n_split, levels,
           arm_radius=None):
    """The WeldSplit of a labelling: the cut graph, the faces inside pieces, the cuts.

    A piece without a triangle of its own (a sliver between cuts, or a piece whose vertices
    all moved to its children) joins the piece it was cut from; pieces are renumbered.
    """
    w = len(positions_w)
    if arm_radius is None:
        arm_radius = np.full(len(cut_parent), np.nan)
    new_comp, cut_parent, welded_piece, arm_radius = _compact(
        new_comp, cut_parent, welded_piece, faces_w, arm_radius)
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
    if levels is not None and levels.get("near_base") is not None:
        # a cut piece's vertices at a multi-stem base move as the base (welded_base.py)
        on_cut |= levels["near_base"] & (cut_parent[new_comp] >= 0)
    if on_cut.any():
        cd = csgraph.dijkstra(g2, directed=False, indices=np.nonzero(on_cut)[0], min_only=True)
    else:
        cd = np.full(w, np.inf)
    cd = np.where(cut_parent[new_comp] >= 0, cd, np.inf)
    src_v = np.nonzero(on_cut)[0]
    # the centre of the cut from its seam: a vertex whose cut edges are all long (the far
    # end of a long triangle down to the parent) is not where the piece leaves it
    src_v = src_v[_on_seam(new_comp, levels, r_[child_side], gc.data[cut_edge][child_side],
                           n_new)[src_v]]
    cnt_c = np.bincount(new_comp[src_v], minlength=n_new)
    centre = np.stack([np.bincount(new_comp[src_v], weights=positions_w[src_v, i],
                                   minlength=n_new) for i in range(3)], axis=-1)
    centre = np.where(cnt_c[:, None] > 0, centre / np.maximum(cnt_c, 1)[:, None], np.nan)
    return WeldSplit(comp_w=new_comp, n_comp=n_new, graph=g2, faces_w=fk,
                     cut_parent=cut_parent, cut_dist=cd, welded=welded_piece,
                     cut_centre=centre, n_split=n_split, full_graph=graph, all_faces=faces_w,
                     levels=levels, arm_radius=arm_radius)


def _on_seam(comp, levels, child_v, edge_len, n):
    """Which vertices may place their piece's cut centre.

    A child vertex on a cut edge no longer than :data:`SEAM_EDGE` times its piece's
    geodesic span lies on the seam where the piece leaves its parent.  One whose cut edges
    are all longer is the far end of a long triangle down to the parent: a welded oak twig
    (5-6 vertices, its 4-vertex tip cluster and one seam vertex, all on the cut) had its cut
    centre 1.5 from its tip and 4.75 from its base, and :func:`orient_cut_pieces
    <vegbake.hierarchy.welded_skeleton.orient_cut_pieces>` turned it upside down.  A piece
    with no vertex on a short cut edge keeps all its cut vertices.

    Parameters
    ----------
    comp : (w,) int64
        Piece of each welded vertex.
    levels : dict or None
        ``f``: (w,) geodesic distance from the tree's base (``welded.py``); None: every
        vertex may.
    child_v : (e,) int64
        The child's end of every cut edge from a child piece to its cut parent.
    edge_len : (e,) float64
        Their lengths.
    n : int
        Pieces.

    Returns
    -------
    (w,) bool
    """
    ok = np.ones(len(comp), bool)
    if levels is None or not len(child_v):
        return ok
    f = levels["f"]
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    np.minimum.at(lo, comp, f)
    np.maximum.at(hi, comp, f)
    pc = comp[child_v]
    short = edge_len <= SEAM_EDGE * (hi - lo)[pc]
    seam = np.zeros(len(comp), bool)
    seam[child_v[short]] = True
    has = np.bincount(pc[short], minlength=n) > 0
    ok[child_v] = seam[child_v] | ~has[pc]
    return ok


def _compact(comp, cut_parent, welded_piece, faces_w, arm_radius):
    """Merge pieces without an inner triangle into their cut parent; renumber stably."""
    n = len(cut_parent)
    inner = (comp[faces_w[:, 0]] == comp[faces_w[:, 1]]) & \
        (comp[faces_w[:, 1]] == comp[faces_w[:, 2]])
    has = np.zeros(n, bool)
    has[comp[faces_w[inner, 0]]] = True
    has_v = np.bincount(comp, minlength=n) > 0
    # a stem without a triangle of its own (the geodesic source is a lone lowest vertex from
    # which the first level set already leaves in two loops): its largest child is the stem
    bare_root = np.nonzero(~has & (cut_parent < 0) & has_v)[0]
    if len(bare_root):
        cut_parent = cut_parent.copy()
        size = np.bincount(comp, minlength=n)
        kid = np.nonzero(np.isin(cut_parent, bare_root))[0]
        o = kid[np.lexsort((-size[kid], cut_parent[kid]))]
        head = np.r_[True, cut_parent[o][1:] != cut_parent[o][:-1]] if len(o) else o
        heir = np.full(n, -1, np.int64)
        heir[cut_parent[o][head]] = o[head]
        for r in bare_root[heir[bare_root] >= 0]:      # one per stem: a handful per tree
            h = heir[r]
            cut_parent[cut_parent == r] = h
            cut_parent[h] = -1
            cut_parent[r] = h
    drop = ~has & (cut_parent >= 0)
    if not (drop.any() or (~has_v).any()):
        return comp, cut_parent, welded_piece, arm_radius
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
    return new_id[comp], cut_parent, welded_piece[keep], arm_radius[keep]


def _radius_at(sk, piece, s):
    """The parent's radius at arc length ``s`` for :func:`refine_cuts`, (q,) float64: that
    of the next skeleton point, never the end point's.

    A branch's end point is its cap, where the cross-section closes (ez-tree Pine Small's
    trunk: 0.5 mm after 38 mm at the point before), so every vertex of the last segment was
    many of those radii deep: the trunk's vertices there moved into any twig leaving it.
    Interpolating between the points instead measured the parent thicker everywhere and
    left the child's underside on the parent (the welded Y's worst edge 1.9 -> 8.2 %).

    Parameters
    ----------
    sk : Skeletons
    piece : (q,) int
    s : (q,) float
    """
    k = sk.cum.shape[1]
    idx = np.clip((sk.cum[piece] < s[:, None]).sum(axis=1), 0,
                  np.clip(np.asarray(sk.count)[piece] - 2, 0, k - 1))
    return sk.point_radius[piece, idx]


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
    # the child's radius on its own level sets where that is thinner than at its cut
    r_arm = split.arm_radius[kids] if split.arm_radius is not None else sk.radius0[kids]
    r_c = np.maximum(np.fmin(sk.radius0[kids], r_arm), 1e-12)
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
    r_p = np.maximum(_radius_at(sk, par[ki], sk.s[v]), 1e-12)
    d_p = sk.dist[v] / r_p
    take = d_c <= d_p
    nb = split.levels.get("near_base") if split.levels is not None else None
    if nb is not None:
        take &= ~nb[v]          # a multi-stem base's vertices stay where welded_base put them
    v, ki, d_c = v[take], ki[take], d_c[take]
    if not len(v):
        return split
    o = np.lexsort((d_c, v))
    first = np.r_[True, v[o][1:] != v[o][:-1]]
    v, ki = v[o][first], ki[o][first]
    new_comp = comp.copy()
    new_comp[v] = kids[ki]
    return finish(positions_w, split.full_graph, split.all_faces, new_comp, split.cut_parent,
                   split.welded, split.n_split, split.levels, split.arm_radius)
