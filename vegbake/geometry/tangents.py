"""Per-vertex tangents from UV derivatives: one copy for the export and the viewer."""

from __future__ import annotations

import numpy as np

__all__ = ["vertex_tangents"]


def vertex_tangents(pos, nrm, uv, faces):
    """Per-vertex tangents from UV derivatives (the glTF TANGENT convention).

    Parameters
    ----------
    pos, nrm : (n, 3) float
        Positions and unit normals.
    uv : (n, 2) float
    faces : (f, 3) int

    Returns
    -------
    (n, 4) float64
        Unit tangent (xyz) orthogonal to the normal and handedness (w, +-1) of the bitangent.
        Vertices without UV variation get any unit vector perpendicular to their normal.
    """
    p0, p1, p2 = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    t0, t1, t2 = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    d1, d2 = t1 - t0, t2 - t0
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    r = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1, det), 0.0)
    sdir = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * r[:, None]
    tdir = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * r[:, None]
    # sums over each vertex's faces, in the order np.add.at over corners 0, 1, 2 takes them
    corner = faces.T.reshape(-1)
    tan = np.stack([np.bincount(corner, np.tile(sdir[:, i], 3), len(pos)) for i in range(3)], 1)
    bit = np.stack([np.bincount(corner, np.tile(tdir[:, i], 3), len(pos)) for i in range(3)], 1)
    tan -= nrm * np.einsum("ij,ij->i", nrm, tan)[:, None]
    ln = np.linalg.norm(tan, axis=1)
    # fallback for vertices without UV variation: any vector perpendicular to the normal
    alt = np.cross(nrm, np.where(np.abs(nrm[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    bad = ln < 1e-12
    tan[bad] = alt[bad]
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    w = np.where(np.einsum("ij,ij->i", np.cross(nrm, tan), bit) < 0, -1.0, 1.0)
    return np.concatenate([tan, w[:, None]], axis=1)
