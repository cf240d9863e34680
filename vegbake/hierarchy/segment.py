"""Split the trunk mesh into branches: weld by position, then connected components.

Exporters split vertices at UV seams; connectivity therefore welds coincident
positions (within a tolerance relative to the mesh size) before the components
are taken, so a branch never falls apart at its seam.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

__all__ = ["weld", "close_pairs", "components", "edge_graph"]


def weld(positions: np.ndarray, tol: float) -> np.ndarray:
    """Map each vertex to a representative of the vertices within ``tol`` of it.

    Parameters
    ----------
    positions : (n, 3) float
    tol : float
        Absolute weld distance.

    Returns
    -------
    (n,) int64
        Weld id in ``0..w-1`` (ids in order of first occurrence, so stable).
    """
    n = len(positions)
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = close_pairs(positions, tol)
    g = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(g, directed=False)
    # renumber by first occurrence for stable ids
    _, first = np.unique(label, return_index=True)
    order = np.argsort(first, kind="stable")
    remap = np.empty(len(order), np.int64)
    remap[order] = np.arange(len(order))
    return remap[label]


#: Neighbours in x order tried by :func:`close_pairs` before it hands over to a k-d tree.
_X_RUN = 32
#: :func:`close_pairs` hands over at once where more than this share of the points have their
#: 8th next neighbour in x within the window (:func:`_dense_in_x`).
_DENSE = 0.05


def _dense_in_x(x: np.ndarray, tol: float) -> bool:
    """Whether the x sweep would be long for these sorted x: a share over :data:`_DENSE` of the
    points see 8 others within ``2 tol`` along x.  The weld's tolerance is relative to the tree's
    size, so a mesh many times wider at the same density (a forest in one file: bench_bigtree's
    10 copies of `paper`, 537 k vertices, 88 %) needs a window tens of points long, the sweep
    then costs O(n x window) and falls back anyway (1.29 s there against 0.28 s for the k-d tree
    at once); one tree (`paper`: 0.0 %, 4 copies 0.5 %) keeps the sweep."""
    k = 8
    return len(x) > k and np.count_nonzero(x[k:] - x[:-k] <= 2.0 * tol) > _DENSE * len(x)


def close_pairs(positions: np.ndarray, tol: float) -> np.ndarray:
    """Pairs of points at most ``tol`` apart, as ``cKDTree.query_pairs`` finds them.

    Sweep along x: sorted by x, a point is compared with the next ones while their x is within
    ``2 tol`` of its own (a margin over ``tol`` for rounding), by the squared distance summed as
    the k-d tree sums it (``dx^2 + dy^2 + dz^2 <= tol^2``).  A weld tolerance is tiny, so each
    point has a neighbour or two in that window: 4x faster than building a k-d tree
    (53k vertices: 5 ms against 24 ms).  Where more than :data:`_X_RUN` points share a window
    (a mesh flat in x), or many points have long windows (:func:`_dense_in_x`), the k-d tree
    answers instead.  The order of the pairs differs, which
    the weld's components do not see.

    Returns
    -------
    (p, 2) int64
    """
    n = len(positions)
    pos = np.asarray(positions, np.float64)
    order = np.argsort(pos[:, 0], kind="stable")
    x = pos[order, 0]
    if _dense_in_x(x, tol):
        return cKDTree(pos).query_pairs(tol, output_type="ndarray")
    r2 = tol * tol
    found = []
    i = np.flatnonzero(x[1:] - x[:-1] <= 2.0 * tol)
    off = 1
    while len(i):
        if off > _X_RUN:
            return cKDTree(pos).query_pairs(tol, output_type="ndarray")
        a, b = order[i], order[i + off]
        d = pos[a] - pos[b]
        near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] <= r2
        found.append(np.stack([a[near], b[near]], axis=1))
        off += 1
        i = i[i + off < n]
        i = i[x[i + off] - x[i] <= 2.0 * tol]
    return np.concatenate(found) if found else np.zeros((0, 2), np.int64)


def edge_graph(weld_id: np.ndarray, faces: np.ndarray, positions: np.ndarray) -> sparse.csr_matrix:
    """Symmetric sparse graph of welded mesh edges weighted by their length.

    Parameters
    ----------
    weld_id : (n,) int
    faces : (m, 3) int
    positions : (n, 3) float

    Returns
    -------
    (w, w) scipy.sparse.csr_matrix
    """
    w = int(weld_id.max()) + 1 if len(weld_id) else 0
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(positions[e[:, 0]] - positions[e[:, 1]], axis=1)
    a, b = weld_id[e[:, 0]], weld_id[e[:, 1]]
    keep = a != b
    lo = np.minimum(a, b)[keep]
    hi = np.maximum(a, b)[keep]
    key, idx = np.unique(lo * w + hi, return_index=True)
    lo, hi = lo[idx], hi[idx]
    length = np.maximum(length[keep][idx], 1e-12)
    g = sparse.coo_matrix((np.concatenate([length, length]),
                           (np.concatenate([lo, hi]), np.concatenate([hi, lo]))), shape=(w, w))
    return g.tocsr()


def components(weld_id: np.ndarray, faces: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the welded mesh.

    Returns
    -------
    count : int
    label : (n,) int64
        Component of each (unwelded) vertex, numbered by first occurrence in face order.
    """
    w = int(weld_id.max()) + 1 if len(weld_id) else 0
    f = weld_id[faces]
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    g = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(w, w))
    count, lab = csgraph.connected_components(g, directed=False)
    # stable numbering: order of first appearance in the face list
    first_face_vertex = f.ravel()
    comp_seq = lab[first_face_vertex]
    _, first = np.unique(comp_seq, return_index=True)
    uniq = comp_seq[np.sort(first)]
    remap = np.full(count, -1, np.int64)
    remap[uniq] = np.arange(len(uniq))
    # vertices not used by any face get their own trailing ids
    unused = remap < 0
    remap[unused] = len(uniq) + np.arange(unused.sum())
    return count, remap[lab][weld_id]
