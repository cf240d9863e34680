"""glTF PBR materials into :class:`vegbake.materials.Material` (the output keeps them).

Read: ``pbrMetallicRoughness`` (baseColorFactor/Texture, metallicFactor, roughnessFactor,
metallicRoughnessTexture), normalTexture (``scale``), occlusionTexture (``strength``),
alphaMode, alphaCutoff, doubleSided; per texture its ``texCoord``, ``KHR_texture_transform``
(its own ``texCoord`` wins) and sampler.  Images come from a bufferView (GLB), a ``data:`` URI
or an external file (confined to the model's folder, :func:`vegbake.io.textures.resolve`),
``EXT_texture_webp`` sources included; their bytes are kept as they are.  A texture that
cannot be used (missing, truncated, not an image, too large, or on a texture coordinate set
other than TEXCOORD_0, which is all vegbake keeps) becomes one line in ``Material.problems``.
"""

from __future__ import annotations

import base64
from pathlib import Path

from ..materials import Material, TextureRef
from .textures import image_from_bytes, load_image, resolve

__all__ = ["read_gltf_materials"]

_SLOTS = (("base_color", ("pbrMetallicRoughness", "baseColorTexture")),
          ("metallic_roughness", ("pbrMetallicRoughness", "metallicRoughnessTexture")),
          ("normal", ("normalTexture",)), ("occlusion", ("occlusionTexture",)))


def _num(value, default):
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else default


def _image(doc, index, path: Path, what: str, files: list):
    """``(ImageSource, None)`` or ``(None, problem line)`` of glTF image ``index``."""
    images = doc.json.get("images") or []
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(images) \
            or not isinstance(images[index], dict):
        return None, f"{what}: image {index!r} does not exist"
    img = images[index]
    label = img.get("name") or f"image {index}"
    uri = img.get("uri")
    if isinstance(uri, str) and uri.startswith("data:"):
        try:
            data = base64.b64decode(uri.split(",", 1)[1], validate=False)
        except (ValueError, IndexError):
            return None, f"{what} {label}: its data URI is not base64"
        src, problem = image_from_bytes(data, label)
        return src, (f"{what} {label}: {problem}" if problem else None)
    if isinstance(uri, str):
        target = resolve(uri, base=path.parent, root=path.parent, referrer=path, what=what,
                         percent=True)
        if target is None:
            return None, f"{what} {uri}: not a local file"
        files.append(str(target))
        return load_image(target, what=what)
    bv = img.get("bufferView")
    if isinstance(bv, int) and not isinstance(bv, bool):
        try:
            data = doc.view(bv)
        except (OSError, ValueError) as exc:
            return None, f"{what} {label}: {' '.join(str(exc).split())[:100]}"
        src, problem = image_from_bytes(bytes(data), label)
        return src, (f"{what} {label}: {problem}" if problem else None)
    return None, f"{what} {label}: the image has no uri or bufferView"


def _texture(doc, info, path: Path, what: str, files: list):
    """``(TextureRef, None)`` or ``(None, problem)`` of a textureInfo dict."""
    textures = doc.json.get("textures") or []
    index = info.get("index")
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(textures) \
            or not isinstance(textures[index], dict):
        return None, f"{what}: texture {index!r} does not exist"
    tex = textures[index]
    ext = tex.get("extensions") or {}
    source = tex.get("source")
    for key in ("EXT_texture_webp", "EXT_texture_avif", "KHR_texture_basisu"):
        if source is None and isinstance(ext.get(key), dict):
            source = ext[key].get("source")
    tt = (info.get("extensions") or {}).get("KHR_texture_transform")
    transform = None
    tex_coord = int(_num(info.get("texCoord"), 0))
    if isinstance(tt, dict):
        transform = {"offset": list(tt.get("offset", [0.0, 0.0])),
                     "scale": list(tt.get("scale", [1.0, 1.0])),
                     "rotation": _num(tt.get("rotation"), 0.0)}
        if transform["rotation"] == 0.0:
            del transform["rotation"]
        if "texCoord" in tt:
            tex_coord = int(_num(tt.get("texCoord"), tex_coord))
    if tex_coord != 0:
        return None, (f"{what}: uses TEXCOORD_{tex_coord}; vegbake keeps only TEXCOORD_0 (re-export "
                      "the model with one UV set)")
    img, problem = _image(doc, source, path, what, files)
    if problem:
        return None, problem
    sampler = None
    samplers = doc.json.get("samplers") or []
    si = tex.get("sampler")
    if isinstance(si, int) and not isinstance(si, bool) and 0 <= si < len(samplers) \
            and isinstance(samplers[si], dict):
        sampler = {k: samplers[si][k] for k in ("magFilter", "minFilter", "wrapS", "wrapT")
                   if isinstance(samplers[si].get(k), int)}
        sampler.setdefault("wrapS", 10497)
        sampler.setdefault("wrapT", 10497)
    return TextureRef(image=img, tex_coord=0, transform=transform, sampler=sampler), None


def read_gltf_materials(doc, path) -> dict:
    """``{name: Material}`` of a parsed glTF (:class:`vegbake.io.gltf_data.GltfData`); an
    unnamed material is keyed ``""`` as the reader names its parts (the first one wins)."""
    path = Path(path)
    out: dict = {}
    mats = doc.json.get("materials") or []
    if not isinstance(mats, list):
        return out
    for i, m in enumerate(mats):
        if not isinstance(m, dict):
            continue
        name = str(m.get("name") or "")
        if name in out:
            continue
        pbr = m.get("pbrMetallicRoughness") if isinstance(m.get("pbrMetallicRoughness"), dict) else {}
        bcf = pbr.get("baseColorFactor")
        bcf = tuple(float(x) for x in bcf) if isinstance(bcf, list) and len(bcf) == 4 \
            and all(isinstance(x, (int, float)) for x in bcf) else (1.0, 1.0, 1.0, 1.0)
        kw = {"name": name or f"material {i}", "source": "gltf", "base_color_factor": bcf,
              "metallic_factor": _num(pbr.get("metallicFactor"), 1.0),
              "roughness_factor": _num(pbr.get("roughnessFactor"), 1.0),
              "alpha_mode": m.get("alphaMode") if m.get("alphaMode") in ("OPAQUE", "MASK", "BLEND")
              else "OPAQUE",
              "alpha_cutoff": _num(m.get("alphaCutoff"), 0.5),
              "double_sided": bool(m.get("doubleSided", False))}
        sp = (m.get("extensions") or {}).get("KHR_materials_specular")
        if isinstance(sp, dict):
            kw["specular_factor"] = _num(sp.get("specularFactor"), 1.0)
            scf = sp.get("specularColorFactor")
            if isinstance(scf, list) and len(scf) == 3 and all(isinstance(x, (int, float))
                                                                for x in scf):
                kw["specular_color_factor"] = tuple(float(x) for x in scf)
        problems, files = [], []
        for slot, keys in _SLOTS:
            info = m
            for k in keys:
                info = info.get(k) if isinstance(info, dict) else None
            if not isinstance(info, dict):
                continue
            what = f"material {kw['name']!r} {keys[-1]}"
            ref, problem = _texture(doc, info, path, what, files)
            if problem:
                problems.append(problem)
                continue
            kw[slot] = ref
            if slot == "normal":
                kw["normal_scale"] = _num(info.get("scale"), 1.0)
            if slot == "occlusion":
                kw["occlusion_strength"] = _num(info.get("strength"), 1.0)
        out[name] = Material(**kw, files=tuple(dict.fromkeys(files)), problems=tuple(problems))
    return out
