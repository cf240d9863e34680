"""Write a LOD chain into one glTF: ``MSFT_lod`` on the tree node, one mesh per level.

The writer is given the levels (``tree.lods``, made by the LOD stage, vegbake/lod/) and
writes them without knowing how they were made: each level has its bark and leaf meshes,
every vertex a LOD-0 vertex (``trunk_source``, ``leaf_source``), its switch height, whether
it is animated, and a report (``errors``).  Level 0 is the document
:func:`vegbake.io.gltf_write.gltf_document` writes for the tree; each coarser level's
primitives index into LOD 0's vertex accessors (io/gltf_lod_share.py: own indices, the
leaves' own POSITION with the moved corners, no wind attributes on a static level), one
primitive per LOD-0 primitive of the same kind and material, so levels share the materials,
textures and the ``VEGBAKE_wind`` branch table.  The tree node gets
``extensions.MSFT_lod.ids`` (the nodes of the coarser levels, finest first) and
``extras.MSFT_screencoverage`` (one value per level: the fraction of the viewport height
below which the next level takes over; the last, 0, never culls), plus ``extras.vegbake_lod``
with each level's switch height in pixels, counts and predicted errors (docs/format.md).
"""

from __future__ import annotations

__all__ = ["chain_document", "LOD_EXTENSION", "level_report", "impostor_report"]

LOD_EXTENSION = "MSFT_lod"


def _add_accessor(doc, blob: bytearray, array, kind: str, *, ctype=5126, target=34962,
                  minmax=False) -> int:
    import numpy as np

    dt = {5126: np.float32, 5123: np.uint16}[ctype]
    a = np.ascontiguousarray(array).astype(dt)
    while len(blob) % 4:
        blob.append(0)
    view = {"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes}
    if target is not None:
        view["target"] = target
    blob.extend(a.tobytes())
    doc["bufferViews"].append(view)
    acc = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": ctype,
           "count": int(len(a)), "type": kind}
    if minmax:
        flat = a.reshape(len(a), -1)
        acc["min"] = [float(x) for x in flat.min(axis=0)]
        acc["max"] = [float(x) for x in flat.max(axis=0)]
    doc["accessors"].append(acc)
    return len(doc["accessors"]) - 1


def _impostor_node(doc, blob: bytearray, imp) -> int:
    """The impostor level's node (io/gltf_impostor.py: cards + ``VEGBAKE_impostor``)."""
    from .gltf_impostor import impostor_node

    return impostor_node(doc, blob, imp, _add_accessor)


def _measured(row, key: str = "measured") -> dict:
    """The criteria measured at a level's switch height (lod/measured.py), for the file;
    ``measuredNext`` (at the next level's height) also says where (``pixels``)."""
    if not row:
        return {}
    out = {c.upper(): round(float(row[c]), 4) for c in ("c1", "c2", "c3", "c4")}
    out["pass"] = bool(row["pass"])
    if key != "measured":
        out["pixels"] = float(row["pixels"])
    return {key: out}


def impostor_report(imp, index: int) -> dict:
    """The ``vegbake_lod`` entry of the impostor level (io/gltf_impostor.py)."""
    from .gltf_impostor import impostor_report as report

    return {**report(imp, index), **_measured(getattr(imp, "measured", None))}


def level_report(level) -> dict:
    """What the file (and the ``--json`` report) says about one level."""
    return {"level": int(level.index), "switchHeightPx": float(level.switch_height),
            "triangles": int(level.triangles),
            "barkTriangles": int(level.trunk.n_faces),
            "leafTriangles": int(level.leaves.n_faces) if level.leaves is not None else 0,
            "animated": bool(level.animated),
            "branches": int(level.branches_kept.sum()), "leaves": int(len(level.leaf_ids)),
            "predictedErrorPx": {k: float(v) for k, v in level.errors.items()
                                 if k.endswith("_px")},
            **_measured(level.errors.get("measured")),
            **_measured(level.errors.get("measured_next"), "measuredNext")}


def chain_document(tree, level0):
    """The glTF JSON and buffer of ``tree`` with all of ``tree.lods``.

    Parameters
    ----------
    tree : Tree
        With ``lods`` (and, in ``meta["impostor"]``, the impostor level) set.
    level0 : callable
        ``level0(tree) -> (doc, blob (bytearray), keys)``: LOD 0's document, its buffer and
        each primitive's (kind, material key).

    Returns
    -------
    doc : dict
    blob : bytearray
    """
    from .gltf_lod_share import shared_primitives

    doc, blob, keys = level0(tree.replace(lods=()))
    levels = tree.lods
    viewport = float(tree.meta.get("lod_options", {}).get("viewport_height", 1080.0))
    base_prims = doc["meshes"][0]["primitives"]
    ids = []
    for level in levels[1:]:
        # the level indexes into LOD 0's vertices (io/gltf_lod_share.py)
        prims = shared_primitives(doc, blob, level, base_prims, keys)
        doc["meshes"].append({"name": f"tree_lod{level.index}", "primitives": prims})
        doc["nodes"].append({"name": f"tree_lod{level.index}", "mesh": len(doc["meshes"]) - 1})
        ids.append(len(doc["nodes"]) - 1)
    imp = tree.meta.get("impostor")
    if imp is not None:
        ids.append(_impostor_node(doc, blob, imp))
    heights = [float(lv.switch_height) for lv in levels[1:]]
    if imp is not None:
        heights.append(float(imp.switch_height))
    coverage = [h / viewport for h in heights] + [0.0]
    node = doc["nodes"][0]
    node.setdefault("extensions", {})[LOD_EXTENSION] = {"ids": ids}
    node.setdefault("extras", {})["MSFT_screencoverage"] = coverage
    reports = [level_report(lv) for lv in levels]
    if imp is not None:
        reports.append(impostor_report(imp, len(levels)))
    node["extras"]["vegbake_lod"] = {"viewportHeight": viewport, "levels": reports}
    used = doc.setdefault("extensionsUsed", [])
    if LOD_EXTENSION not in used:
        used.append(LOD_EXTENSION)
    while len(blob) % 4:
        blob.append(0)
    doc["buffers"][0]["byteLength"] = len(blob)
    return doc, blob
