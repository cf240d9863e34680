"""glTF 2.0 values: component types, accessor widths, normalized integers (spec §3.11),
triangle lists of the primitive modes (§3.7.2.1), node matrices (TRS or ``matrix``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidMeshError

__all__ = ["COMPONENT_DTYPES", "TYPE_WIDTHS", "MODES", "normalized_to_float",
           "triangles_from_mode", "node_local_matrix", "FIX"]

#: componentType -> numpy dtype (little endian).
COMPONENT_DTYPES = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"),
                    5123: np.dtype("<u2"), 5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
#: accessor type -> components.
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
#: primitive mode -> name.
MODES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 4: "TRIANGLES",
         5: "TRIANGLE_STRIP", 6: "TRIANGLE_FAN"}
#: The fix a malformed file's error proposes.
FIX = "re-export the file, or check it with the Khronos glTF validator"
_FIX = FIX


def normalized_to_float(arr: np.ndarray) -> np.ndarray:
    """Decode normalized integers as glTF 2.0 §3.11 says: ``c / max`` (signed: clamped at -1).

    Parameters
    ----------
    arr : (n, k) integer array

    Returns
    -------
    (n, k) float64
    """
    info = np.iinfo(arr.dtype)
    out = arr.astype(np.float64) / float(info.max)
    if info.min < 0:
        np.maximum(out, -1.0, out=out)
    return out


def triangles_from_mode(indices: np.ndarray, mode: int) -> np.ndarray | None:
    """(t, 3) triangles of a primitive's index list, or ``None`` for points and lines.

    TRIANGLE_STRIP keeps every triangle front facing (odd ones swap their first two
    corners, spec §3.7.2.1); TRIANGLE_FAN is ``(0, i, i + 1)``.
    """
    idx = np.asarray(indices, np.int64).reshape(-1)
    if mode == 4:
        n = len(idx) - len(idx) % 3
        return idx[:n].reshape(-1, 3)
    if mode == 5:
        if len(idx) < 3:
            return np.zeros((0, 3), np.int64)
        i = np.arange(len(idx) - 2)
        odd = (i % 2) == 1
        a = np.where(odd, idx[i + 1], idx[i])
        b = np.where(odd, idx[i], idx[i + 1])
        return np.stack([a, b, idx[i + 2]], axis=1)
    if mode == 6:
        if len(idx) < 3:
            return np.zeros((0, 3), np.int64)
        i = np.arange(1, len(idx) - 1)
        return np.stack([np.full(len(i), idx[0]), idx[i], idx[i + 1]], axis=1)
    return None


def _number_list(value, n, what, name):
    if not isinstance(value, list) or len(value) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in value):
        raise InvalidMeshError(f"{what} must be {n} finite numbers", stage="load", path=name,
                               fix=_FIX)
    return np.asarray(value, np.float64)


def node_local_matrix(node: dict, name: str = "") -> np.ndarray:
    """(4, 4) local matrix of a node: ``matrix`` (column major) or T * R * S."""
    if "matrix" in node:
        return _number_list(node["matrix"], 16, "node.matrix", name).reshape(4, 4).T
    t = _number_list(node.get("translation", [0, 0, 0]), 3, "node.translation", name)
    x, y, z, w = _number_list(node.get("rotation", [0, 0, 0, 1]), 4, "node.rotation", name)
    s = _number_list(node.get("scale", [1, 1, 1]), 3, "node.scale", name)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm > 0:
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rot * s[None, :]
    m[:3, 3] = t
    return m
