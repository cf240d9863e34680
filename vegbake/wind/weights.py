"""Per-vertex weights and branch rows per hierarchy level (paper §5.1.3).

* A continuation chain is one logical branch: its segments share the chain root's
  level and data row, and the arc length runs on from segment to segment.
* Weights are linear in arc length along the skeleton from 0 at the base, divided
  per level by the longest logical branch of that level, so that branch reaches 1.
* The parent's weights at the attachment point are propagated to every vertex of
  the child (and on to its children).  Levels past 3 carry no own data: such twigs
  inherit their level-3 ancestor's weights at the attachment point and its rows.
"""

from __future__ import annotations

import numpy as np

from ..tree import MAX_LEVELS, Branches

__all__ = ["chains", "data_rows", "vertex_weights", "branch_point_weights"]


def _propagate(parent, init, step):
    """Fixed point of ``x[b] = step(x[parent[b]], b)`` in vectorised passes."""
    x = init.copy()
    for _ in range(len(parent) + 1):
        nxt = step(x)
        if np.array_equal(nxt, x):
            return nxt
        x = nxt
    return x


def chains(br: Branches):
    """Chain root and arc-length offset of each branch.

    Returns
    -------
    root : (b,) int64
        First segment of the branch's continuation chain (itself if none).
    offset : (b,) float64
        Arc length of the chain before this segment.
    chain_length : (b,) float64
        Total arc length of the branch's chain.
    """
    b = br.n_branches
    idx = np.arange(b)
    par = np.maximum(br.parent, 0)
    cont = br.continuation
    root = _propagate(br.parent, idx, lambda r: np.where(cont, r[par], idx))
    offset = _propagate(br.parent, np.zeros(b),
                        lambda o: np.where(cont, o[par] + br.attach_s, 0.0))
    end = offset + br.length
    chain_length = np.zeros(b)
    np.maximum.at(chain_length, root, end)
    return root, offset, chain_length[root]


def data_rows(br: Branches, root: np.ndarray):
    """Rows of the branch table: chain roots of level < 4, by level then index.

    Returns
    -------
    row_of_branch : (b,) int64
        Row of each branch (a continuation shares its chain root's), -1 past level 3.
    row_branch : (r,) int64
        Chain-root branch of each row.
    """
    b = br.n_branches
    is_root = np.arange(b) == root
    has = is_root & (br.level < MAX_LEVELS)
    row_branch = np.nonzero(has)[0]
    row_branch = row_branch[np.lexsort((row_branch, br.level[row_branch]))]
    row_of_root = np.full(b, -1, np.int64)
    row_of_root[row_branch] = np.arange(len(row_branch))
    row_of_branch = np.where(br.level < MAX_LEVELS, row_of_root[root], -1)
    return row_of_branch, row_branch


#: Elements of one block of the segment lookup (points x skeleton length): the memory of
#: :func:`skeleton_segment` stays linear in the number of points whatever the skeleton.
_SEGMENT_BLOCK = 1 << 20


def skeleton_segment(sk, s, branch=None):
    """The skeleton segment holding each arc length, and the position within it.

    Parameters
    ----------
    sk : (m, k) float, or (b, k) float with ``branch``
        Arc lengths of each point's branch skeleton (``Branches.skeleton_s`` rows), or the
        whole ``Branches.skeleton_s`` table when ``branch`` says each point's row.
    s : (m,) float
    branch : (m,) int, optional
        Row of ``sk`` of each point.  Pass the table and this rather than
        ``skeleton_s[branch]``: the (m, k) gather of a million vertices on a skeleton of a
        thousand points is 8 GB; here it is done in blocks of :data:`_SEGMENT_BLOCK`.

    Returns
    -------
    hi : (m,) int64
        Index of the segment's upper skeleton point, in [1, k - 1].
    frac : (m,) float64
        ``(s - s_lo) / (s_hi - s_lo)`` clipped to [0, 1]; 0 on a zero-length segment.
    s_lo, s_hi : (m,) float
        The segment's end arc lengths.
    """
    sk = np.asarray(sk)
    s = np.asarray(s)
    k = sk.shape[1]
    m = len(s)
    hi = np.empty(m, np.int64)
    step = max(1, _SEGMENT_BLOCK // max(k, 1))
    for a in range(0, m, step):
        rows = sk[a:a + step] if branch is None else sk[branch[a:a + step]]
        hi[a:a + step] = np.clip((rows < s[a:a + step, None]).sum(axis=1), 1, k - 1)
    if branch is None:
        rows = np.arange(m)
    else:
        rows = np.asarray(branch, np.int64)
    s_lo, s_hi = sk[rows, hi - 1], sk[rows, hi]
    frac = np.where(s_hi - s_lo > 1e-12,
                    np.clip((s - s_lo) / np.maximum(s_hi - s_lo, 1e-12), 0.0, 1.0), 0.0)
    return hi, frac, s_lo, s_hi


def _surface_attach_weight(br: Branches, offset, norm, bend):
    """The parent's own-level weight at each attachment, matched to its rendered surface.

    A child's base sits between two rings of its parent.  The GPU draws the parent's surface
    there as the linear blend of the two rings' displacements, and a sway term grows as
    ``w ** bend``; the child therefore inherits ``(lerp(w_lo ** b, w_hi ** b)) ** (1 / b)``
    (``b`` = the default bend of the parent's level), so that its base moves exactly with
    the surface it grows from instead of with the parent's axis (a gap of up to ~0.2 % of
    the tree height on coarse ez-tree twigs at strength 3 otherwise).  With ``b = 1`` this
    is the weight at the attachment itself.

    Returns
    -------
    (b,) float64
    """
    par = np.maximum(br.parent, 0)
    lv = np.minimum(br.level, MAX_LEVELS - 1)
    b_exp = np.asarray(bend, np.float64)[lv[par]]
    _, frac, s_lo, s_hi = skeleton_segment(br.skeleton_s[par], br.attach_s)
    w_lo = np.clip((offset[par] + s_lo) / norm[par], 0, 1)
    w_hi = np.clip((offset[par] + s_hi) / norm[par], 0, 1)
    blend = (1 - frac) * w_lo ** b_exp + frac * w_hi ** b_exp
    return np.clip(blend, 0.0, 1.0) ** (1.0 / b_exp)


def vertex_weights(br: Branches, root, offset, chain_length, row_of_branch, bend=None):
    """Weights and rows per trunk vertex.

    Parameters
    ----------
    bend : sequence of 4 float, optional
        Sway exponents per level the attachment weights are matched to
        (:func:`_surface_attach_weight`); None: 1 (the weight at the attachment point).

    Returns
    -------
    weights : (n, 4) float32
    rows : (n, 4) int64
    level_length : (4,) float64
        Normaliser of each level (its longest logical branch; 0 if absent).
    att : (b, 4) float64
        Weights every vertex of each branch inherits (its ancestors' at the attachment).
    brow : (b, 4) int64
        Rows of each branch's ancestor chain (and its own).
    """
    b = br.n_branches
    level = br.level
    lv = np.minimum(level, MAX_LEVELS - 1)
    own = level < MAX_LEVELS
    level_length = np.zeros(MAX_LEVELS)
    for k in range(MAX_LEVELS):
        sel = (level == k)
        if sel.any():
            level_length[k] = chain_length[sel].max()
    norm = np.where(own, level_length[lv], 1.0)
    norm = np.maximum(norm, 1e-12)
    par = np.maximum(br.parent, 0)
    has_parent = br.parent >= 0
    onehot = np.eye(MAX_LEVELS, dtype=bool)[lv] & own[:, None]
    own_w = _surface_attach_weight(br, offset, norm, (1.0,) * MAX_LEVELS if bend is None else bend)

    # weights a vertex of branch p has at arc length s: att[p] with its own level set
    def at_parent(att):
        w = att[par].copy()
        # a continuation keeps its parent's attachment weights (same logical branch)
        set_own = onehot[par] & (~br.continuation)[:, None]
        w = np.where(set_own, own_w[:, None], w)
        return np.where(has_parent[:, None], w, 0.0)

    att = _propagate(br.parent, np.zeros((b, MAX_LEVELS)), at_parent)

    def rows_step(r):
        rr = np.where(has_parent[:, None], r[par], -1)
        return np.where(onehot, row_of_branch[:, None], rr)

    brow = _propagate(br.parent, np.full((b, MAX_LEVELS), -1, np.int64), rows_step)
    w, rows = branch_point_weights(br, br.vertex_branch, br.vertex_s, offset, att, brow,
                                   level_length)
    return w, rows, level_length, att, brow


def branch_point_weights(br: Branches, branch, s, offset, att, brow, level_length):
    """Weights and rows a trunk vertex at arc length ``s`` on ``branch`` would have.

    Parameters
    ----------
    branch : (l,) int
    s : (l,) float
    offset, att, brow, level_length
        From :func:`chains` and :func:`vertex_weights`.

    Returns
    -------
    weights : (l, 4) float32
    rows : (l, 4) int64
    """
    level = br.level[branch]
    own = level < MAX_LEVELS
    lv = np.minimum(level, MAX_LEVELS - 1)
    norm = np.maximum(np.where(own, level_length[lv], 1.0), 1e-12)
    w = att[branch].copy()
    self_w = np.clip((offset[branch] + s) / norm, 0, 1)
    onehot = np.eye(MAX_LEVELS, dtype=bool)[lv] & own[:, None]
    w = np.where(onehot, self_w[:, None], w)
    return w.astype(np.float32), brow[branch]
