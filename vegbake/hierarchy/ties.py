"""Ties between a fork's arm and the branch it leaves: settled by the branching angle.

Where a fork's arm A leaves its parent X at a point P, a side branch L that starts at P too
sits as deeply in X (which passes through P) as in A's base (which starts there): the depth
cannot tell whether L grows from X or from A, and the sibling rule
(:func:`parents._sibling_penalty`) hangs it from X, the branch passing through.  Blender's
Sapling starts side branches of both at such points (measured on douglas_fir seed 1: of the
108 side branches starting where an arm starts, 46 grow from the arm, 62 from X).

The geometry that tells them apart is the angle at which L leaves: a generator (and a real
tree) sends the side branches of one parent off at about one angle to it (Weber-Penn's
``downAngle``; within one parent the angles spread by a median 3.6 degrees on douglas_fir
seed 1), so L belongs to the candidate whose other children leave it at the angle L leaves
it at.  Tested on the truth of douglas_fir seed 1 before writing this: 107 of the 108 ties
right.  Only a tie is changed: a side branch the sibling rule put on X, with the contact to A
as deep within ``ambiguity`` and A itself a child of X; the candidates' children that are
ties themselves do not vote.  Without ties nothing changes (ez-tree outputs stay identical).
"""

from __future__ import annotations

import numpy as np

from .skeleton import project_on_polylines

__all__ = ["branch_angles", "settle_ties"]

#: A child starting past this fraction of its parent's length carries it on (does not vote).
TIP = 0.97
#: Voting children a branch needs for its own typical angle (else its depth's).
MIN_VOTERS = 3
#: A branch leaving X within this (radians) of the typical angle of X's side branches is one
#: of them: never the parent of another branch starting beside it.
SIDE_FIT = np.radians(7.0)
#: A candidate parent at least this x as thick as the tied branch (radii measured from rings
#: agree to about a percent; Weber-Penn caps a side branch at its parent's radius).
RADIUS_TIE = 1.01


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-30)


def _direction_at(points, count, comp, s):
    """(n, 3) unit direction of polyline ``comp`` at arc length ``s`` (its segment there)."""
    seg = points[:, 1:] - points[:, :-1]
    seglen = np.linalg.norm(seg, axis=-1)
    cum = np.concatenate([np.zeros((len(points), 1)), np.cumsum(seglen, axis=1)], axis=1)
    nseg = np.maximum(count - 1, 1)
    j = (cum[comp, 1:] <= s[:, None]).sum(axis=1)
    j = np.minimum(j, nseg[comp] - 1)
    return _unit(seg[comp, j])


def branch_angles(points, count, parent, targets=None):
    """Angle (radians) between each branch's first segment and its parent where it starts.

    Parameters
    ----------
    points : (n, k, 3) float
        Oriented skeletons (base first), padded.
    count : (n,) int
    parent : (n,) int
        Parent of each branch (-1: none).
    targets : (n,) int, optional
        Measure against these branches instead of ``parent`` (-1: none).

    Returns
    -------
    angle : (n,) float64
        NaN where there is no parent.
    s : (n,) float64
        Arc length on the parent where the branch starts (NaN where there is no parent).
    """
    par = parent if targets is None else targets
    n = len(par)
    out = np.full(n, np.nan)
    at = np.full(n, np.nan)
    kid = np.nonzero(par >= 0)[0]
    if not len(kid):
        return out, at
    own = _unit(points[kid, 1] - points[kid, 0])
    s, _, _ = project_on_polylines(points[kid, 0], par[kid], points, count, extend=False)
    pdir = _direction_at(points, count, par[kid], s)
    out[kid] = np.arccos(np.clip(np.einsum("ij,ij->i", own, pdir), -1.0, 1.0))
    at[kid] = s
    return out, at


def _medians(key, value, n):
    """(n,) median of ``value`` per ``key`` in ``0..n-1`` (NaN where none) and the counts."""
    out = np.full(n, np.nan)
    cnt = np.bincount(key, minlength=n)
    if not len(key):
        return out, cnt
    o = np.lexsort((value, key))
    k, v = key[o], value[o]
    starts = np.r_[0, np.nonzero(np.diff(k))[0] + 1]
    ends = np.r_[starts[1:], len(k)]
    mid = (starts + ends - 1) / 2.0
    out[k[starts]] = 0.5 * (v[np.floor(mid).astype(np.int64)] + v[np.ceil(mid).astype(np.int64)])
    return out, cnt


def _typical(parent, voter, angle):
    """(n,) the typical angle at which each branch's side branches leave it: the median over
    its voting children where it has :data:`MIN_VOTERS`, else over the voting children of
    every branch at its depth in the tree (generators give each level one angle)."""
    n = len(parent)
    depth = np.zeros(n, np.int64)
    for _ in range(n + 1):
        nxt = np.where(parent >= 0, depth[np.maximum(parent, 0)] + 1, 0)
        if np.array_equal(nxt, depth):
            break
        depth = nxt
    vp = parent[voter]
    own, cnt = _medians(vp, angle[voter], n)
    by_depth, _ = _medians(depth[vp], angle[voter], int(depth.max()) + 1)
    return np.where(cnt >= MIN_VOTERS, own, by_depth[depth]), cnt


def settle_ties(points, count, radius, parent, child, other, raw_cost, chosen_cost, tol):
    """Move each tied side branch to the candidate whose children leave at its angle.

    Parameters
    ----------
    points, count
        Oriented skeletons, as :func:`branch_angles` takes them.
    radius : (n,) float64
        Radius of each branch at its base.
    parent : (n,) int64
        Chosen parent of every branch (-1: a stem).
    child, other : (e,) int64
        Contacts that the sibling rule made dearer: branch ``child`` starts where ``other``
        starts.
    raw_cost : (e,) float64
        Cost of those contacts without the sibling penalty.
    chosen_cost : (n,) float64
        Cost of each branch's chosen edge.
    tol : float
        Contacts within this of the chosen cost are ties.

    Returns
    -------
    parent : (n,) int64
        A copy with the ties settled (``parent`` itself when there is none).
    moved : (n,) bool
    """
    n = len(parent)
    moved = np.zeros(n, bool)
    if not len(child):
        return parent, moved
    x = parent[child]
    tie = (x >= 0) & (other != x) & (parent[np.maximum(other, 0)] == x) \
        & (raw_cost <= chosen_cost[child] + tol)
    if not tie.any():
        return parent, moved
    child, other = child[tie], other[tie]
    in_tie = np.zeros(n, bool)
    in_tie[child] = True
    angle, at = branch_angles(points, count, parent)
    # the typical angle of each branch's side branches (ties and what carries on from the
    # parent's tip, a continuation, left out)
    seglen = np.linalg.norm(np.diff(points, axis=1), axis=-1).sum(axis=1)
    plen = seglen[np.maximum(parent, 0)]
    voter = (parent >= 0) & ~in_tie & np.isfinite(angle) & (at < TIP * plen)
    typical, own_votes = _typical(parent, voter, angle)
    own = _unit(points[child, 1] - points[child, 0])
    s, _, _ = project_on_polylines(points[child, 0], other, points, count, extend=False)
    odir = _direction_at(points, count, other, s)
    ang_o = np.arccos(np.clip(np.einsum("ij,ij->i", own, odir), -1.0, 1.0))
    miss_x = np.abs(angle[child] - typical[parent[child]])
    miss_o = np.abs(ang_o - typical[other])
    gain = miss_x - miss_o
    # the arm is the thicker of the two and has side branches of its own: a side branch
    # never takes a fork's arm, nor another side branch starting beside it
    better = np.isfinite(gain) & (gain > 0) & (miss_x > SIDE_FIT) & (radius[other] >= RADIUS_TIE * radius[child]) \
        & ((np.abs(angle[other] - typical[parent[child]]) > SIDE_FIT) | (own_votes[other] >= 1))
    out = parent.copy()
    for e in np.nonzero(better)[0][np.argsort(-gain[better], kind="stable")]:
        c, a = int(child[e]), int(other[e])
        if moved[c] or out[c] != parent[c]:
            continue
        # no cycle: c must not be an ancestor of a
        v, ok = a, True
        while v >= 0:
            if v == c:
                ok = False
                break
            v = out[v]
        if ok:
            out[c] = a
            moved[c] = True
    return out, moved
