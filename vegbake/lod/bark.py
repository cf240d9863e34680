"""Bark of a coarser level: drop sub-pixel twigs, then simplify with meshoptimizer.

Every vertex a level keeps is a vertex of LOD 0 (meshoptimizer only removes indices), so it
carries exactly the wind rows, weights and AO of the LOD-0 surface point it came from.
"""

from __future__ import annotations

import numpy as np

__all__ = ["twig_widths_px", "surviving_branches", "simplify_bark", "simplify_bark_to",
           "ATTRIBUTE_WEIGHT"]

#: Weight of normals and UVs in the simplifier's metric, in units of the position error.
ATTRIBUTE_WEIGHT = 50.0


def twig_widths_px(branches, height: float, screen_height: float) -> np.ndarray:
    """Projected base width of each branch, in pixels, when the tree is ``screen_height`` px tall.

    Parameters
    ----------
    branches : Branches
    height : float
        Tree height in metres.
    screen_height : float
        Tree height on screen, pixels.

    Returns
    -------
    (b,) float64
    """
    return 2.0 * np.asarray(branches.radius, np.float64) * screen_height / max(height, 1e-12)


def surviving_branches(branches, dropped: np.ndarray) -> np.ndarray:
    """Close a drop mask under the hierarchy: a branch goes when its parent goes.

    Parents always have smaller indices than their children (branches are sorted by
    diameter), so one pass in index order is enough; it is vectorised level by level.

    Parameters
    ----------
    branches : Branches
    dropped : (b,) bool

    Returns
    -------
    (b,) bool
        True where the branch is kept.
    """
    parent = np.asarray(branches.parent)
    gone = np.asarray(dropped, bool).copy()
    gone[parent < 0] = False                      # stems always stay
    for _ in range(int(branches.level.max()) + 2 if len(parent) else 0):
        inherited = np.zeros_like(gone)
        has = parent >= 0
        inherited[has] = gone[parent[has]]
        new = gone | inherited
        if np.array_equal(new, gone):
            break
        gone = new
    return ~gone


def _simplify(dest, idx, pos, attrs, weights, lock, error) -> int:
    """``meshopt_simplifyWithAttributes`` with an absolute error.

    The Python package's wrapper declares no argument types for this function, so ctypes
    cannot pass the float error; this declares them and calls the library directly.
    """
    import ctypes

    import meshoptimizer as mo
    from meshoptimizer._loader import lib

    fn = lib.meshopt_simplifyWithAttributes
    if fn.argtypes is None:
        P = ctypes.c_void_p
        S = ctypes.c_size_t
        fn.argtypes = [P, P, S, P, S, S, P, S, P, S, P, S, ctypes.c_float, ctypes.c_uint,
                       ctypes.POINTER(ctypes.c_float)]
        fn.restype = S
    out = ctypes.c_float(0.0)
    n = fn(dest.ctypes.data, idx.ctypes.data, len(idx), pos.ctypes.data, len(pos), 12,
           attrs.ctypes.data, attrs.shape[1] * 4, weights.ctypes.data, len(weights),
           lock.ctypes.data, 0, error, mo.SIMPLIFY_ERROR_ABSOLUTE,
           ctypes.byref(out))
    _simplify.last_error = float(out.value)
    return int(n)


def simplify_bark(trunk, branches, keep_branch: np.ndarray, error: float,
                  *, lock_radii: float = 1.5, attribute_weight: float = ATTRIBUTE_WEIGHT):
    """Faces and source vertices of a simplified bark.

    Parameters
    ----------
    trunk : Mesh
        LOD-0 bark.
    branches : Branches
    keep_branch : (b,) bool
        Branches that survive (from :func:`surviving_branches`).
    error : float
        Largest allowed geometric deviation, metres (meshoptimizer's absolute error).
    lock_radii : float
        Vertices closer than ``lock_radii`` base radii to their branch's base are locked,
        so the ends where branches meet keep their shape (open tips may collapse).
    attribute_weight : float
        Weight of normals and UVs in units of the position error (0: positions only, the
        far levels' metric: a distant bark's shading error is sub-pixel, its outline is not).

    Returns
    -------
    faces : (m, 3) int64
        Triangles indexing LOD-0 trunk vertices.
    result_error : float
        meshoptimizer's reported deviation, metres.
    """
    faces = np.asarray(trunk.faces, np.int64)
    vb = np.asarray(branches.vertex_branch)
    keep_face = keep_branch[vb[faces]].all(axis=1)
    faces = faces[keep_face]
    if len(faces) == 0 or error <= 0:
        return faces, 0.0
    pos = np.ascontiguousarray(trunk.positions, np.float32)
    nrm = np.ascontiguousarray(trunk.normals, np.float32)
    uv = np.ascontiguousarray(trunk.uvs, np.float32)
    attrs = np.ascontiguousarray(np.concatenate([nrm, uv], axis=1), np.float32)
    # normals and UVs join the metric: a 2 % change of either costs as much as the whole
    # position error, so shading and texturing stay put (measured: with a weight of 0.5 the
    # image error at the switch distance is twice as large for the same geometric error);
    # meshoptimizer keeps UV seams (split vertices at one position) by construction
    weights = np.full(5, float(attribute_weight) * float(error), np.float32)
    base_r = np.asarray(branches.radius, np.float64)[vb]
    lock = np.asarray(branches.vertex_s, np.float64) <= lock_radii * base_r
    fm = getattr(trunk, "face_material", None)
    if fm is not None:
        # vertices where two kept materials meet stay: each triangle keeps one material
        first = np.full(trunk.n_vertices, -1, np.int64)
        first[faces.reshape(-1)] = np.repeat(np.asarray(fm)[keep_face], 3)
        other = np.zeros(trunk.n_vertices, bool)
        other[faces.reshape(-1)] = first[faces.reshape(-1)] != np.repeat(np.asarray(fm)[keep_face], 3)
        lock |= other
    lock = lock.astype(np.uint8)
    idx = np.ascontiguousarray(faces.reshape(-1), np.uint32)
    dest = np.zeros(len(idx), np.uint32)
    n = _simplify(dest, idx, pos, attrs, weights, lock, float(error))
    return dest[:n].reshape(-1, 3).astype(np.int64), float(n and _simplify.last_error)


def simplify_bark_to(trunk, branches, keep_branch: np.ndarray, target_faces: int,
                     *, steps: int = 14, attribute_weight: float = ATTRIBUTE_WEIGHT,
                     max_error: float | None = None):
    """Faces of the bark simplified to at most ``target_faces`` triangles, and the error.

    The absolute error is bisected (in log space) for the smallest one whose result has at
    most ``target_faces`` triangles, so the normal and UV weights scale with it exactly as
    in :func:`simplify_bark`.  Where the locked ends leave meshoptimizer short of the target,
    the coarsest result reached is returned.

    Returns
    -------
    faces : (m, 3) int64
    result_error : float
        meshoptimizer's reported deviation, metres.
    """
    faces, err = simplify_bark(trunk, branches, keep_branch, 0.0)
    if len(faces) <= target_faces:
        return faces, err
    scale = float(np.ptp(np.asarray(trunk.positions), axis=0).max()) or 1.0
    lo, hi = 1e-7 * scale, 0.5 * scale if max_error is None else float(max_error)
    kw = {"attribute_weight": attribute_weight}
    best = simplify_bark(trunk, branches, keep_branch, hi, **kw)
    if len(best[0]) > target_faces:
        # out of reach (locked ends, rings of thin twigs): the smallest error that gets
        # within 1 % of the coarsest result, so dropping twigs can do the rest
        target_faces = int(1.01 * len(best[0]))
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        res = simplify_bark(trunk, branches, keep_branch, mid, **kw)
        if len(res[0]) <= target_faces:
            hi, best = mid, res
        else:
            lo = mid
    return best
