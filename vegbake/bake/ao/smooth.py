"""Noise-guarded smoothing of per-vertex values over the position-welded mesh.

Indirect light is of low frequency (paper §3.4), so a few passes of 1-ring
averaging can remove Monte Carlo noise; each link is weighted by normal
agreement and by how well noise explains the difference of its two values.
Measured in docs/accuracy.md: it helps below ~32 rays and costs accuracy above.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .points import unit

__all__ = ["WELD_NORMAL_COS", "SMOOTHING_NORMAL_POWER", "SMOOTHING_NOISE_SIGMAS", "smooth_vertex_values"]

#: Smoothing link weight ``max(0, n_i . n_j) ** SMOOTHING_NORMAL_POWER``: neighbours
#: looking into other hemispheres (ring neighbours on a coarse branch) count little.
SMOOTHING_NORMAL_POWER = 8.0

#: Smoothing averages a neighbour only while the two values differ by no more
#: than about this many standard errors of their difference (measured best of
#: 1, 2, 3 in docs/accuracy.md; larger values blur real contact occlusion).
SMOOTHING_NOISE_SIGMAS = 1.0

#: Vertices closer than the weld tolerance whose normals agree to this cosine are
#: one node for smoothing (a UV seam); with differing normals (a hard edge) they
#: stay two nodes joined by a link.
WELD_NORMAL_COS = 0.999


def smooth_vertex_values(positions: np.ndarray, faces: np.ndarray, values: np.ndarray, passes: int, *,
                         normals: np.ndarray | None = None, normal_power: float = 0.0,
                         stderr: np.ndarray | None = None, noise_sigmas: float = 2.0,
                         weld_tolerance: float = 0.0) -> np.ndarray:
    """Average values with their 1-ring neighbours, ``passes`` times.

    Vertices closer than ``weld_tolerance`` are welded first: with agreeing
    normals (cosine >= :data:`WELD_NORMAL_COS`: a UV seam) they become one node
    with the mean value, so seams neither break the smoothing nor leave two
    values at one point; with differing normals (a hard edge) they stay two
    nodes joined by a link.  Mesh edges link their nodes.  A link ``i-j``
    weighs

    * ``max(0, n_i . n_j) ** normal_power`` when normals are given: AO is smooth
      over positions but not over normal directions, so on a coarse branch the
      ring neighbours, which look into other hemispheres, count little;
    * times ``exp(-d^2 / (2 k^2 (s_i^2 + s_j^2)))`` when standard errors ``s``
      are given (``d`` the value difference, ``k = noise_sigmas``): only what
      Monte Carlo noise can explain is averaged, real detail such as contact
      occlusion is kept.

    One pass is ``x_i <- (x_i + sum_j w_ij x_j) / (1 + sum_j w_ij)``.

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int
    values : (n, c) float
    passes : int
    normals : (n, 3) float, optional
        Unit hemisphere axes of the values.
    normal_power : float
        Exponent of the normal-agreement weight; 0 ignores normals.
    stderr : (n,) float, optional
        Standard error of each value.
    noise_sigmas : float
        ``k`` above.
    weld_tolerance : float
        Metres; 0 welds exactly coincident vertices only.

    Returns
    -------
    (n, c) float64
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if passes <= 0 or n == 0:
        return values.copy()
    positions = np.asarray(positions, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    nrm = None if normals is None else np.asarray(normals, dtype=np.float64)

    # weld coincident vertices with agreeing normals into nodes
    pairs = cKDTree(positions).query_pairs(r=max(weld_tolerance, 0.0), output_type="ndarray").reshape(-1, 2)
    same = np.ones(len(pairs), bool) if nrm is None else (
        (nrm[pairs[:, 0]] * nrm[pairs[:, 1]]).sum(axis=1) >= WELD_NORMAL_COS)
    if same.any():
        link = scipy.sparse.coo_matrix((np.ones(int(same.sum())), (pairs[same, 0], pairs[same, 1])),
                                       shape=(n, n))
        k, node = connected_components(link, directed=False)
    else:
        k, node = n, np.arange(n)
    count = np.bincount(node, minlength=k).astype(np.float64)

    def node_mean(a):
        out = np.zeros((k,) + a.shape[1:])
        np.add.at(out, node, a)
        return out / count.reshape((-1,) + (1,) * (a.ndim - 1))

    x = node_mean(values)

    # links between nodes: mesh edges and hard-edge duplicates
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]], pairs[~same]])
    e = node[e]
    e = e[e[:, 0] != e[:, 1]]
    pattern = scipy.sparse.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                                      shape=(k, k)).tocsr()  # duplicate links merge here
    coo = pattern.tocoo()
    i, j = coo.row, coo.col
    w = np.ones(len(i))
    if nrm is not None and normal_power > 0:
        nn = unit(node_mean(nrm))[0]
        cos = (nn[i] * nn[j]).sum(axis=1)
        w *= np.where(cos > 1e-6, np.maximum(cos, 1e-6) ** normal_power, 0.0)
    if stderr is not None:
        se2 = node_mean(np.asarray(stderr, dtype=np.float64) ** 2) / count  # mean of count estimates
        diff2 = ((x[i] - x[j]) ** 2).mean(axis=1)
        z = 0.5 * diff2 / (noise_sigmas ** 2 * (se2[i] + se2[j]) + 1e-30)
        w *= np.exp(-np.minimum(z, 700.0))  # 700: no underflow
    keep = w > 1e-9  # negligible links would only leave denormal dust
    adj = scipy.sparse.csr_matrix((w[keep], (i[keep], j[keep])), shape=(k, k))
    inv = 1.0 / (1.0 + np.asarray(adj.sum(axis=1)).ravel())
    for _ in range(int(passes)):
        x = (x + adj @ x) * inv[:, None]
    return x[node]
