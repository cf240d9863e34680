"""Link the branches into a hierarchy by intersection (paper §5.1.1), chosen globally.

* Radius: measured per skeleton point (ring centres and ring radii for generator tubes,
  ``skeleton.ring_polylines``; a median over the nearest vertices otherwise), so taper,
  short bent twigs and flared bases do not inflate it.
* Contact graph: each end of a branch is tested against the capsules of every nearby branch
  (``vegbake.geometry.capsules``).  An end inside or touching another branch (clearance <=
  ``contact`` x own radius) gives an edge whose cost is the end's depth: its distance from
  that branch's axis over that branch's radius (0 on the axis: ez-tree and most generators
  start a side branch on the parent's axis, inside the parent tube).  A penalty for contacts
  near the candidate's own base (where siblings that start at one point sit in each
  other's bases) was measured and dropped: on the ez-tree corpus it made 79 parents wrong
  against 3 without it, since a child that starts right at its parent's base is there too.
* Stems hang from a virtual root: cost 0 for a branch near the ground whose ends touch
  nothing, ``GROUND_TOUCH_COST`` when one touches another branch (a twig hanging down to
  the ground is still a child).  A twig that touches nothing gets expensive edges to its
  nearest branches (an orphan, counted and warned about).
* A minimum-cost arborescence (Chu-Liu/Edmonds, :mod:`.arborescence`) picks one parent per
  branch; it is acyclic by construction, and no rule requires a parent to be measured larger
  than its child.
  The attaching end (the base) is the end of the chosen edge.  A second candidate within
  ``ambiguity`` of the chosen cost marks the branch ambiguous (reported, not changed).
* Continuations: a child that starts at its parent's open tip, about as thick as the tip,
  and carries on in the parent's direction (angle < ``continuation_angle``) continues the
  same logical branch: it keeps the parent's level, and its weights run on from the
  parent's.  A thin twig at a cone's apex (evergreens) is a side branch.
* Order: parents before children (depth in the hierarchy), then by radius, largest first.
"""

from __future__ import annotations


import numpy as np
from ..geometry.capsules import Capsules
from .skeleton import Skeletons, project_on_polylines
from .base import base_height
from .ties import settle_ties
from .arborescence import arborescence as _arborescence
from ..options import HierarchyOptions  # noqa: F401  (defined with the other stage options)

__all__ = ["HierarchyOptions", "order_and_link"]


ORPHAN_COST = 10.0
#: Cost of a stem (root) near the ground with an end embedded in another branch.
GROUND_TOUCH_COST = 3.0
#: An end thinner than this x the branch's other end is its tip: where both ends of a branch
#: are inside one parent, the thick end is the base.
THICK_END = 0.5
#: Cost of making a floating branch a root (only when nothing else reaches it).
FLOAT_ROOT_COST = 100.0
#: An orphan hangs from its thin end (:data:`THICK_END`) only where that end is nearer its
#: candidate by more than this many radii of the thick end, or touches it
#: (:func:`_orphan_tip_penalty`).
ORPHAN_TIP_RADII = 4.0


def _candidate_edges(sk: Skeletons, size: float, opts: HierarchyOptions):
    """Per branch end, the best capsule contact with every other nearby branch.

    Returns
    -------
    child, end, parent : (e,) int64
        Edge ``parent -> child`` through the child's ``end`` (0 or 1).
    depth : (e,) float64
        Distance of the end point from the parent's axis over the parent's local radius
        (0 on the axis, 1 on the surface).
    clear : (e,) float64
        Distance to the parent's surface (negative inside).
    dist : (e,) float64
        Distance to the parent's axis (its nearest point, wherever the depth is least).
    caps : Capsules
    at : (e,) float64
        Arc length on the parent of the contact (where the depth is least).
    """
    n = len(sk.length)
    rows = np.arange(n)
    caps = Capsules.from_polylines(sk.points, sk.cum, sk.count, sk.point_radius)
    ends = np.concatenate([sk.points[:, 0], sk.points[rows, sk.count - 1]])
    qcomp = np.concatenate([rows, rows])
    qend = np.repeat([0, 1], n)
    seg, dist, t, rad = caps.candidates(ends, k=opts.neighbours)
    owner = caps.owner[seg]
    clear = dist - rad
    depth = dist / np.maximum(rad, 1e-12)
    arc = caps.sa[seg] + t * (caps.sb[seg] - caps.sa[seg])
    q = np.broadcast_to(np.arange(len(ends))[:, None], seg.shape)
    ok = owner != qcomp[:, None]
    q, owner, clear, depth, dist, arc = q[ok], owner[ok], clear[ok], depth[ok], dist[ok], arc[ok]
    # best contact per (query end, candidate branch): smallest depth, then smallest clearance,
    # then the first candidate (what a lexsort on (q, owner, depth, clear) puts first; grouped
    # by one stable sort and reductions, 5x faster)
    if not len(q):
        return q, q, owner, depth, clear, dist, caps, arc
    key = q * n + owner
    g = np.argsort(key, kind="stable")
    key = key[g]
    new_group = np.r_[True, key[1:] != key[:-1]]
    start = np.flatnonzero(new_group)
    gid = np.cumsum(new_group) - 1
    dg, cg = depth[g], clear[g]
    least = dg == np.minimum.reduceat(dg, start)[gid]
    cmin = np.minimum.reduceat(np.where(least, cg, np.inf), start)
    pick = np.where(least & (cg == cmin[gid]), np.arange(len(g)), len(g))
    o = g[np.minimum.reduceat(pick, start)]
    # the nearest axis point per pair may be elsewhere (a cone's tip: tiny radius, huge depth)
    near = np.minimum.reduceat(dist[g], start)
    return qcomp[q[o]], qend[q[o]], owner[o], depth[o], clear[o], near, caps, arc[o]


#: Added to the cost of hanging a branch from a sibling that starts where it starts.
SIBLING_COST = 1.0
#: Two contacts are a tie when their axis distances differ by at most this x the tree size.
SIBLING_TIE = 2e-6


def _sibling_penalty(child, end, par, cost, at, dist, size, sk, opts):
    """(e,) extra cost of the contacts that make a branch the child of its sibling.

    Arms of a fork (and twigs that start a fraction of a millimetre apart) start at one point
    of their parent, each inside the base of the other as deeply as inside the parent, so the
    depth cannot tell the parent from a sibling.  The parent passes through that point, a
    sibling *starts* there: a contact of end ``e`` of branch C at an end of branch S (within
    :data:`SIBLING_TIE` of the tree size along S), where that end of S touches a third branch
    P that C's end touches as closely (axis distances equal within the same tolerance: one
    point), makes S a sibling of C and costs :data:`SIBLING_COST` more.  A child at its parent's own base
    (ez-tree starts some 0.3-7 mm up the parent) sits on the parent's axis and 0.5-18 mm off
    the grandparent's: it keeps its parent.

    Parameters
    ----------
    child, end, par, cost, at, dist : (e,)
        Contact edges (:func:`_candidate_edges`; ``dist`` the axis distance).
    size : float
        Trunk bounding-box diagonal.
    """
    extra = np.zeros(len(child))
    contact = np.isfinite(cost)
    if not contact.any():
        return extra
    n = len(sk.length)
    length = sk.length
    tie = SIBLING_TIE * size
    near0 = at <= tie
    near1 = at >= length[par] - tie
    s_end = np.where(near0, 0, 1)
    cand = contact & (near0 | near1)
    if not cand.any():
        return extra
    # cost of each (branch end) -> parent contact, keyed (child, end, parent)
    big = np.int64(2 * n + 2)
    key = (child * 2 + end) * big + par
    order = np.argsort(key, kind="stable")
    skey = key[order]
    ci = np.nonzero(cand)[0]
    # the third branches P that S's end touches
    s_key_lo = (par[ci] * 2 + s_end[ci]) * big
    lo = np.searchsorted(skey, s_key_lo, side="left")
    hi = np.searchsorted(skey, s_key_lo + big, side="left")
    for j, e in enumerate(ci):  # contacts at a branch end: few (the fork arms, twig bases)
        if hi[j] <= lo[j]:
            continue
        for k in order[lo[j]:hi[j]]:
            p = par[k]
            if p == child[e] or not np.isfinite(cost[k]):
                continue
            kk = (child[e] * 2 + end[e]) * big + p
            m = np.searchsorted(skey, kk)
            if m < len(skey) and skey[m] == kk and np.isfinite(cost[order[m]]) \
                    and abs(dist[order[m]] - dist[e]) <= tie:
                extra[e] = SIBLING_COST
                break
    return extra


from .orphans import nearest_other as _nearest_other  # noqa: E402  (split out: issue #23)


def _orphan_tip_penalty(end_r, other_r, dist, orphan_edge, size):
    """(e,) extra cost of the orphan edges that would hang a branch from its thin end.

    An orphan touches nothing, so its edges go to the nearest axis from either end (cost
    ``ORPHAN_COST`` + axis distance / ``size``).  A branch tapers to its tip, so an edge at
    the thin end (thinner than :data:`THICK_END` x the other end) costs
    :data:`ORPHAN_TIP_RADII` thick-end radii more: the tip wins only where it is nearer by
    more than that, or where it lies within one thick-end radius of the other branch's axis
    (touching it).  Measured on the welded ez-tree corpus (docs/accuracy.md): trellis_s41563's
    detached branch had its tip 2.04 thick-end radii nearer a wrong branch than its base was
    to its parent (it hung upside down); bush_3_s2's twig pieces whose tip is their true base
    are kept by the touch test (0.25 radii) and by the penalty (10.8 radii).

    Parameters
    ----------
    end_r, other_r : (e,) float64
        Radius of the child's end on each edge and of its other end.
    dist : (e,) float64
        Distance from that end to the other branch's axis.
    orphan_edge : (e,) bool
        The edge is an orphan's.
    size : float
        Trunk bounding-box diagonal (the unit of the orphan costs).
    """
    tip = orphan_edge & (end_r < THICK_END * other_r) & (dist > other_r)
    return np.where(tip, ORPHAN_TIP_RADII * other_r / max(size, 1e-12), 0.0)


def _unreached(n, par, child, rootable):
    """Branches no path of contact edges reaches from a branch that may be a stem: (u,) int64."""
    from scipy import sparse
    from scipy.sparse import csgraph

    src = n  # a virtual root node, linked to every branch that may be a stem
    rows = np.concatenate([par, np.full(int(rootable.sum()), src)])
    cols = np.concatenate([child, np.nonzero(rootable)[0]])
    g = sparse.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n + 1, n + 1))
    seen = csgraph.breadth_first_order(g.tocsr(), src, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, bool)
    reached[seen] = True
    return np.nonzero(~reached[:n])[0]


def order_and_link(sk: Skeletons, ground_y: float, size: float, opts: HierarchyOptions,
                   forced=None):
    """Orient and link the components into a hierarchy, then order them.

    Parents are chosen globally: a contact graph holds, for each branch end, every branch
    whose capsule contains it (cost: the end's depth from that branch's axis over its
    radius, 0 on the axis), stems hang from a virtual root (cost 0 for a branch whose ground
    end touches nothing), and twigs that touch nothing have expensive edges to their nearest
    branches (orphans).  Edmonds' minimum-cost arborescence picks one parent per branch,
    acyclic by construction; the attaching end is the end of the chosen edge.  No rule
    requires a parent to be measured larger than its child.

    Parameters
    ----------
    sk : Skeletons
        One skeleton per component, as :func:`skeleton.skeletonize` returns them.
    ground_y : float
        Lowest trunk height (roots start near it).
    size : float
        Trunk bounding-box diagonal.
    opts : HierarchyOptions
    forced : (c,) int, optional
        A parent component known from the topology (a piece cut from a welded surface,
        ``hierarchy/welded.py``), attached by its end 0 as a side branch; -1: chosen as above.

    Returns
    -------
    dict
        ``order`` (b,) component of each ordered branch (parents before children, then by
        radius), ``flip`` (b,) bool (end 1 is the base), ``parent``, ``level``,
        ``continuation``, ``attach_s``, ``orphans``/``orphan``, ``ambiguous`` (b,) bool (a
        second candidate parent within ``ambiguity`` of the chosen one), ``alternative``
        (b,) the best other candidate (-1 if none), and the oriented
        ``points``/``count``/``cum``/``length``/``radius``/``radius_tip``/``point_radius``.
    """
    n = len(sk.length)
    rows = np.arange(n)
    last = sk.count - 1
    end0 = sk.points[:, 0]
    end1 = sk.points[rows, last]
    radius = np.maximum(sk.radius0, sk.radius1)
    child, end, par, depth, clear, axis_dist, caps, at = _candidate_edges(sk, size, opts)
    if forced is not None:
        # a cut piece hangs from the piece it was cut from, by its base (end 0), depth 0
        fk = np.asarray(forced) >= 0
        kid = np.nonzero(fk)[0]
        keep_e = ~fk[child]
        z = np.zeros(len(kid))
        child = np.concatenate([child[keep_e], kid])
        end = np.concatenate([end[keep_e], np.zeros(len(kid), end.dtype)])
        par = np.concatenate([par[keep_e], np.asarray(forced)[kid]])
        depth = np.concatenate([depth[keep_e], z])
        clear = np.concatenate([clear[keep_e], z - 1.0])
        axis_dist = np.concatenate([axis_dist[keep_e], z])
        at = np.concatenate([at[keep_e], np.full(len(kid), np.nan)])  # no sibling rule
    own_r = np.where(end == 0, sk.radius0[child], sk.radius1[child])
    tol = opts.contact * own_r + 1e-6 * size
    contact = clear <= tol
    cost = np.where(contact, np.minimum(depth, 1.0 + opts.contact), np.inf)
    sib = _sibling_penalty(child, end, par, cost, at, axis_dist, size, sk, opts)
    raw_cost = cost
    cost = cost + sib
    # orphan fallback: the nearest surface among the candidates, per branch
    has_contact = np.zeros(n, bool)
    has_contact[child[contact]] = True
    ground_tol = np.maximum(2.0 * radius, 0.02 * size)
    low_end = np.where(end1[:, 1] < end0[:, 1], 1, 0)
    low_y = np.minimum(end0[:, 1], end1[:, 1])
    # the base: not a branch tip hanging below it (a weeping tree, hierarchy/base.py)
    ground_y = base_height(np.stack([end0[:, 1], end1[:, 1]], axis=1),
                           np.stack([sk.radius0, sk.radius1], axis=1), ground_y)
    near_ground = low_y <= ground_y + ground_tol
    # a stem's ends touch nothing (a branch hanging down to the ground touches its parent)
    ground_touch = np.zeros(n, bool)
    ground_touch[child[contact]] = True
    orphan_edge = ~has_contact[child]
    # nearest by the distance to the axis (a twig at a cone's tip starts on its axis, where
    # the radius has vanished)
    cost = np.where(orphan_edge, ORPHAN_COST + axis_dist / max(size, 1e-12), cost)
    # a stem touches the base; any other branch hangs from what it touches, or from its
    # nearest branch (an orphan), never from the virtual root
    root_cost = np.where(near_ground, np.where(ground_touch, GROUND_TOUCH_COST, 0.0), np.inf)
    if not near_ground.any():
        root_cost[int(np.argmax(radius))] = 0.0
    if forced is not None:
        root_cost = np.where(np.asarray(forced) >= 0, np.inf, root_cost)
    keep = np.isfinite(cost)
    unreached = _unreached(n, par[keep], child[keep], np.isfinite(root_cost))
    if len(unreached):
        # out of reach of every stem through contacts (a floating branch, or floating ones
        # touching only each other): an orphan edge from the nearest branch that is reached
        sc, se, sp, sd = _nearest_other(caps, end0, end1, unreached,
                                        allowed=~np.isin(np.arange(n), unreached))
        child = np.concatenate([child, sc])
        end = np.concatenate([end, se])
        par = np.concatenate([par, sp])
        orphan_edge = np.concatenate([orphan_edge, np.ones(len(sc), bool)])
        axis_dist = np.concatenate([axis_dist, sd])
        cost = np.concatenate([cost, ORPHAN_COST + sd / max(size, 1e-12)])
        keep = np.isfinite(cost)
        lone = np.setdiff1d(unreached, sc)
        root_cost[lone] = FLOAT_ROOT_COST  # nothing reached exists at all
    # one edge per (parent, child): the cheaper end, but the thick one where both ends are
    # inside the parent (a weeping arm whose tip hangs back onto its parent: Sapling
    # weeping_willow s1, an arm based at its tip opened its junction by 2.7 % of the height)
    end_r = np.where(end == 0, sk.radius0[child], sk.radius1[child])
    other_r = np.where(end == 0, sk.radius1[child], sk.radius0[child])
    inside = np.zeros(len(child), bool)
    inside[:len(contact)] = contact
    # an orphan hangs from its thick end unless its tip is much nearer, or touching
    cost = cost + _orphan_tip_penalty(end_r, other_r, axis_dist, orphan_edge, size)
    thin = inside & (end_r < THICK_END * other_r) & np.isfinite(cost)
    pick = np.where(thin & (cost <= 1.0), cost + 1.0, cost)
    o = np.lexsort((pick, par, child))
    o = o[keep[o]]
    first = np.r_[True, (child[o][1:] != child[o][:-1]) | (par[o][1:] != par[o][:-1])][:len(o)]
    ek = o[first]
    parent_comp, base_end, edge_of = _arborescence(n, par[ek], child[ek], cost[ek], end[ek], ek,
                                                   root_cost, low_end)
    is_root = parent_comp < 0
    e_of = np.maximum(edge_of, 0)
    if len(cost):
        orphan = ~is_root & orphan_edge[e_of]
        chosen_cost = np.where(is_root, root_cost, cost[e_of])
    else:
        orphan = np.zeros(n, bool)
        chosen_cost = root_cost.copy()
    # ambiguity: another candidate parent whose cost is within tolerance of the chosen one
    alt_cost = np.full(n, np.inf)
    alternative = np.full(n, -1, np.int64)
    other = keep & ~orphan_edge & (par != parent_comp[child])
    oo = np.nonzero(other)[0]
    oo = oo[np.lexsort((par[oo], cost[oo], child[oo]))]
    firsts = oo[np.r_[True, child[oo][1:] != child[oo][:-1]]] if len(oo) else oo
    alt_cost[child[firsts]] = cost[firsts]
    alternative[child[firsts]] = par[firsts]
    ambiguous = ~orphan & ~is_root & (alt_cost <= chosen_cost + opts.ambiguity)
    flip = base_end == 1
    # orient polylines base -> tip
    kk = sk.points.shape[1]
    idx = np.where(flip[:, None], (last[:, None] - np.arange(kk)[None, :]), np.arange(kk)[None, :])
    idx = np.clip(idx, 0, last[:, None])
    points = np.take_along_axis(sk.points, idx[..., None], axis=1)
    prad = np.take_along_axis(sk.point_radius, idx, axis=1)
    # a side branch starting where a fork's arm starts: the candidate its angle fits
    st = np.nonzero(sib > 0)[0]
    before = parent_comp
    parent_comp, tied = settle_ties(points, sk.count, np.where(flip, sk.radius1, sk.radius0),
                                    parent_comp, child[st], par[st],
                                    raw_cost[st], chosen_cost, opts.ambiguity)
    if tied.any():
        alternative = np.where(tied, before, alternative)
        ambiguous = ambiguous | tied
    seglen = np.linalg.norm(np.diff(points, axis=1), axis=-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seglen, axis=1)], axis=1)
    r_base = np.where(flip, sk.radius1, sk.radius0)
    r_tip = np.where(flip, sk.radius0, sk.radius1)
    # attachment parameter on the parent: the contact point's arc length on the parent
    base_pt = points[:, 0]
    pc = np.maximum(parent_comp, 0)
    attach_s, _, _ = project_on_polylines(base_pt, pc, points, sk.count, extend=False)
    attach_s = np.where(is_root, 0.0, attach_s)
    # continuations: at the parent's tip, aligned with the parent's last segment
    first_dir = points[:, 1] - points[:, 0]
    first_dir /= np.maximum(np.linalg.norm(first_dir, axis=1), 1e-12)[:, None]
    last_dir = points[rows, last] - points[rows, last - 1]
    last_dir /= np.maximum(np.linalg.norm(last_dir, axis=1), 1e-12)[:, None]
    cosang = np.einsum("ij,ij->i", first_dir, last_dir[pc])
    plen = cum[rows, last][pc]
    near_tip = attach_s >= plen - np.maximum(2.0 * r_tip[pc], 0.03 * plen)
    # ... and carrying the tube on: its base about as thick as the parent's tip, which is
    # open (a cone closing to a point, as an evergreen's leader, grows side twigs there)
    carries = (r_base >= 0.5 * r_tip[pc]) & (r_tip[pc] >= 0.1 * r_base[pc])
    cand = ~is_root & near_tip & carries & (cosang >= np.cos(np.radians(opts.continuation_angle)))
    if forced is not None:
        cand &= np.asarray(forced) < 0
    continuation = np.zeros(n, bool)
    ci = np.nonzero(cand)[0]
    if len(ci):
        o = np.lexsort((-cosang[ci], pc[ci]))
        ci = ci[o]
        firsts = np.r_[True, pc[ci][1:] != pc[ci][:-1]]
        continuation[ci[firsts]] = True
    # depth in the tree; order: parents first, then larger radius, then lower
    depth_t = np.zeros(n, np.int64)
    for _ in range(n + 1):
        nxt = np.where(parent_comp >= 0, depth_t[pc] + 1, 0)
        if np.array_equal(nxt, depth_t):
            break
        depth_t = nxt
    low = np.minimum(end0[:, 1], end1[:, 1])
    order = np.lexsort((rows, low, -np.round(radius / max(size, 1e-12) * 1e7), depth_t))
    rank = np.empty(n, np.int64)
    rank[order] = rows
    new_parent = np.where(parent_comp >= 0, rank[pc], -1)[order]
    cont = continuation[order]
    level = np.zeros(n, np.int64)
    inc = np.where(cont, 0, 1)
    for _ in range(n + 1):
        nxt = np.where(new_parent >= 0, level[np.maximum(new_parent, 0)] + inc, 0)
        if np.array_equal(nxt, level):
            break
        level = nxt
    alt = np.where(alternative >= 0, rank[np.maximum(alternative, 0)], -1)[order]
    return {
        "order": order, "rank": rank, "flip": flip[order], "parent": new_parent,
        "level": level, "continuation": cont, "attach_s": attach_s[order],
        "orphans": int(orphan.sum()), "orphan": orphan[order], "points": points[order],
        "count": sk.count[order], "cum": cum[order], "length": sk.length[order],
        "radius": r_base[order], "radius_tip": r_tip[order], "point_radius": prad[order],
        "ambiguous": ambiguous[order], "alternative": alt,
    }
