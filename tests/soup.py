"""Triangle soups: compare two files' geometry whatever their vertex order (tests and benches).

A soup is (t, 3, 3): every triangle's corner positions.  :func:`soup_error` matches each
reference triangle to the nearest triangle of the other soup (by centroid) and takes the
worst corner distance over the three cyclic corner orders (the winding must agree).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tree_soup", "soup_error", "yaw", "write_obj", "source_soup"]


def tree_soup(tree) -> np.ndarray:
    """(t, 3, 3) triangles of a loaded :class:`vegbake.tree.Tree` (trunk, then leaves)."""
    out = [tree.trunk.positions[tree.trunk.faces]]
    if tree.leaves is not None:
        out.append(tree.leaves.positions[tree.leaves.faces])
    return np.concatenate(out)


def source_soup(src) -> np.ndarray:
    """(t, 3, 3) triangles of a reader's :class:`vegbake.io.source.Source` (every part)."""
    return src.positions[np.concatenate([p.corners[..., 0] for p in src.parts])]


def soup_error(ref: np.ndarray, got: np.ndarray) -> tuple[float, int, int]:
    """(worst corner distance, len(got) - len(ref), reference triangles matched one to one)."""
    from scipy.spatial import cKDTree

    _, j = cKDTree(got.mean(axis=1)).query(ref.mean(axis=1))
    cand = got[j]
    best = np.full(len(ref), np.inf)
    for r in range(3):
        best = np.minimum(best, np.linalg.norm(np.roll(cand, r, axis=1) - ref, axis=2).max(axis=1))
    return float(best.max()), int(len(got) - len(ref)), int(len(np.unique(j)))


def yaw(degrees: float) -> np.ndarray:
    """(3, 3) rotation about +Y (row vectors: ``p @ R.T``); Blender's turn about its Z."""
    a = math.radians(degrees)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def write_obj(path, tree, matrix=np.eye(3), scale=1.0) -> None:
    """An OBJ of a loaded tree (objects ``trunk`` and ``leaves``), positions ``scale * M p``."""
    lines, base = [], 1
    for label, mesh in (("trunk", tree.trunk), ("leaves", tree.leaves)):
        if mesh is None:
            continue
        p = (mesh.positions @ np.asarray(matrix).T) * scale
        lines.append(f"o {label}")
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in p.tolist()]
        lines += [f"f {a} {b} {c}" for a, b, c in (mesh.faces + base).tolist()]
        base += len(p)
    path.write_text("\n".join(lines) + "\n")
