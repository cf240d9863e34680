"""Even out the blended wind data of a welded trunk over its mesh, so no trunk edge stretches.

The weld blend (``wind/weld_blend.py``) eases each cut piece from its parent's data into its
own over a band, as a function of the geodesic distance from the cut.  That ramp is smooth
along the geodesic, not over the mesh: where a cut is slanted, a ring's vertices sit at
different distances and take different weights, and where the band is one or two coarse
edges wide the weight steps across a single edge.  The weight of a level is the point's
arc length along the level's bending rod (docs/wind.md, "Branch bend"), so two ends of an
edge whose weights differ by ``dw`` move like rod points ``dw L`` apart: on a short edge the
length change is ``~ dw L / l``.  On the 48 welded ez-tree trees, 1 331 trunk edges changed
by more than 5 % at strength 3, most of them a step of one level's weight with both ends on
the same branch (docs/pipeline.md, "Limits").  Two passes, on welded trees only:

1. **Bands** (:func:`smooth_bands`): the data of every vertex of a cut piece within
   :data:`SMOOTH_BANDS` blend widths of its cut (not on the cut itself: there it matches the
   parent's surface) are replaced by the minimiser of

       E = sum over edges e = (a, b) of |q_a - q_b|^2 / l_e^2
           + sum over free vertices i of lambda_i |q_i - q_i^blend|^2

   with every other vertex fixed (the discrete Dirichlet energy of the data's gradient, each
   edge's term its relative change squared; ``lambda_i`` = :data:`CUT_ANCHOR` ``(1 - t)^``
   :data:`CUT_ANCHOR_POWER` times the vertex's own edge weights, ``t`` its blend parameter,
   so that near the cut it keeps the blend's flat start; a micro edge, shorter than
   :data:`MICRO_EDGE` of the height, to a fixed vertex is left out of that sum, so that it
   ties the free end to the fixed one instead of raising the anchor with its own
   ``1 / l^2``), per level: ``q`` = the weight where both ends
   share the level's branch row; an edge whose ends have different rows there pulls each
   free end's weight towards 0 (their motions at that level cannot agree unless neither
   sways); the curve offsets as centre points ``x - C`` (the offsets hold each vertex's
   place in its cross-section, :func:`vegbake.wind.curve.curve_offsets`) over edges of one
   row.  One sparse solve per level and kind (scipy ``splu``).
2. **Micro edges** (:func:`merge_micro`): the ends of edges shorter than
   :data:`MICRO_EDGE` of the tree height whose rows agree and whose weights differ by at
   most :data:`MICRO_STEPS` 16-bit steps take one set of weights and centres (the cluster's
   mean): the weights are written as 16-bit codes (``quantize_weights``), and two ends of a
   0.2 mm edge a code apart changed its length by 15 % (oak_large_s23399).

Measured on the 48 joined trees (bench/bench_welded.py, docs/pipeline.md): worst trunk edge
median 11.6 -> 6.0 %, trees within 5 % 8 -> 21.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from ..tree import Branches

__all__ = ["smooth_welds", "smooth_bands", "merge_micro", "mesh_edges", "SMOOTH_BANDS",
           "MICRO_EDGE", "MICRO_STEPS", "CUT_ANCHOR", "CUT_ANCHOR_POWER"]

#: Vertices within this many blend widths of their cut are smoothed (48 joined trees: 2
#: against 3, anchored: trees within 5 % 21 / 20, junctions within 0.1 % 34 / 32, stretch
#: within 1 % 37 / 34; unanchored with weights 1 / l^3, 1 / 2 / 3 widths: 25 / 26 / 24).
SMOOTH_BANDS = 2.0
#: Edges shorter than this share of the tree height ... (and such an edge from a free vertex
#: to a fixed one does not count in the free vertex's anchor: counted, a 0.7 mm edge between
#: a child's cut vertex and its parent's band vertex raised that vertex's anchor with its own
#: 1 / l^2, the two ends kept level weights 0.05 apart and the edge changed by 1189 % at
#: strength 3 on oak_medium_s35729, 15.4 % left out; all micro edges left out, or every edge
#: under 2e-3 / 3e-3 of the height: trees within 5 % 21 -> 23, but ash_medium_s36330's
#: junction 0.09998 -> 0.1001 % of the height, and under 3e-3 the skinned aspen's 0.096 ->
#: 0.110 %, over the target)
MICRO_EDGE = 1e-3
#: ... whose weights differ by at most this many 16-bit steps share their data.
MICRO_STEPS = 2
#: Pull of a free vertex towards its blended data, relative to its edges' weight:
#: ``CUT_ANCHOR (1 - t)^CUT_ANCHOR_POWER`` at blend parameter ``t`` (30 at the cut, 3.5 at
#: ``t = 0.3``, 0.5 at 0.5, 0.02 at 0.7).  Without it the fill ran linearly out of the cut
#: where the blend starts flat, and the Sapling quaking aspen's skinned junctions left its
#: parent's surface by 0.56 % of the height (0.10 % blended only); with it 0.11 %
#: (docs/pipeline.md, "The blend evened out over the mesh").
CUT_ANCHOR = 30.0
CUT_ANCHOR_POWER = 6
#: Least pull (keeps a free vertex with no usable edge at its value).
_ANCHOR = 1e-9


def mesh_edges(faces) -> np.ndarray:
    """Unique undirected edges of a triangle mesh, (e, 2) int64, lower index first."""
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def smooth_welds(br: Branches, positions, faces, weights, rows, curve, blend_width,
                 height: float):
    """Both passes of the module docstring over a welded trunk's blended data.

    Parameters
    ----------
    br : Branches
        With ``weld_dist``.
    positions : (n, 3) float
    faces : (f, 3) int
    weights : (n, 4) float
    rows : (n, 4) int
        Branch-table row per level, -1 for none.
    curve : (n, 4, 3) float
    blend_width : (b,) float
        The blend's width per branch (:func:`vegbake.wind.weld_blend.blend_length`).
    height : float
        Tree height (the micro-edge scale).

    Returns
    -------
    weights : (n, 4) float64
    curve : (n, 4, 3) float64
    counts : dict
        ``{"weld_smoothed_vertices": int, "weld_micro_merged": int}``.
    """
    vb = br.vertex_branch
    d = br.weld_dist
    free = (np.isfinite(d) & (br.parent[vb] >= 0) & (d > 0)
            & (d < SMOOTH_BANDS * np.asarray(blend_width)[vb]))
    edges = mesh_edges(faces)
    # near its cut a vertex keeps (nearly) its blended data: the blend's own ramp
    u = np.clip(d[free] / np.maximum(np.asarray(blend_width, np.float64)[vb[free]], 1e-30), 0, 1)
    t = u * u * (3.0 - 2.0 * u)
    weights, curve = smooth_bands(positions, edges, free, weights, rows, curve,
                                  anchor=CUT_ANCHOR * (1.0 - t) ** CUT_ANCHOR_POWER,
                                  anchor_len=MICRO_EDGE * height)
    weights, curve, merged = merge_micro(positions, edges, weights, rows, curve,
                                         MICRO_EDGE * height, MICRO_STEPS / 65535.0)
    return weights, curve, {"weld_smoothed_vertices": int(free.sum()),
                            "weld_micro_merged": merged}


def smooth_bands(positions, edges, free, weights, rows, curve, anchor=None, anchor_len=None):
    """Minimise the energy of the module docstring over the ``free`` vertices.

    ``anchor`` (f,) float: ``lambda_i / sum of the vertex's edge weights`` per free vertex
    (default: the least, ``_ANCHOR``); ``anchor_len`` float: an edge shorter than this to a
    fixed vertex is left out of that sum (where that leaves a vertex none, all count).

    Parameters
    ----------
    positions : (n, 3) float
    edges : (e, 2) int
        :func:`mesh_edges`.
    free : (n,) bool
    weights : (n, 4) float
    rows : (n, 4) int
    curve : (n, 4, 3) float

    Returns
    -------
    weights : (n, 4) float64
        In [0, 1]; 0 where a vertex has no row.
    curve : (n, 4, 3) float64
    """
    pos = np.asarray(positions, np.float64)
    free = np.asarray(free, bool)
    rows = np.asarray(rows, np.int64)
    weights = np.asarray(weights, np.float64).copy()
    curve = np.asarray(curve, np.float64).copy()
    fi = np.nonzero(free)[0]
    if not len(fi):
        return weights, curve
    e = np.asarray(edges, np.int64)
    e = e[free[e[:, 0]] | free[e[:, 1]]]
    l2 = np.einsum("ij,ij->i", pos[e[:, 0]] - pos[e[:, 1]], pos[e[:, 0]] - pos[e[:, 1]])
    e, l2 = e[l2 > 0], l2[l2 > 0]
    a, b = e[:, 0], e[:, 1]
    g = 1.0 / l2
    # edges that count in a free end's anchor: not a micro edge to a fixed vertex
    counts = [np.ones(len(l2), bool)] * 2 if anchor_len is None else \
        [(l2 >= anchor_len * anchor_len) | (free[other]) for other in (b, a)]
    idx = np.full(len(pos), -1, np.int64)
    idx[fi] = np.arange(len(fi))
    ia, ib = idx[a], idx[b]
    m = len(fi)

    def solve(link, pull, values):
        """Free vertices' values (m, c): edges ``link`` tie their ends' values, edges
        ``pull`` pull each free end towards 0; fixed ends enter as data."""
        gl, gp = np.where(link, g, 0.0), np.where(pull, g, 0.0)
        diag, scale = np.zeros(m), np.zeros(m)   # all of a vertex's edges; those its anchor counts
        for i, c in zip((ia, ib), counts):
            s = i >= 0
            np.add.at(diag, i[s], gl[s] + gp[s])
            s &= c
            np.add.at(scale, i[s], gl[s] + gp[s])
        anc = _ANCHOR if anchor is None else np.maximum(anchor, _ANCHOR)
        scale = np.where(scale > 0, scale, diag)
        anchor_ = np.where(diag > 0, anc * scale, 1.0)
        both = link & (ia >= 0) & (ib >= 0)
        A = sparse.csc_matrix((np.concatenate([diag + anchor_, -gl[both], -gl[both]]),
                               (np.concatenate([np.arange(m), ia[both], ib[both]]),
                                np.concatenate([np.arange(m), ib[both], ia[both]]))),
                              shape=(m, m))
        rhs = anchor_[:, None] * values[fi]
        for i, j, other in ((ia, ib, b), (ib, ia, a)):
            s = link & (i >= 0) & (j < 0)
            np.add.at(rhs, i[s], gl[s, None] * values[other[s]])
        return splu(A).solve(rhs)

    for k in range(weights.shape[1]):
        same = rows[a, k] == rows[b, k]
        own = rows[:, k] >= 0
        weights[fi, k] = solve(same, ~same, np.where(own, weights[:, k], 0.0)[:, None])[:, 0]
        centre = pos - curve[:, k]
        curve[fi, k] = pos[fi] - solve(same & (rows[a, k] >= 0), np.zeros(len(a), bool),
                                       centre)
    weights[rows < 0] = 0.0
    curve[rows < 0] = 0.0
    np.clip(weights, 0.0, 1.0, out=weights)
    return weights, curve


def merge_micro(positions, edges, weights, rows, curve, tol_len: float, tol_w: float):
    """One set of weights and centres for each cluster of micro edges (module docstring).

    Parameters
    ----------
    positions : (n, 3) float
    edges : (e, 2) int
    weights : (n, 4) float
    rows : (n, 4) int
    curve : (n, 4, 3) float
    tol_len : float
        Edges shorter than this join their ends ...
    tol_w : float
        ... where every level's weights differ by at most this and the rows agree.

    Returns
    -------
    weights : (n, 4) float64
    curve : (n, 4, 3) float64
    merged : int
        Vertices in clusters of two or more.
    """
    pos = np.asarray(positions, np.float64)
    rows = np.asarray(rows, np.int64)
    weights = np.asarray(weights, np.float64).copy()
    curve = np.asarray(curve, np.float64).copy()
    e = np.asarray(edges, np.int64)
    a, b = e[:, 0], e[:, 1]
    ok = ((np.linalg.norm(pos[a] - pos[b], axis=1) < tol_len)
          & np.all(rows[a] == rows[b], axis=1)
          & np.all(np.abs(weights[a] - weights[b]) <= tol_w, axis=1))
    if not ok.any():
        return weights, curve, 0
    n = len(pos)
    nc, lab = connected_components(sparse.coo_matrix(
        (np.ones(int(ok.sum())), (a[ok], b[ok])), shape=(n, n)), directed=False)
    cnt = np.bincount(lab, minlength=nc).astype(np.float64)
    multi = np.nonzero(cnt[lab] > 1)[0]
    lm = lab[multi]
    for k in range(weights.shape[1]):
        weights[multi, k] = (np.bincount(lab, weights=weights[:, k], minlength=nc) / cnt)[lm]
        centre = pos - curve[:, k]
        for j in range(3):
            mean = np.bincount(lab, weights=centre[:, j], minlength=nc) / cnt
            curve[multi, k, j] = pos[multi, j] - mean[lm]
    curve[rows < 0] = 0.0
    return weights, curve, int(len(multi))
