"""FBX materials into :class:`vegbake.materials.Material` (the output keeps them).

ufbx maps each FBX material (the classic Lambert/Phong ``DiffuseColor``, ``NormalMap``,
``TransparentColor`` ... and the PBR conventions of Blender, 3ds Max and Maya) onto PBR
slots; vegbake reads its ``pbr`` view: base colour (value and map), base factor, roughness,
metalness, normal map, opacity and ambient occlusion.  Colours are read as sRGB and made
linear, as three.js's FBXLoader and vegbake's MTL reader do.  A map's image is the file's
**embedded content** (``embed_textures``: the same bytes), else the file its
``RelativeFilename`` names beside the FBX (confined to the model's folder like any side file;
the absolute ``FileName`` only when there is no relative name).  A map's UV scale and offset (ufbx's ``uv_to_texture``)
become ``KHR_texture_transform`` as an MTL ``-s``/``-o`` does.

Two halves: :func:`collect` runs in the ufbx child process (:mod:`vegbake.io.fbx`) and turns
the materials into JSON records and image blobs; :func:`build` makes the materials in the
loader's process.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..materials import Material, TextureRef
from .textures import finish_pbr

__all__ = ["collect", "build"]

#: Material slot -> ufbx ``pbr`` map.
_SLOTS = (("base_color", "base_color"), ("normal", "normal_map"), ("roughness", "roughness"),
          ("metallic", "metalness"), ("opacity", "opacity"), ("occlusion", "ambient_occlusion"))


def _srgb_to_linear(c: float) -> float:
    c = min(max(float(c), 0.0), 1.0)
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def collect(materials: list, keep: list, blobs: list) -> list:
    """JSON records of ufbx materials (each kept alive in ``keep``); image bytes go to ``blobs``.

    Runs in the child process: every ufbx object read stays referenced (freeing some crashed
    ufbx 0.0.5, see :func:`vegbake.io.fbx.read_fbx`).
    """
    out, seen = [], set()
    for mat in materials:
        name = str(mat.name or "")
        if name in seen:
            continue
        seen.add(name)
        pbr = mat.pbr
        keep.append(pbr)
        rec = {"name": name, "textures": {}}
        for slot, key in _SLOTS:
            mm = getattr(pbr, key)
            keep.append(mm)
            value = tuple(mm.value_vec4)
            rec[f"{slot}_value"] = [float(x) for x in value] if mm.has_value else None
            tex = mm.texture
            if tex is None:
                continue
            keep.append(tex)
            content = tex.content
            keep.append(content)
            blob = -1
            if content is not None and len(content):
                blobs.append(bytes(content))
                blob = len(blobs) - 1
            m = tex.uv_to_texture
            keep.append(m)
            rec["textures"][slot] = {
                "blob": blob, "relative": str(tex.relative_filename or ""),
                "filename": str(tex.filename or ""), "name": str(tex.name or ""),
                "uv": [float(m.c0.x), float(m.c1.y), float(m.c3.x), float(m.c3.y)]}
        factor = getattr(pbr, "base_factor")
        keep.append(factor)
        rec["base_factor"] = float(tuple(factor.value_vec4)[0]) if factor.has_value else 1.0
        out.append(rec)
    return out


def _image(spec: dict, blobs: list, path: Path, what: str, files: list):
    from .textures import image_from_bytes, load_image, resolve

    label = os.path.basename(spec["relative"] or spec["filename"]) or spec["name"] or "texture"
    if spec["blob"] >= 0:
        img, problem = image_from_bytes(blobs[spec["blob"]], label)
        return img, (f"{what} {label} (embedded): {problem}" if problem else None)
    name = (spec["relative"] or spec["filename"]).replace("\\", "/")
    target = resolve(name, base=path.parent, root=path.parent, referrer=path, what=what) \
        if name else None
    if target is None:
        return None, f"{what}: the texture names no local file and embeds none"
    files.append(str(target))
    return load_image(target, what=what)


def build(records: list, blobs: list, path) -> dict:
    """``{name: Material}`` from :func:`collect`'s records (``source="fbx"``)."""
    from .mtl import _transform

    path = Path(path)
    out = {}
    for rec in records:
        name = rec["name"]
        rgb = rec.get("base_color_value") or [1.0, 1.0, 1.0, 1.0]
        f = float(rec.get("base_factor", 1.0))
        colour = tuple(_srgb_to_linear(c * f) for c in rgb[:3])
        rough = rec.get("roughness_value")
        metal = rec.get("metallic_value")
        kw = {"name": name, "source": "fbx", "base_color_factor": (*colour, 1.0),
              "roughness_factor": 1.0 if "roughness" in rec["textures"] or rough is None
              else min(max(float(rough[0]), 0.0), 1.0),
              "metallic_factor": 0.0 if metal is None else min(max(float(metal[0]), 0.0), 1.0)}
        problems, files = [], []
        for slot, spec in rec["textures"].items():
            what = f"material {name!r} {slot}"
            img, problem = _image(spec, blobs, path, what, files)
            if problem:
                problems.append(problem)
                continue
            su, sv, ou, ov = spec["uv"]
            transform = _transform({"-s": [su, sv], "-o": [ou, ov]})
            kw[slot] = TextureRef(image=img, transform=transform)
            if slot == "opacity":
                kw["opacity_channel"] = "a" if img.mime == "image/png" else "r"
        if "roughness" in kw and kw["metallic_factor"] == 0.0 and "metallic" not in kw:
            kw["roughness_factor"] = 1.0
        out[name] = finish_pbr(Material(**kw, files=tuple(dict.fromkeys(files)),
                                        problems=tuple(problems)))
    return out
