"""Write a LOD chain into one glTF: ``MSFT_lod`` on the tree node, one mesh per level.

Level 0 is the document :func:`vegbake.io.gltf_write.gltf_document` writes for the tree; each
coarser level is written by the same function (so it has every attribute, in the same
encodings, wind included) and its mesh is moved into the level-0 document, where it shares
the materials, textures and the ``VEGBAKE_wind`` branch table.  The tree node gets
``extensions.MSFT_lod.ids`` (the nodes of the coarser levels, finest first) and
``extras.MSFT_screencoverage`` (one value per level: the fraction of the viewport height
below which the next level takes over; the last, 0, never culls), plus ``extras.vegbake_lod``
with each level's switch height in pixels, counts and predicted errors (docs/format.md).
"""

from __future__ import annotations

__all__ = ["chain_document", "LOD_EXTENSION", "level_report"]

LOD_EXTENSION = "MSFT_lod"


def _copy_accessor(doc, blob: bytearray, src_doc, src_blob: bytes, index: int) -> int:
    """Copy accessor ``index`` of ``src_doc`` (and the bytes of its view) into ``doc``."""
    acc = dict(src_doc["accessors"][index])
    if "bufferView" in acc:
        view = dict(src_doc["bufferViews"][acc["bufferView"]])
        start = view.get("byteOffset", 0)
        data = src_blob[start:start + view["byteLength"]]
        while len(blob) % 4:
            blob.append(0)
        view["byteOffset"] = len(blob)
        view["buffer"] = 0
        blob.extend(data)
        doc["bufferViews"].append(view)
        acc["bufferView"] = len(doc["bufferViews"]) - 1
    doc["accessors"].append(acc)
    return len(doc["accessors"]) - 1


def level_report(level) -> dict:
    """What the file (and the ``--json`` report) says about one level."""
    return {"level": int(level.index), "switchHeightPx": float(level.switch_height),
            "triangles": int(level.triangles),
            "barkTriangles": int(level.trunk.n_faces),
            "leafTriangles": int(level.leaves.n_faces) if level.leaves is not None else 0,
            "animated": bool(level.animated),
            "branches": int(level.branches_kept.sum()), "leaves": int(len(level.leaf_ids)),
            "predictedErrorPx": {k: float(v) for k, v in level.errors.items()
                                 if k.endswith("_px")}}


def chain_document(tree, document, **kw):
    """The glTF JSON and buffer of ``tree`` with all of ``tree.lods``.

    Parameters
    ----------
    tree : Tree
        With ``lods`` set by :func:`vegbake.lod.chain.lod_stage`.
    document : callable
        ``gltf_document(tree, **kw) -> (doc, blob)`` for one level.

    Returns
    -------
    doc : dict
    blob : bytes
    """
    from .chain import level_tree

    doc, blob = document(tree.replace(lods=()), **kw)
    blob = bytearray(blob)
    levels = tree.lods
    viewport = float(tree.meta.get("lod_options", {}).get("viewport_height", 1080.0))
    base_prims = doc["meshes"][0]["primitives"]
    ids = []
    level_kw = {k: v for k, v in kw.items() if k != "bin_uri"}
    for level in levels[1:]:
        # the leaf texture set is shared: leave it out of the level's own (discarded) images
        lt = level_tree(tree, level).replace(leaf=None)
        ldoc, lblob = document(lt, **level_kw)
        prims = []
        for i, p in enumerate(ldoc["meshes"][0]["primitives"]):
            q = {"attributes": {name: _copy_accessor(doc, blob, ldoc, lblob, a)
                                for name, a in p["attributes"].items()},
                 "indices": _copy_accessor(doc, blob, ldoc, lblob, p["indices"]),
                 "material": base_prims[i]["material"], "mode": p.get("mode", 4)}
            prims.append(q)
        doc["meshes"].append({"name": f"tree_lod{level.index}", "primitives": prims})
        doc["nodes"].append({"name": f"tree_lod{level.index}", "mesh": len(doc["meshes"]) - 1})
        ids.append(len(doc["nodes"]) - 1)
    coverage = [float(lv.switch_height) / viewport for lv in levels[1:]] + [0.0]
    node = doc["nodes"][0]
    node.setdefault("extensions", {})[LOD_EXTENSION] = {"ids": ids}
    node.setdefault("extras", {})["MSFT_screencoverage"] = coverage
    node["extras"]["vegbake_lod"] = {"viewportHeight": viewport,
                                     "levels": [level_report(lv) for lv in levels]}
    used = doc.setdefault("extensionsUsed", [])
    if LOD_EXTENSION not in used:
        used.append(LOD_EXTENSION)
    while len(blob) % 4:
        blob.append(0)
    doc["buffers"][0]["byteLength"] = len(blob)
    return doc, bytes(blob)
