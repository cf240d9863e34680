"""A bounding-volume hierarchy over triangles, built in numpy, laid out for the WGSL traversal.

The GPU path of the AO bake (:mod:`~vegbake.bake.ao.gpu`) traverses it in
``trace.wgsl``.  The triangles are sorted once along the Morton (Z-order) curve
of their centroids, 10 bits per axis in the scene's bounding box (the ordering
of the linear BVH, Lauterbach et al., "Fast BVH construction on GPUs",
Eurographics 2009); every node then halves its range of that order, one level
of the tree at a time for all its nodes at once (no per-node Python loop),
until at most :data:`LEAF_SIZE` triangles remain, and the node bounds are
reduced bottom up.  The two children of a node are stored next to each other,
so a node keeps one index.  O(n log n); a balanced tree of depth
``ceil(log2(n / LEAF_SIZE)) + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BVH", "build_bvh", "LEAF_SIZE"]

#: Most triangles in a leaf node.
LEAF_SIZE = 4


@dataclass(frozen=True, eq=False)
class BVH:
    """Flattened BVH.

    Attributes
    ----------
    lo, hi : (k, 3) float32
        Node bounds.
    first : (k,) uint32
        Internal node: index of its left child (the right one is ``first + 1``);
        leaf: index of its first triangle in ``order``.
    count : (k,) uint32
        Triangles of a leaf; 0 for an internal node.
    order : (m,) int64
        Triangle indices in leaf order.
    depth : int
        Levels (the traversal stack needs at most ``depth`` entries).
    """

    lo: np.ndarray
    hi: np.ndarray
    first: np.ndarray
    count: np.ndarray
    order: np.ndarray
    depth: int

    def packed_nodes(self) -> np.ndarray:
        """(k, 8) float32: ``lo, first (bits), hi, count (bits)``: two ``vec4f`` per node."""
        out = np.empty((len(self.lo), 8), np.float32)
        out[:, 0:3] = self.lo
        out[:, 3] = self.first.astype(np.uint32).view(np.float32)
        out[:, 4:7] = self.hi
        out[:, 7] = self.count.astype(np.uint32).view(np.float32)
        return out


def _morton(points: np.ndarray) -> np.ndarray:
    """30-bit Morton codes of (n, 3) points in their bounding box, (n,) uint64."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    q = ((points - lo) / np.where(hi > lo, hi - lo, 1.0) * 1023.0).astype(np.uint64)
    q = np.minimum(q, np.uint64(1023))
    out = np.zeros(len(points), np.uint64)
    for bit in range(10):
        for ax in range(3):
            out |= ((q[:, ax] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + (2 - ax))
    return out


def build_bvh(vertices: np.ndarray, faces: np.ndarray, leaf_size: int = LEAF_SIZE) -> BVH:
    """BVH over triangles: Morton order, halved ranges.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (m, 3) int, m >= 1
    leaf_size : int

    Returns
    -------
    BVH
    """
    tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]  # (m, 3, 3)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    cen = 0.5 * (tlo + thi)
    m = len(tri)
    order = np.argsort(_morton(cen), kind="stable")  # one sort; every split halves a range of it
    starts, sizes = [np.zeros(1, np.int64)], [np.full(1, m, np.int64)]
    n_nodes, depth = 1, 1
    cur_start, cur_size, cur_id = starts[0], sizes[0], np.arange(1)
    child_of = np.full(1, -1, np.int64)
    while True:
        split = cur_size > leaf_size
        if not split.any():
            break
        s_start, s_size, s_id = cur_start[split], cur_size[split], cur_id[split]
        half = s_size // 2
        left = n_nodes + 2 * np.arange(len(s_start))
        child = np.full(n_nodes + 2 * len(s_start), -1, np.int64)
        child[:n_nodes] = child_of
        child[s_id] = left
        child_of = child
        new_start = np.empty(2 * len(s_start), np.int64)
        new_size = np.empty(2 * len(s_start), np.int64)
        new_start[0::2], new_size[0::2] = s_start, half
        new_start[1::2], new_size[1::2] = s_start + half, s_size - half
        starts.append(new_start)
        sizes.append(new_size)
        cur_start, cur_size = new_start, new_size
        cur_id = n_nodes + np.arange(2 * len(s_start))
        n_nodes += 2 * len(s_start)
        depth += 1
    start = np.concatenate(starts)
    size = np.concatenate(sizes)
    leaf = child_of < 0
    lo = np.empty((n_nodes, 3))
    hi = np.empty((n_nodes, 3))
    # leaves: bounds of their triangles
    li = np.flatnonzero(leaf)
    seg_tris = order[np.repeat(start[li], size[li]) + (np.arange(size[li].sum()) -
                                                       np.repeat(np.cumsum(size[li]) - size[li], size[li]))]
    seg = np.cumsum(size[li]) - size[li]
    lo[li] = np.minimum.reduceat(tlo[seg_tris], seg, axis=0)
    hi[li] = np.maximum.reduceat(thi[seg_tris], seg, axis=0)
    # internal nodes bottom up: children always have larger indices than their parent
    inner = np.flatnonzero(~leaf)
    # process by levels in reverse: a node's level is known from where it was appended
    level_of = np.concatenate([np.full(len(s), k) for k, s in enumerate(starts)])
    for k in range(depth - 1, -1, -1):
        nodes = inner[level_of[inner] == k]
        if len(nodes):
            a = child_of[nodes]
            lo[nodes] = np.minimum(lo[a], lo[a + 1])
            hi[nodes] = np.maximum(hi[a], hi[a + 1])
    first = np.where(leaf, start, child_of).astype(np.uint32)
    count = np.where(leaf, size, 0).astype(np.uint32)
    # float32 bounds rounded outwards so no triangle pokes out of its box
    lo32 = np.nextafter(lo.astype(np.float32), np.float32(-np.inf))
    hi32 = np.nextafter(hi.astype(np.float32), np.float32(np.inf))
    return BVH(lo32, hi32, first, count, order, depth)
