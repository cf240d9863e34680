"""``vegbake inspect``: what a vegbake glTF holds (counts, attributes, bytes per part)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError
from .common import emit_json, json_option

__all__ = ["inspect_cmd", "inspect_file"]

_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_CSIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}


def inspect_file(path) -> dict:
    """Summarise a glTF/GLB file.

    Returns
    -------
    dict
        ``primitives`` (name, vertices, triangles, attributes with their bytes), ``images``
        (name, bytes), ``wind`` (the VEGBAKE_wind extension's counts), ``leaf`` (whether the
        VEGBAKE_leaf material extension is present) and ``bytes`` (file size).
    """
    import pygltflib

    path = Path(path)
    from ..io.source import check_regular_file

    check_regular_file(path, "inspect", fix="pass the .glb or .gltf that `vegbake build` wrote")
    from ..io.gltf_data import GltfData

    GltfData.open(path, stage="inspect")  # the document's shape: one line for a malformed file
    try:
        g = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises many kinds on garbage input
        raise InputError(f"not a readable glTF ({type(exc).__name__})", stage="inspect",
                         path=str(path), fix="pass a .glb or .gltf file") from None
    if g is None:
        raise InputError("not a readable glTF", stage="inspect", path=str(path),
                         fix="pass a .glb or .gltf file")

    def acc_bytes(i):
        a = g.accessors[i]
        return a.count * _WIDTH[a.type] * _CSIZE[a.componentType]

    prims = []
    for mesh in g.meshes:
        for k, p in enumerate(mesh.primitives):
            # pygltflib keeps standard and custom attributes alike as fields of `attributes`
            attrs = {name: {"accessor": idx, "type": g.accessors[idx].type, "bytes": acc_bytes(idx)}
                     for name, idx in vars(p.attributes).items() if idx is not None}
            mat = g.materials[p.material].name if p.material is not None else None
            pos = g.accessors[p.attributes.POSITION]
            tris = g.accessors[p.indices].count // 3 if p.indices is not None else pos.count // 3
            prims.append({"mesh": mesh.name, "primitive": k, "material": mat,
                          "vertices": pos.count, "triangles": tris, "attributes": attrs,
                          "indexBytes": acc_bytes(p.indices) if p.indices is not None else 0})
    images = [{"name": im.name, "bytes": g.bufferViews[im.bufferView].byteLength
               if im.bufferView is not None else None} for im in g.images]
    ext = (g.extensions or {}).get("VEGBAKE_wind")
    wind = None
    if ext:
        wind = {k: ext.get(k) for k in ("version", "levels", "rows", "branches",
                                       "branchesPerLevel", "height")}
        wind["branchTableBytes"] = acc_bytes(ext["branchTable"])
        wind["parameters"] = ext.get("parameters")
        u = ext.get("uncertain") or {}
        wind["uncertain"] = {k: {"count": len(u.get(k) or []), "at": list(u.get(k) or [])}
                             for k in ("ambiguousParents", "orphans", "farLeaves")}
    leaf = any((m.extensions or {}).get("VEGBAKE_leaf") for m in g.materials)
    lods = _lod_chain(g)
    by_vegbake = str((g.asset.generator if g.asset else "") or "").startswith("vegbake")
    return {"lods": lods, "file": str(path), "bytes": path.stat().st_size, "primitives": prims,
            "images": images, "wind": wind, "leafTranslucency": leaf,
            "materials": [_material_info(g, m, by_vegbake) for m in g.materials],
            "extensionsUsed": g.extensionsUsed or []}


_SLOTS = (("base_color", ("pbrMetallicRoughness", "baseColorTexture")),
          ("metallic_roughness", ("pbrMetallicRoughness", "metallicRoughnessTexture")),
          ("normal", ("normalTexture",)), ("occlusion", ("occlusionTexture",)))


def _material_info(g, m, by_vegbake: bool) -> dict:
    """Per material, its textures and where each came from: the file's own record
    (``extras.vegbake_textures``: input, converted or generated), else, in a file vegbake
    wrote, vegbake's procedural material (every texture generated)."""
    extras = m.extras if isinstance(m.extras, dict) else {}
    record = extras.get("vegbake_textures")
    if isinstance(record, dict):
        return {"name": m.name, "source": "input", "textures": record}
    tex = {}
    d = m.to_dict() if hasattr(m, "to_dict") else {}
    for slot, keys in _SLOTS:
        info = d
        for k in keys:
            info = info.get(k) if isinstance(info, dict) else None
        if isinstance(info, dict) and info.get("index") is not None:
            t = g.textures[info["index"]]
            name = g.images[t.source].name if t.source is not None else None
            tex[slot] = {"provenance": "generated" if by_vegbake else "unknown", "image": name}
    if (m.extensions or {}).get("VEGBAKE_leaf") and by_vegbake:
        for slot in ("thickness", "translucency", "hl2"):
            tex[slot] = {"provenance": "generated", "note": "procedural"}
    return {"name": m.name, "source": "procedural" if by_vegbake else "unknown", "textures": tex}


def _lod_chain(g) -> list:
    """The MSFT_lod levels of the scene's first node: node, mesh and what vegbake_lod says."""
    if not g.nodes:
        return []
    root = g.nodes[(g.scenes[g.scene or 0].nodes or [0])[0]] if g.scenes else g.nodes[0]
    ids = ((root.extensions or {}).get("MSFT_lod") or {}).get("ids") or []
    if not ids:
        return []
    extras = root.extras if isinstance(root.extras, dict) else {}
    info = (extras.get("vegbake_lod") or {}).get("levels") or []
    cover = extras.get("MSFT_screencoverage") or []
    out = []
    for k, node in enumerate([root] + [g.nodes[i] for i in ids if i < len(g.nodes)]):
        row = {"level": k, "node": node.name, "mesh": g.meshes[node.mesh].name
               if node.mesh is not None else None}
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
                   f"({w['branchTableBytes']:,} bytes), height {w['height']:.3f} m")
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
