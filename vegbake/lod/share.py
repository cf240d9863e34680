"""Coarser levels that index into LOD 0's vertices (docs/lod.md, "Size").

Every vertex of a level is a LOD-0 vertex with the same normal, UV, tangent, AO and wind data
(lod/chain.py); only a scaled leaf card's corners move.  So a level's primitive references
LOD 0's vertex accessors and has its own indices; its leaves' POSITION is LOD 0's with the
moved corners replaced (its own accessor, the only attribute a level stores).  A static
level leaves out the wind attributes.  Where LOD 0 has several primitives of a kind (one per kept input material) or an encoding the
level's positions cannot follow, the level keeps its own copies (:func:`shared_primitives`
returns None).
"""

from __future__ import annotations

import numpy as np

__all__ = ["shared_primitives", "WIND_ATTRIBUTES"]

#: Attribute names (prefixes) a static level leaves out.
WIND_ATTRIBUTES = ("_VEGBAKE_WIND_", "_VEGBAKE_LEAF_PIVOT")
FLOAT, USHORT, UINT = 5126, 5123, 5125


def _kind(prim) -> str:
    return "leaves" if "_VEGBAKE_LEAF_PIVOT" in prim["attributes"] else "bark"


def _append_view(doc, blob: bytearray, data: bytes, target=None) -> int:
    while len(blob) % 4:
        blob.append(0)
    view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)}
    if target is not None:
        view["target"] = target
    blob.extend(data)
    doc["bufferViews"].append(view)
    return len(doc["bufferViews"]) - 1


def _indices(doc, blob, faces_lod0: np.ndarray, n_vertices: int) -> int:
    """An index accessor (uint16 where LOD 0's vertex count allows, else uint32)."""
    small = n_vertices <= 65535
    a = np.ascontiguousarray(faces_lod0.reshape(-1), np.uint16 if small else np.uint32)
    view = _append_view(doc, blob, a.tobytes(), target=34963)
    doc["accessors"].append({"bufferView": view, "componentType": USHORT if small else UINT,
                             "count": int(len(a)), "type": "SCALAR"})
    return len(doc["accessors"]) - 1


def _read_vec3(doc, blob, index: int):
    """The float32 (n, 3) values of a plain (non-sparse, tightly packed) FLOAT VEC3 accessor,
    or None."""
    acc = doc["accessors"][index]
    if (acc.get("componentType") != FLOAT or acc.get("normalized") or "sparse" in acc
            or acc.get("type") != "VEC3" or "bufferView" not in acc):
        return None
    view = doc["bufferViews"][acc["bufferView"]]
    if view.get("byteStride", 12) != 12:
        return None
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(bytes(blob[start:start + 12 * acc["count"]]), np.float32).reshape(-1, 3)


def _level_positions(doc, blob, base: int, positions: np.ndarray, source: np.ndarray):
    """POSITION of a level's leaves: LOD 0's accessor ``base`` where no corner moved, else a
    FLOAT accessor of LOD 0's length with the moved corners replaced (dense: with a sparse
    POSITION, glTF-Transform's prune and dedup wrote a wrong ``windSpace`` through
    js/gltf-transform's bounds check, measured on ``small``)."""
    pos0 = _read_vec3(doc, blob, base)
    if pos0 is None:
        return None
    new = pos0.copy()
    new[source] = np.asarray(positions, np.float32)
    if not (new != pos0).any():
        return base
    view = _append_view(doc, blob, np.ascontiguousarray(new).tobytes(), target=34962)
    doc["accessors"].append({"bufferView": view, "componentType": FLOAT,
                             "count": int(len(new)), "type": "VEC3",
                             "min": [float(x) for x in new.min(axis=0)],
                             "max": [float(x) for x in new.max(axis=0)]})
    return len(doc["accessors"]) - 1


def shared_primitives(doc, blob: bytearray, level, base_prims):
    """The primitives of ``level`` over LOD 0's vertex accessors, or None where they cannot be.

    Parameters
    ----------
    doc, blob :
        The LOD-0 document being written (accessors and views are appended).
    level : LodLevel
    base_prims : list of dict
        LOD 0's primitives.

    Returns
    -------
    list of dict or None
    """
    kinds = [_kind(p) for p in base_prims]
    if kinds.count("bark") != 1 or kinds.count("leaves") > 1:
        return None
    parts = [("bark", level.trunk, level.trunk_source)]
    if level.leaves is not None and level.leaves.n_faces:
        if "leaves" not in kinds:
            return None
        parts.append(("leaves", level.leaves, level.leaf_source))
    prims = []
    for kind, mesh, source in parts:
        base = base_prims[kinds.index(kind)]
        attrs = {k: v for k, v in base["attributes"].items()
                 if level.animated or not k.startswith(WIND_ATTRIBUTES)}
        n = int(doc["accessors"][attrs["POSITION"]]["count"])
        if kind == "leaves":
            pos = _level_positions(doc, blob, attrs["POSITION"], mesh.positions, source)
            if pos is None:
                return None
            attrs["POSITION"] = pos
        faces = np.asarray(source, np.int64)[np.asarray(mesh.faces, np.int64)]
        prims.append({"attributes": attrs, "indices": _indices(doc, blob, faces, n),
                      "material": base["material"], "mode": base.get("mode", 4)})
    return prims
