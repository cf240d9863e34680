"""Where a welded trunk stands: the base its geodesic distance is taken from.

ez-tree's Bush 1 and Bush 2 grow their stems from a trunk stub 0.1 m tall and about twice as
wide as any stem, each stem starting on the stub's axis, its base cap poking out below the
stub.  From the lowest vertex alone (a stem's cap) the level sets of ``welded.py`` climbed
that stem, which carried the base on: the stub had no piece of its own, and the other stems
hung from the first (bush_2_s1: 6 of 10) or were cut in two.  Where the first level sets from
the whole base (:func:`base_vertices`) leave it as two or more loops about as wide as each
other within its radius (:func:`geodesic_from_base`), the distance is taken from the whole
base, each arm starts a branch hung from the base's piece (the stub), the base's vertices on
a stem's tube join that stem (:func:`base_to_stems`) and any branch touching the base hangs
from it (:func:`stems_on_base`).  Any other trunk keeps its lowest vertex as
the source, as before.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from ..geometry.capsules import segment_distance

__all__ = ["base_vertices", "geodesic_from_base", "base_to_stems", "stems_on_base", "BASE_TOL",
           "STEM_TUBE"]

#: The base: a component's vertices this share of its height above its lowest one.
BASE_TOL = 0.005
#: A base vertex within this of a stem's radius from the stem's axis is on its tube.
STEM_TUBE = 0.5


def _extent(x, lab, n_lab, axes=(0, 1, 2)):
    """Bounding-box diagonal of each label's points over ``axes``, (n_lab,) float64."""
    ext = np.zeros(n_lab)
    for i in axes:
        a = np.full(n_lab, np.inf)
        b = np.full(n_lab, -np.inf)
        np.minimum.at(a, lab, x[:, i])
        np.maximum.at(b, lab, x[:, i])
        ext += (b - a) ** 2
    return np.sqrt(ext)


def geodesic_from_base(positions_w, comp_w, graph, vc, n_comp, h, ratio, edges, faces, foot):
    """Geodesic distance from each candidate component's base.

    The level sets from the whole base (:func:`base_vertices`) are split into their loops
    up to the radius of the widest loop of the first one (the base's ring) from the base;
    where one of these levels has two or more loops at least ``ratio`` as wide as its widest
    (mean distance of their crossing points from their centre: stems leaving the base), the
    component is a **multi-stem base** and its distance is taken from the whole base;
    otherwise from ``foot`` (``welded.base_sources``: the lowest vertex of its foot).

    Parameters
    ----------
    positions_w : (w, 3) float
    comp_w : (w,) int
    graph : (w, w) sparse
        Welded edge graph weighted by length.
    vc : (v,) int
        The candidate components' vertices.
    n_comp : int
    h : float
        Level spacing.
    ratio : float
        ``MAIN_RATIO`` of ``welded.py``.
    edges : (e, 2) int
        Edges of the candidate faces, smaller id first, sorted (``welded.py``).
    faces : (m, 3) int
        The candidate faces.
    foot : (k,) int
        One source vertex per candidate component (``welded.base_sources``), used where the
        component is not a multi-stem base.

    Returns
    -------
    f : (w,) float64
        0 where unreached.
    pred : (w,) int
        Dijkstra predecessors.
    multi : (n_comp,) bool
        Components whose distance is taken from the whole base.
    near_base : (w,) bool
        Their vertices within :data:`BASE_TOL` of their height above their lowest one.
    reach : (n_comp,) float64
        Their base ring's radius (0 elsewhere): the junctions within it of the base are the
        base's (``welded.py``).
    """
    cv = comp_w[vc]
    base, band_c = base_vertices(positions_w[vc], cv, n_comp, graph[vc][:, vc])
    fm = csgraph.dijkstra(graph, directed=False, indices=vc[base], min_only=True)
    fm = np.where(np.isfinite(fm), fm, 0.0)
    # the loops of the first levels only (f clipped): the base's radius on level 1, then
    # every level within that radius of the base
    multi = np.zeros(n_comp, bool)
    reach = np.zeros(n_comp)
    ring = _level_loops(positions_w, comp_w, fm, h, 1, edges, faces, n_comp)
    if ring is not None:
        reach = ring[2]
        k = int(np.ceil(reach.max() / h))
        lv = _level_loops(positions_w, comp_w, fm, h, max(k, 1), edges, faces, n_comp)
        lc, level, rad = lv[0], lv[1], lv[3]
        near = level * h <= reach[lc]
        key = lc * (k + 1) + level
        widest = np.zeros(n_comp * (k + 1))
        np.maximum.at(widest, key[near], rad[near])
        wide = near & (rad >= ratio * widest[key])
        per_level = np.bincount(key[wide], minlength=len(widest)).reshape(n_comp, k + 1)
        multi = per_level.max(axis=1) >= 2
    # the foot's lowest vertex of the others
    src = np.where(multi[cv], base, np.isin(vc, foot))
    f, pred, _ = csgraph.dijkstra(graph, directed=False, indices=vc[src], min_only=True,
                                  return_predecessors=True)
    near_base = np.zeros(len(positions_w), bool)
    near_base[vc] = band_c & multi[cv]
    return np.where(np.isfinite(f), f, 0.0), pred, multi, near_base, np.where(multi, reach, 0.0)


def _level_loops(positions_w, comp_w, f, h, k, edges, faces, n_comp):
    """The loops of levels ``1 .. k`` of ``f`` (``welded_levels.levels_graph`` of ``f``
    clipped below level ``k + 1``): ``(component, level, widest (n_comp,) radius,
    radius)`` per loop, or None where there is none."""
    from .welded_levels import levels_graph

    node_edge, node_level, loop, n_loops, _, _ = levels_graph(np.minimum(f, (k + 0.5) * h), h,
                                                             edges, faces)
    if not n_loops:
        return None
    a, b = edges[node_edge, 0], edges[node_edge, 1]
    c = node_level * h
    t = np.clip((c - f[a]) / np.where(f[b] != f[a], f[b] - f[a], 1.0), 0.0, 1.0)
    xp = positions_w[a] + t[:, None] * (positions_w[b] - positions_w[a])
    cnt = np.maximum(np.bincount(loop, minlength=n_loops), 1)
    cen = np.stack([np.bincount(loop, weights=xp[:, i], minlength=n_loops)
                    for i in range(3)], axis=-1) / cnt[:, None]
    rad = np.bincount(loop, weights=np.linalg.norm(xp - cen[loop], axis=1),
                      minlength=n_loops) / cnt
    lc = np.zeros(n_loops, np.int64)
    lc[loop] = comp_w[a]
    level = np.zeros(n_loops, np.int64)
    level[loop] = node_level
    widest = np.zeros(n_comp)
    np.maximum.at(widest, lc, rad)
    return lc, level, widest, rad


def base_vertices(x, comp, n_comp, graph):
    """The geodesic sources of each component: its base.

    The base is the vertices within :data:`BASE_TOL` of the component's height above its
    lowest one (ez-tree Bush 2: the trunk's stub and the ten stems' base caps poking out
    below it; from its lowest vertex alone, a stem's cap, the level sets climbed that stem
    and it carried the base on), the connected part of them that is widest (a branch tip
    hanging down as low, ez-tree Pine Small's 7 m from the trunk, is not the base).

    Parameters
    ----------
    x : (v, 3) float
        Candidate vertices.
    comp : (v,) int
        Their component.
    n_comp : int
    graph : (v, v) sparse
        Their edge graph.

    Returns
    -------
    base : (v,) bool
    band : (v,) bool
        Every vertex within :data:`BASE_TOL` of its component's height above its lowest one.
    """
    y = x[:, 1]
    lo = np.full(n_comp, np.inf)
    hi = np.full(n_comp, -np.inf)
    np.minimum.at(lo, comp, y)
    np.maximum.at(hi, comp, y)
    near = np.nonzero(y <= lo[comp] + BASE_TOL * (hi - lo)[comp])[0]
    _, lab = csgraph.connected_components(graph[near][:, near], directed=False)
    # the widest part per component: horizontal bounding-box diagonal
    n_lab = int(lab.max()) + 1
    ext = _extent(x[near], lab, n_lab, (0, 2))
    lc = np.zeros(n_lab, np.int64)
    lc[lab] = comp[near]
    o = np.lexsort((-ext, lc))
    best = o[np.r_[True, lc[o][1:] != lc[o][:-1]]]
    out = np.zeros(len(y), bool)
    out[near[np.isin(lab, best)]] = True
    band = np.zeros(len(y), bool)
    band[near] = True
    return out, band


def base_to_stems(x, vbranch, vbranch_of_loop, par, stem_arm, cen, arm_dir, arm_r, new_id,
                  dir_radii):
    """A base vertex on a stem's tube joins the stem, (v,) int64 branches.

    Below its first level set a stem leaving a multi-stem base has no loop, so its lowest
    vertices (where it meets the base, its base cap poking out below it) went to the base's
    piece, and with them its first ring section's triangles (ez-tree Bush 2: one section of
    4.8 m; the base's piece held more of the stems' area than of the trunk's stub).  A vertex
    of the base whose distance from a stem's axis (its first loop's centre, along its direction,
    ``dir_radii`` of its radii either way) is its radius within :data:`STEM_TUBE` of it is on
    that stem's tube: the stem's.  The base's own surface lies outside its stems' tubes.

    Parameters
    ----------
    x : (v, 3) float
    vbranch : (v,) int64
        Branch of each vertex.
    vbranch_of_loop : (l,) int64
        Branch of each loop.
    par, cen, arm_dir, arm_r, new_id : (l,) per loop
    stem_arm : (l,) bool
        Loops that start a branch at a multi-stem base (on a loop of the base's branch).
    dir_radii : float
        The axis's half length, in the stem's radii.
    """
    arms = np.nonzero(stem_arm)[0]
    out = vbranch.copy()
    stem_of = vbranch_of_loop[par[arms]]
    for b in np.unique(stem_of):
        a = arms[stem_of == b]
        v = np.nonzero(vbranch == b)[0]
        if not len(v):
            continue
        half = (dir_radii * arm_r[a])[:, None] * arm_dir[a]
        d, _ = segment_distance(x[v][:, None], (cen[a] - half)[None], (cen[a] + half)[None])
        off = np.abs(d / np.maximum(arm_r[a], 1e-30)[None] - 1.0)
        j = np.argmin(off, axis=1)
        on = off[np.arange(len(v)), j] <= STEM_TUBE
        out[v[on]] = new_id[a[j[on]]]
    return out


def stems_on_base(bpar, vbranch, near, comp, base_branch, base_comp, n_comp, base_centre=None,
                  reach=None, started=None, start_cen=None, start_dir=None, start_comp=None):
    """A branch that touches a multi-stem base hangs from the base, (b,) int64 parents.

    A stem whose base lies inside its siblings and the stub (ez-tree Bush 2: the stems'
    bases overlap on the stub's axis) may meet the welded surface first where it crosses
    the trunk's continuation, a metre up: its level sets start there, on a sibling, and it
    hung from that sibling (bush_2_s2: 6 of 10 stems), its vertices at the base moving with
    the sibling beside stems that move with the base (bush_2_s45590: a 2.6 mm edge there
    changed by 296 %).  A cut branch with a vertex within :data:`BASE_TOL` of the base
    hangs from the base's branch.

    Parameters
    ----------
    bpar : (b,) int64
        Branch each branch was cut from (-1: none).
    vbranch, near, comp : (v,)
        Branch of each candidate vertex, whether it lies near a multi-stem base, component.
    base_branch, base_comp : (c,) int64
        The base loops' branches and components.
    n_comp : int
    base_centre : (n_comp, 3) float, optional
        Centroid of each component's vertices near its base.
    reach : (n_comp,) float, optional
        The base ring's radius (0: not a multi-stem base).
    started, start_cen, start_dir, start_comp : (s,), optional
        The branches started at junctions: branch, first loop's centre, direction on,
        component.
    """
    touch = np.zeros(len(bpar), bool)
    touch[vbranch[near]] = True
    root = np.full(n_comp, -1, np.int64)
    root[base_comp] = base_branch
    bc = np.full(len(bpar), -1, np.int64)
    bc[vbranch] = comp
    move = touch & (bpar >= 0) & (bc >= 0)
    if started is not None and len(started):
        # ... and so does one whose axis, followed back down, runs into the base's middle
        # (within half its ring's radius): the trunk's continuation, which leaves the stems'
        # tubes 0.9 m up on Bush 2
        rel = base_centre[start_comp] - start_cen
        t = np.einsum("ij,ij->i", rel, start_dir)
        miss = np.linalg.norm(rel - t[:, None] * start_dir, axis=1)
        back = (t < 0) & (miss <= 0.5 * reach[start_comp]) & (reach[start_comp] > 0)
        move[started[back]] = True
        move &= (bpar >= 0) & (bc >= 0)
    out = bpar.copy()
    out[move] = root[bc[move]]
    return out
