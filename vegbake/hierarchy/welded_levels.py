"""Level-set loops of a welded surface (``hierarchy/welded.py``, steps 2-3): every loop of
every level ``f = k h`` in one connected-components pass, and the tree helpers (subtree
maxima by doubling, pointer jumping) the segmentation walks it with."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

__all__ = ["levels_graph", "subtree_max", "pointer_jump", "best_child"]


def levels_graph(f, h, edges, faces_w):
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


def subtree_max(value, parent):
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


def pointer_jump(ptr):
    for _ in range(64):
        nxt = ptr[ptr]
        if np.array_equal(nxt, ptr):
            break
        ptr = nxt
    return ptr


def best_child(score, parent):
    """The child of each node with the highest ``score`` (-1: none scored above -inf).

    Parameters
    ----------
    score : (n,) float
        -inf for the nodes that do not compete.
    parent : (n,) int64
        -1 for roots.

    Returns
    -------
    (n,) int64
        Per node, its best child; ties go to the lowest index.
    """
    n = len(parent)
    best = np.full(n, -1, np.int64)
    c = np.nonzero((parent >= 0) & np.isfinite(score))[0]
    if not len(c):
        return best
    o = c[np.lexsort((c, -score[c], parent[c]))]
    first = np.r_[True, parent[o][1:] != parent[o][:-1]]
    best[parent[o][first]] = o[first]
    return best
