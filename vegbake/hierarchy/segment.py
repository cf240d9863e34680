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

__all__ = ["weld", "components", "edge_graph"]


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
    pairs = cKDTree(positions).query_pairs(tol, output_type="ndarray")
    g = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(g, directed=False)
    # renumber by first occurrence for stable ids
    _, first = np.unique(label, return_index=True)
    order = np.argsort(first, kind="stable")
    remap = np.empty(len(order), np.int64)
    remap[order] = np.arange(len(order))
    return remap[label]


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
