"""``vegbake inspect``: what a vegbake glTF holds (counts, attributes, bytes per part)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError, VegbakeError
from .common import emit_json, json_option, require_built

__all__ = ["inspect_cmd", "inspect_file"]

_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_CSIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}


def inspect_file(path) -> dict:
    """Summarise a glTF/GLB file.

    The container, the JSON and every buffer and bufferView range are checked by vegbake's
    own reader (:class:`vegbake.io.gltf_data.GltfData`): a truncated or malformed file is a
    one-line :class:`InputError` saying what is wrong (a chunk past the end, no BIN chunk...).

    Returns
    -------
    dict
        ``primitives`` (name, vertices, triangles, attributes with their bytes), ``images``
        (name, bytes), ``wind`` (the VEGBAKE_wind extension's counts), ``leaf`` (whether the
        VEGBAKE_leaf material extension is present) and ``bytes`` (file size).
    """
    from ..io.gltf_data import GltfData
    from ..io.source import check_regular_file

    path = Path(path)
    check_regular_file(path, "inspect", fix="pass the .glb or .gltf that `vegbake build` wrote")
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if path.suffix.lower() == ".glb" and magic != b"glTF":
        raise InputError(f"not a GLB file (it starts with {magic!r}, a GLB with b'glTF')",
                         stage="inspect", path=str(path),
                         fix="pass a .glb or .gltf file (re-export it if it was one)")
    data = GltfData.open(path, stage="inspect")
    _check_bytes(data)
    try:
        return _summary(data, path)
    except VegbakeError:
        raise
    except (KeyError, IndexError, TypeError, AttributeError, ValueError) as exc:
        what = " ".join(str(exc).split())[:80]
        raise InputError(f"malformed glTF JSON ({type(exc).__name__}{f': {what}' if what else ''})",
                         stage="inspect", path=str(path),
                         fix="re-export the file, or check it with the Khronos glTF validator") \
            from None


def _check_bytes(data) -> None:
    """Every buffer present (a GLB's BIN chunk included) and every bufferView inside it."""
    for i in range(len(data._list("buffers"))):
        data.buffer(i)
    for i, bv in enumerate(data._list("bufferViews")):
        bv = data.item("bufferViews", i)
        ext = (bv.get("extensions") or {}).get("EXT_meshopt_compression")
        src = ext if isinstance(ext, dict) else bv
        data._range(data.buffer(src.get("buffer")), src.get("byteOffset", 0),
                    src.get("byteLength"), f"bufferView {i}")


def _summary(data, path: Path) -> dict:
    doc = data.json

    def acc_bytes(i):
        a = data.item("accessors", i, "accessor")
        return a["count"] * _WIDTH[a["type"]] * _CSIZE[a["componentType"]]

    prims = []
    for m in range(len(data._list("meshes"))):
        mesh = data.item("meshes", m)
        for k, p in enumerate(mesh.get("primitives") or []):
            if not isinstance(p, dict) or not isinstance(p.get("attributes"), dict) \
                    or "POSITION" not in p["attributes"]:
                raise InputError(f"mesh {m} primitive {k} has no POSITION attribute",
                                 stage="inspect", path=str(path),
                                 fix="re-export the file, or check it with the Khronos glTF "
                                     "validator")
            attrs = {name: {"accessor": idx, "type": data.item("accessors", idx)["type"],
                            "bytes": acc_bytes(idx)}
                     for name, idx in p["attributes"].items() if idx is not None}
            mat = (data.item("materials", p["material"], "primitive material").get("name")
                   if p.get("material") is not None else None)
            pos = data.item("accessors", p["attributes"]["POSITION"])
            idx = p.get("indices")
            tris = (data.item("accessors", idx)["count"] // 3 if idx is not None
                    else pos["count"] // 3)
            prims.append({"mesh": mesh.get("name"), "primitive": k, "material": mat,
                          "vertices": pos["count"], "triangles": tris, "attributes": attrs,
                          "indexBytes": acc_bytes(idx) if idx is not None else 0})
    images = []
    for i in range(len(data._list("images"))):
        im = data.item("images", i)
        bv = im.get("bufferView")
        images.append({"name": im.get("name"), "bytes": data.item("bufferViews", bv)["byteLength"]
                       if bv is not None else None})
    ext = (doc.get("extensions") or {}).get("VEGBAKE_wind")
    wind = None
    if ext:
        wind = {k: ext.get(k) for k in ("version", "levels", "rows", "branches",
                                       "branchesPerLevel", "height")}
        wind["branchTableBytes"] = acc_bytes(ext["branchTable"])
        wind["stems"] = _stems(data, ext)
        wind["parameters"] = ext.get("parameters")
        u = ext.get("uncertain") or {}
        wind["uncertain"] = {k: {"count": len(u.get(k) or []), "at": list(u.get(k) or [])}
                             for k in ("ambiguousParents", "orphans", "farLeaves")}
    materials = [data.item("materials", i) for i in range(len(data._list("materials")))]
    leaf = any((m.get("extensions") or {}).get("VEGBAKE_leaf") for m in materials)
    asset = doc.get("asset") if isinstance(doc.get("asset"), dict) else {}
    by_vegbake = str(asset.get("generator") or "").startswith("vegbake")
    return {"lods": _lod_chain(data), "file": str(path), "bytes": path.stat().st_size,
            "primitives": prims, "images": images, "wind": wind, "leafTranslucency": leaf,
            "materials": [_material_info(data, m, by_vegbake) for m in materials],
            "extensionsUsed": doc.get("extensionsUsed") or []}


_SLOTS = (("base_color", ("pbrMetallicRoughness", "baseColorTexture")),
          ("metallic_roughness", ("pbrMetallicRoughness", "metallicRoughnessTexture")),
          ("normal", ("normalTexture",)), ("occlusion", ("occlusionTexture",)))


def _material_info(data, m: dict, by_vegbake: bool) -> dict:
    """Per material, its textures and where each came from: the file's own record
    (``extras.vegbake_textures``: input, converted or generated), else, in a file vegbake
    wrote, vegbake's procedural material (every texture generated)."""
    extras = m.get("extras") if isinstance(m.get("extras"), dict) else {}
    record = extras.get("vegbake_textures")
    if isinstance(record, dict):
        return {"name": m.get("name"), "source": "input", "textures": record}
    tex = {}
    for slot, keys in _SLOTS:
        info = m
        for k in keys:
            info = info.get(k) if isinstance(info, dict) else None
        if isinstance(info, dict) and info.get("index") is not None:
            t = data.item("textures", info["index"], f"{slot} texture")
            src = t.get("source")
            name = data.item("images", src, "texture source").get("name") if src is not None \
                else None
            tex[slot] = {"provenance": "generated" if by_vegbake else "unknown", "image": name}
    if (m.get("extensions") or {}).get("VEGBAKE_leaf") and by_vegbake:
        for slot in ("thickness", "translucency", "hl2"):
            tex[slot] = {"provenance": "generated", "note": "procedural"}
    return {"name": m.get("name"), "source": "procedural" if by_vegbake else "unknown",
            "textures": tex}


def _stems(data, ext):
    """Stems: the level-0 rows of the branch table (texel 3's alpha is the row's level; a
    continuation shares its stem's row), or None if the table cannot be read."""
    import numpy as np

    try:
        table = np.asarray(data.accessor(int(ext["branchTable"]), as_float=True),
                           np.float64).reshape(-1, 16)
        return int((np.round(table[:int(ext["rows"]), 15]) == 0).sum())
    except Exception:  # an unreadable table is reported as unknown, the rest still shown
        return None


def _lod_chain(data) -> list:
    """The MSFT_lod levels of the scene's first node: node, mesh and what vegbake_lod says."""
    nodes = data._list("nodes")
    if not nodes:
        return []
    if data._list("scenes"):
        scene = data.item("scenes", data.json.get("scene") or 0, "scene")
        root = data.item("nodes", (scene.get("nodes") or [0])[0], "scene node")
    else:
        root = data.item("nodes", 0)
    ids = ((root.get("extensions") or {}).get("MSFT_lod") or {}).get("ids") or []
    if not ids:
        return []
    extras = root.get("extras") if isinstance(root.get("extras"), dict) else {}
    info = (extras.get("vegbake_lod") or {}).get("levels") or []
    cover = extras.get("MSFT_screencoverage") or []
    out = []
    chain = [root] + [data.item("nodes", i, "MSFT_lod node") for i in ids
                      if isinstance(i, int) and 0 <= i < len(nodes)]
    for k, node in enumerate(chain):
        mesh = node.get("mesh")
        row = {"level": k, "node": node.get("name"),
               "mesh": data.item("meshes", mesh, "node mesh").get("name")
               if mesh is not None else None}
        if k < len(cover):
            row["screenCoverage"] = cover[k]
        if k < len(info):
            row.update({key: info[k].get(key) for key in ("switchHeightPx", "triangles",
                                                         "animated")})
        out.append(row)
    return out


@click.command("inspect")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("-v", "--verbose", count=True,
              help="Also list where the hierarchy was unsure (ambiguous parents, orphans, "
                   "far leaves).")
@json_option
def inspect_cmd(path, verbose, as_json):
    """Show what a vegbake glTF holds: branches per level, vertices, attributes, bytes, and
    where the hierarchy was unsure."""
    require_built(path, "inspect", "vegbake inspect {glb}")
    info = inspect_file(path)
    if info["wind"] is None:
        click.echo(f"inspect: warning: {path} has no VEGBAKE_wind extension, so it will not sway "
                   "in wind; build it with `vegbake build`", err=True)
    if as_json:
        emit_json(info)
        return
    click.echo(f"{info['file']}: {info['bytes']:,} bytes")
    w = info["wind"]
    if w:
        click.echo(f"  wind: {w['branches']} branches, per level {w['branchesPerLevel']}, "
                   f"{w['levels']} levels with data, {w['rows']} rows "
                   f"({w['branchTableBytes']:,} bytes), height {w['height']:.3f} m, "
                   f"{'?' if w['stems'] is None else w['stems']} stem(s)")
        u = w["uncertain"]
        click.echo(f"  unsure: {u['ambiguousParents']['count']} ambiguous parents, "
                   f"{u['orphans']['count']} orphans, {u['farLeaves']['count']} leaves farther "
                   "than their size from every branch" + ("" if verbose else " (-v lists them)"))
        if verbose:
            for key, what in (("ambiguousParents", "ambiguous parent: branch base"),
                              ("orphans", "orphan: branch base"),
                              ("farLeaves", "far leaf: petiole")):
                for p in u[key]["at"]:
                    click.echo(f"    {what} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f})")
    for lv in info["lods"]:
        click.echo(f"  LOD {lv['level']} ({lv['mesh']}): drawn up to "
                   f"{lv.get('switchHeightPx') or 0:g} px tall, {lv.get('triangles') or 0:,} "
                   f"triangles{'' if lv.get('animated', True) else ', static'}")
    lod_mesh = {lv["mesh"]: lv["level"] for lv in info["lods"]}
    for p in info["primitives"]:
        tag = f"LOD {lod_mesh[p['mesh']]} " if p["mesh"] in lod_mesh else ""
        click.echo(f"  {tag}{p['material'] or p['mesh']}: {p['vertices']:,} vertices, "
                   f"{p['triangles']:,} triangles, indices {p['indexBytes']:,} bytes")
        for name, a in p["attributes"].items():
            click.echo(f"    {name:<24} {a['type']:<5} {a['bytes']:>10,} bytes")
    for im in info["images"]:
        click.echo(f"  image {im['name']}: {im['bytes']:,} bytes")
    for m in info["materials"]:
        parts = []
        for slot, t in m["textures"].items():
            what = t.get("image") or t.get("note") or ""
            parts.append(f"{slot} {t['provenance']}" + (f" ({what})" if what else ""))
        click.echo(f"  material {m['name']} ({m['source']}): " + (", ".join(parts) or "no textures"))
    click.echo(f"  leaf translucency: {'yes' if info['leafTranslucency'] else 'no'}")
