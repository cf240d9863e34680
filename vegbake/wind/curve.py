"""Curve offsets: where a curved branch's centre line leaves the straight rod (docs/wind.md,
"Curved branches").

The bend (:func:`vegbake.wind.animate.rod_bend`) turns the tangent at arc length ``s`` by
``u(s) = beta w(s)^m`` (``m = b - 1``) about ``n = A x dir``, and moves a point by where a
*straight* rod along the axis ``A`` would put it.  An inextensible rod along the real centre
line ``c(s)`` with tangent ``t(s)`` moves by ``int_0^s (R(u(s')) - I) t(s') ds'``; the
difference is ``int_0^s (R(u) - I) (t - A) ds'``.  To first order in ``u`` that is
``beta n x E(s)`` with

    E(s) = int_0^s w(s')^m (t(s') - A) ds'

and the shaders add ``(R(u(s)) - I) C`` with the *curve offset* ``C = E(s) / w(s)^m``: the
first order exactly, the full rotation for a rigid turn (``m = 0``: ``C = c(s) - c(0) - s A``)
and bounded everywhere.  Each vertex carries one ``C`` per level: its own level's at its arc
length, its ancestors' at the attachment point (a child rides on its parent's bent centre
line, as the weights do).  Along a straight branch ``C = 0``.
"""

from __future__ import annotations

import numpy as np

from ..tree import MAX_LEVELS, Branches
from .weights import _propagate, skeleton_segment

__all__ = ["CurveTable", "curve_table", "curve_offsets", "centre_point", "tree_curve_table",
           "quantize_curve", "curve_scale", "CURVE_CODE"]

#: Largest code of the 16-bit curve offsets (normalised SHORT: value = code / 32767 * scale).
CURVE_CODE = 32767


class CurveTable:
    """``E`` at every skeleton point, with what is needed to evaluate ``C`` anywhere.

    Attributes
    ----------
    e : (b, k, 3) float64
        ``E`` at each skeleton point, from the chain's base.
    delta : (b, k - 1, 3) float64
        ``t - A`` of each skeleton segment.
    w : (b, k) float64
        The branch's own weight at each skeleton point.
    m : (b,) float64
        ``bend - 1`` of the branch's level.
    norm : (b,) float64
        The level's weight normaliser ``L``.
    att : (b, 4, 3) float64
        The curve offsets every vertex of the branch inherits from its ancestors.
    att_point : (b, 4, 3) float64
        Per ancestor level, the ancestor's centre-line point at the attachment (the point a
        vertex's cross-section offset is taken from at that level).
    att_level : (b, 4) bool
        The ancestor levels of each branch (where ``att`` and ``att_point`` hold).
    """

    def __init__(self, br: Branches, e, delta, w, m, norm, att, offset):
        self.br, self.e, self.delta, self.w, self.m = br, e, delta, w, m
        self.norm, self.att, self.offset = norm, att, offset
        b = br.n_branches
        self.att_point = np.zeros((b, MAX_LEVELS, 3))
        self.att_level = np.zeros((b, MAX_LEVELS), bool)


def _own_e(t: CurveTable, branch, s):
    """``E`` of the branch's own level at arc lengths ``s``, and the weight there.

    Returns
    -------
    e : (l, 3) float64
    w : (l,) float64
    """
    br = t.br
    branch = np.asarray(branch, np.int64)
    s = np.asarray(s, np.float64)
    if not len(branch):
        return np.zeros((0, 3)), np.zeros(0)
    # the segment of each point, in blocks: memory linear in the points (a (l, k) gather
    # of a 1 M-triangle branch was 29 GiB)
    hi, _, s_lo, _ = skeleton_segment(br.skeleton_s, s, branch)
    lo = hi - 1
    m = t.m[branch]
    w = np.clip((t.offset[branch] + s) / t.norm[branch], 0.0, 1.0)
    w_lo = t.w[branch, lo]
    # within a segment t - A is constant and w linear in s: the integral is exact
    part = t.norm[branch] / (m + 1.0) * (w ** (m + 1.0) - w_lo ** (m + 1.0))
    part = np.where(s > s_lo, part, 0.0)
    return t.e[branch, lo] + part[:, None] * t.delta[branch, lo], w


def _as_offset(e, w, m):
    """``C = E / w^m`` (0 where ``w`` is 0)."""
    wm = np.power(np.maximum(w, 1e-30), m)
    return np.where((w > 1e-6)[:, None], e / np.maximum(wm, 1e-30)[:, None], 0.0)


def _own_curve(t: CurveTable, branch, s):
    """``C`` of the branch's own level at arc lengths ``s``: (l, 3) float64."""
    e, w = _own_e(t, branch, s)
    return _as_offset(e, w, t.m[np.asarray(branch, np.int64)])


def curve_table(br: Branches, offset, level_length, bend, axis, att_weights=None) -> CurveTable:
    """Build the table of a hierarchy.

    Parameters
    ----------
    br : Branches
    offset : (b,) float
        Arc length of the chain before each branch (:func:`vegbake.wind.weights.chains`).
    level_length : (4,) float
        Weight normaliser per level.
    bend : sequence of 4 float
        The bend exponent per level the offsets are made for (the extension's defaults).
    axis : (b, 3) float
        The bend axis ``A`` each branch's own level uses (its row's quaternion Z); any value
        for branches of level >= 4.
    att_weights : (b, 4) float, optional
        The weights each branch inherits at its attachment (``att`` of
        :func:`vegbake.wind.weights.vertex_weights`).  A child's offset is then
        ``lerp(E_lo, E_hi) / w_att^m`` between the parent's two skeleton points, the blend the
        GPU draws the parent's surface with, so the child's base moves with that surface to
        first order (else: ``E`` and the weight at the attachment itself).
    """
    b = br.n_branches
    lv = np.minimum(br.level, MAX_LEVELS - 1)
    own = br.level < MAX_LEVELS
    offset = np.asarray(offset, np.float64)
    m = np.asarray(bend, np.float64)[lv] - 1.0
    norm = np.maximum(np.asarray(level_length, np.float64)[lv], 1e-12)
    sk = np.asarray(br.skeleton, np.float64)
    ss = np.asarray(br.skeleton_s, np.float64)
    w = np.clip((offset[:, None] + ss) / norm[:, None], 0.0, 1.0)
    seg = np.diff(sk, axis=1)
    ls = np.linalg.norm(seg, axis=2)
    tan = seg / np.maximum(ls, 1e-30)[..., None]
    delta = np.where((ls > 1e-30)[..., None], tan - np.asarray(axis, np.float64)[:, None], 0.0)
    iw = norm[:, None] / (m[:, None] + 1.0) * (w[:, 1:] ** (m[:, None] + 1.0)
                                               - w[:, :-1] ** (m[:, None] + 1.0))
    local = np.concatenate([np.zeros((b, 1, 3)), np.cumsum(iw[..., None] * delta, axis=1)], axis=1)
    par = np.maximum(br.parent, 0)
    cont = br.continuation & (br.parent >= 0)
    table = CurveTable(br, local, delta, w, m, norm, np.zeros((b, MAX_LEVELS, 3)), offset)

    # a continuation's E runs on from its parent's at the joint (same logical branch)
    def start_step(e0):
        table.e = local + e0[:, None, :]
        at_joint, _ = _own_e(table, par, br.attach_s)
        return np.where(cont[:, None], at_joint, 0.0)

    e0 = _propagate(br.parent, np.zeros((b, 3)), start_step)
    table.e = local + e0[:, None, :]
    # ancestors' offsets at the attachment, propagated like the weights
    if att_weights is None:
        at_parent = _own_curve(table, par, br.attach_s)
    else:
        hi, frac, _, _ = skeleton_segment(ss[par], br.attach_s)
        rows = np.arange(b)
        e_att = (1 - frac)[:, None] * table.e[par, hi - 1] + frac[:, None] * table.e[par, hi]
        at_parent = _as_offset(e_att, np.asarray(att_weights, np.float64)[rows, lv[par]], m[par])
    onehot = np.eye(MAX_LEVELS, dtype=bool)[lv[par]] & own[par][:, None]
    set_own = onehot & ~br.continuation[:, None] & (br.parent >= 0)[:, None]

    def att_step(att):
        a = np.where((br.parent >= 0)[:, None, None], att[par], 0.0)
        return np.where(set_own[..., None], at_parent[:, None, :], a)

    table.att = _propagate(br.parent, np.zeros((b, MAX_LEVELS, 3)), att_step)
    # the point a child's vertices turn about with the parent's cross-section there
    # (docs/wind.md, "Cross-sections"): the parent's centre line at the attachment, where the
    # GPU draws its surface as the blend of its two rings around it
    hi, frac, _, _ = skeleton_segment(ss[par], br.attach_s)
    wl = (1 - frac) * table.w[par, hi - 1] ** m[par]
    wh = frac * table.w[par, hi] ** m[par]
    tot = wl + wh
    at_point = (1 - frac)[:, None] * sk[par, hi - 1] + frac[:, None] * sk[par, hi]
    # and by how much: the shaders turn by u(w_att) = beta w_att^m, the surface by the blend
    # of its two rings' turns, lerp(w^m) beta
    if att_weights is None:
        w_att = np.clip((offset[par] + br.attach_s) / norm[par], 0.0, 1.0)
    else:
        w_att = np.asarray(att_weights, np.float64)[np.arange(b), lv[par]]
    w_att_m = w_att ** m[par]
    at_scale = np.where(w_att_m > 1e-12, tot / np.maximum(w_att_m, 1e-12), 1.0)
    # one rigid turn by u(w_att) that moves the child's base point as that blend does: the
    # turn's centre moved along the base's offset (the child keeps its shape; around its base
    # point the gap is (1 - scale) u r, r the child's base radius)
    base = np.asarray(br.base, np.float64)
    at_point = base - at_scale[:, None] * (base - at_point)

    def point_step(pt):
        a = np.where((br.parent >= 0)[:, None, None], pt[par], 0.0)
        return np.where(set_own[..., None], at_point[:, None, :], a)

    def level_step(lev):
        return np.where((br.parent >= 0)[:, None], lev[par], False) | set_own

    table.att_point = _propagate(br.parent, np.zeros((b, MAX_LEVELS, 3)), point_step)
    table.att_level = _propagate(br.parent, np.zeros((b, MAX_LEVELS), bool), level_step)
    return table


def centre_point(br: Branches, branch, s) -> np.ndarray:
    """The skeleton (centre line) point of ``branch`` at arc length ``s``: (l, 3) float64."""
    branch = np.asarray(branch, np.int64)
    hi, frac, _, _ = skeleton_segment(br.skeleton_s, np.asarray(s, np.float64), branch)
    sk = np.asarray(br.skeleton, np.float64)
    return (1 - frac)[:, None] * sk[branch, hi - 1] + frac[:, None] * sk[branch, hi]


def curve_offsets(table: CurveTable, branch, s, positions=None) -> np.ndarray:
    """Curve offsets ``C`` per level of points at arc length ``s`` on ``branch``.

    Each level's offset also holds the point's place in that level's cross-section: at its
    own level ``p - c(s)`` (its offset from the centre line at its arc length), at an
    ancestor level ``p - c_a(s_att)`` (from the ancestor's centre line at the attachment), so
    the bend's rotation ``(R(u) - I) C`` turns each cross-section with its tangent and a child
    with its parent's cross-section (docs/wind.md, "Cross-sections").

    Parameters
    ----------
    positions : (l, 3) float, optional
        The points at rest; default: the centre-line points at ``s`` (skeleton points).

    Returns
    -------
    (l, 4, 3) float32
        0 at levels the point has no branch at.
    """
    br = table.br
    branch = np.asarray(branch, np.int64)
    s = np.asarray(s, np.float64)
    centre = centre_point(br, branch, s)
    p = centre if positions is None else np.asarray(positions, np.float64)
    lev = table.att_level[branch]
    out = table.att[branch] + np.where(lev[..., None], p[:, None, :] - table.att_point[branch],
                                       0.0)
    level = br.level[branch]
    own = level < MAX_LEVELS
    idx = np.nonzero(own)[0]
    out[idx, level[idx]] = (_own_curve(table, branch[idx], s[idx]) + p[idx] - centre[idx])
    return out.astype(np.float32)


def curve_scale(*curves) -> np.ndarray:
    """Per level, the largest |component| of the offsets (1 where a level has none): the
    ``curveScale`` of a ``--compact`` file, (4,) float64 (a float32 value)."""
    top = np.zeros(4)
    for c in curves:
        if len(c):
            # the largest |component| per level (exact in any order: 6x faster axis by axis)
            top = np.maximum(top, np.abs(np.asarray(c)).max(axis=0).max(axis=1))
    return np.where(top > 0, top, 1.0).astype(np.float32).astype(np.float64)


def quantize_curve(*curves):
    """Round curve offsets to 16-bit steps of a per-level scale, as the file holds them.

    Both encodings of the file (FLOAT, and ``--compact``'s normalised SHORT times
    ``curveScale``) then hold the same values, as with the weights.

    Parameters
    ----------
    *curves : (n, 4, 3) float
        The bark's and the leaves' offsets (one scale for all).

    Returns
    -------
    scale : (4,) float64
        Per level, the largest |component| (1 where a level has none).
    quantized : list of (n, 4, 3) float32
        ``round(C / scale * 32767) / 32767 * scale``.
    """
    scale = curve_scale(*curves)
    out = []
    for c in curves:
        code = np.round(np.asarray(c, np.float64) / scale[None, :, None] * CURVE_CODE)
        out.append((np.clip(code, -CURVE_CODE, CURVE_CODE) / CURVE_CODE
                    * scale[None, :, None]).astype(np.float32))
    return scale, out


def tree_curve_table(tree) -> CurveTable:
    """The table of a tree that went through the wind stage (its rows' axes, its extension's
    bend and level lengths)."""
    from .animate import X, Y, decode_packed, quat_rotate
    from .weights import chains, data_rows, vertex_weights

    br, w = tree.branches, tree.wind
    root, offset, chain_length = chains(br)
    row_of_branch, _ = data_rows(br, root)
    _, _, _, att, _ = vertex_weights(br, root, offset, chain_length, row_of_branch,
                                     w.params.get("bend"))
    q, _ = decode_packed(w.packed)
    axis = np.cross(quat_rotate(q, X), quat_rotate(q, Y))
    a = np.tile([0.0, 1.0, 0.0], (br.n_branches, 1))
    has = w.row_of_branch >= 0
    a[has] = axis[w.row_of_branch[has]]
    p = w.params
    return curve_table(br, offset, p["levelLength"], p["bend"], a, att)
