"""The impostor level in the glTF: its node, mesh, textures and ``VEGBAKE_impostor``.

One primitive of two crossed cards (the fallback any engine draws: material ``impostor``,
baseColorTexture the colour atlas, alpha MASK, double sided, with the wind attributes of the
stem vertex at each row's height) carries ``extensions.VEGBAKE_impostor`` (docs/format.md):
the two atlases, the view grid, the quad's centre and half side, the radiance scale and the
sun the views were lit by.  vegbake's viewer and the three.js module draw the octahedral
impostor from it instead of the cards.
"""

from __future__ import annotations

__all__ = ["EXTENSION", "impostor_node", "impostor_report"]

EXTENSION = "VEGBAKE_impostor"


def _image(doc, blob: bytearray, png: bytes, name: str, sampler: int) -> int:
    while len(blob) % 4:
        blob.append(0)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)})
    blob.extend(png)
    doc.setdefault("images", []).append({"name": name, "mimeType": "image/png",
                                         "bufferView": len(doc["bufferViews"]) - 1})
    doc.setdefault("textures", []).append({"sampler": sampler, "source": len(doc["images"]) - 1,
                                           "name": name})
    return len(doc["textures"]) - 1


def impostor_node(doc, blob: bytearray, imp, add_accessor) -> int:
    """Append the impostor's node (and what it uses) to ``doc``/``blob``; its node index.

    Parameters
    ----------
    doc : dict
    blob : bytearray
    imp : vegbake.lod.impostor.Impostor (duck-typed: io does not import lod)
    add_accessor : callable
        ``add_accessor(doc, blob, array, kind, ctype=5126, target=34962, minmax=False)``.
    """
    import numpy as np

    from .images import encode_png

    samplers = doc.setdefault("samplers", [])
    samplers.append({"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071})
    sampler = len(samplers) - 1
    color = _image(doc, blob, encode_png(imp.color), "impostor_color", sampler)
    nd = _image(doc, blob, encode_png(imp.normal_depth), "impostor_normal_depth", sampler)
    doc["materials"].append({"name": "impostor", "alphaMode": "MASK", "alphaCutoff": 0.5,
                             "doubleSided": True, "pbrMetallicRoughness": {
                                 "baseColorTexture": {"index": color},
                                 "metallicFactor": 0.0, "roughnessFactor": 1.0}})
    attrs = {"POSITION": add_accessor(doc, blob, imp.positions, "VEC3", minmax=True),
             "NORMAL": add_accessor(doc, blob, imp.normals, "VEC3"),
             "TEXCOORD_0": add_accessor(doc, blob, imp.uvs, "VEC2")}
    if imp.sways:
        attrs.update({"_VEGBAKE_WIND_WEIGHTS": add_accessor(doc, blob, imp.weights, "VEC4"),
                      "_VEGBAKE_WIND_ROWS": add_accessor(doc, blob, imp.rows, "VEC4"),
                      "_VEGBAKE_LEAF_PIVOT": add_accessor(doc, blob, imp.pivot, "VEC4")})
        if getattr(imp, "curve", None) is not None:        # the stem vertex's curve offsets
            attrs.update({f"_VEGBAKE_WIND_CURVE_{n}": add_accessor(doc, blob,
                                                                   imp.curve[:, :, j], "VEC4")
                          for j, n in enumerate("XYZ")})
    idx = add_accessor(doc, blob, imp.faces.reshape(-1), "SCALAR", ctype=5123, target=34963)
    ext = {"layout": "hemi-octahedral", "views": int(imp.views), "tileSize": int(imp.tile),
           "rows": int(imp.n_rows), "colorTexture": {"index": color},
           "normalDepthTexture": {"index": nd},
           "center": [float(x) for x in np.asarray(imp.center, np.float32)],
           "radius": float(np.float32(imp.radius)),
           "radianceScale": float(np.float32(imp.radiance_scale)),
           "sun": [float(x) for x in np.asarray(imp.sun, np.float32)]}
    gain = getattr(imp, "level_gain", None)
    if gain is not None and len(gain):
        ext["levelGain"] = [[float(x) for x in g] for g in np.asarray(gain, np.float32)]
        ext["levelGainFirstLod"] = int(imp.gain_first_lod)
    vg = getattr(imp, "view_gain", None)
    if vg is not None and len(vg):
        # per view (column i, row j at j * views + i) the levels' gains, 4 decimals
        ext["viewLevelGain"] = [[round(float(x), 4) for x in v.reshape(-1)]
                                for v in np.asarray(vg, np.float64)]
    doc["meshes"].append({"name": "tree_impostor", "primitives": [
        {"attributes": attrs, "indices": idx, "material": len(doc["materials"]) - 1,
         "mode": 4, "extensions": {EXTENSION: ext}}]})
    doc["nodes"].append({"name": "tree_impostor", "mesh": len(doc["meshes"]) - 1})
    used = doc.setdefault("extensionsUsed", [])
    if EXTENSION not in used:
        used.append(EXTENSION)
    return len(doc["nodes"]) - 1


def impostor_report(imp, index: int) -> dict:
    """The ``vegbake_lod`` entry of the impostor level."""
    return {"level": int(index), "switchHeightPx": float(imp.switch_height),
            "triangles": int(imp.triangles), "barkTriangles": 0,
            "leafTriangles": int(imp.triangles), "animated": bool(imp.sways), "impostor": True,
            "views": int(imp.views), "tileSize": int(imp.tile),
            "atlas": [int(imp.color.shape[1]), int(imp.color.shape[0])],
            "swayPx": float(getattr(imp, "sway_px", 0.0)),
            "predictedErrorPx": {}}
