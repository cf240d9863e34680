"""Coarser levels that index into LOD 0's vertices (docs/lod.md, "Size").

Every vertex of a level is a LOD-0 vertex with the same normal, UV, tangent, AO and wind data
(the LOD stage keeps them); only a scaled leaf card's corners move.  So a level's primitive
references LOD 0's vertex accessors and has its own indices; its leaves' POSITION is LOD 0's
with the moved corners replaced (its own accessor, the only attribute a level stores).  A
static level leaves out the wind attributes.  Where LOD 0 has several primitives of a kind
(one per kept input material, sharing one vertex set), the level has one primitive per LOD-0
primitive of the same kind and material, holding the level's faces of that material
(``Mesh.face_material``), with that primitive's material.
"""

from __future__ import annotations

import numpy as np

__all__ = ["shared_primitives", "WIND_ATTRIBUTES"]

#: Attribute names (prefixes) a static level leaves out.
WIND_ATTRIBUTES = ("_VEGBAKE_WIND_", "_VEGBAKE_LEAF_PIVOT")
FLOAT, USHORT, UINT = 5126, 5123, 5125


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
    if pos0 is None:  # the writer's own LOD 0 is plain FLOAT: a broken invariant, not input
        raise ValueError("LOD 0's leaf POSITION is not a plain FLOAT VEC3 accessor")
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


def shared_primitives(doc, blob: bytearray, level, base_prims, keys):
    """The primitives of ``level`` over LOD 0's vertex accessors.

    Parameters
    ----------
    doc, blob :
        The LOD-0 document being written (accessors and views are appended).
    level : LodLevel
        ``trunk``, ``leaves`` (None or a Mesh, ``face_material`` per face or None),
        ``trunk_source``, ``leaf_source``, ``animated``.
    base_prims : list of dict
        LOD 0's primitives.
    keys : list of (str, int or None)
        Per LOD-0 primitive, its kind and material key (io/gltf_write.py).

    Returns
    -------
    list of dict
        One per LOD-0 primitive of the level's kinds and materials that has faces.
    """
    parts = [("bark", level.trunk, level.trunk_source)]
    if level.leaves is not None and level.leaves.n_faces:
        parts.append(("leaves", level.leaves, level.leaf_source))
    prims = []
    for kind, mesh, source in parts:
        mine = [i for i, (kd, _) in enumerate(keys) if kd == kind]
        if not mine:
            raise ValueError(f"a LOD level has {kind} but LOD 0 has none")
        faces_all = np.asarray(source, np.int64)[np.asarray(mesh.faces, np.int64)]
        fm = getattr(mesh, "face_material", None)
        position = None
        for i in mine:
            faces = faces_all
            if len(mine) > 1 and fm is not None:
                faces = faces_all[np.asarray(fm) == keys[i][1]]
            if not len(faces):
                continue
            base = base_prims[i]
            attrs = {k: v for k, v in base["attributes"].items()
                     if level.animated or not k.startswith(WIND_ATTRIBUTES)}
            n = int(doc["accessors"][attrs["POSITION"]]["count"])
            if kind == "leaves":       # one moved POSITION for all of the level's leaves
                if position is None:
                    position = _level_positions(doc, blob, attrs["POSITION"], mesh.positions,
                                                source)
                attrs["POSITION"] = position
            prims.append({"attributes": attrs, "indices": _indices(doc, blob, faces, n),
                          "material": base["material"], "mode": base.get("mode", 4)})
    return prims
