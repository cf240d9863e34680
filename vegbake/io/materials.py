"""glTF materials for bark and leaves: the input's own (kept) or vegbake's procedural ones.

Input materials (:class:`vegbake.materials.Material`, ``Tree.materials``) go out as they came:
every texture's image is written with its source bytes and MIME type (a JPEG stays the same
JPEG; WebP with ``EXT_texture_webp``; other formats losslessly as PNG), with its ``texCoord``,
``KHR_texture_transform`` and sampler; factors as given.

Leaves: baseColorTexture (alpha MASK), normalTexture, roughness from the leaf parameters,
doubleSided, ``KHR_materials_diffuse_transmission`` (the translucency colour in RGB of one
texture, the transmission factor in its alpha, so engines without vegbake's shaders still
show translucency) and ``VEGBAKE_leaf`` with the HL2 map, back-side textures and optical
parameters.  A kept leaf material keeps its own colour texture as the base colour of both
sides; its HL2 set (baked from that texture, :mod:`vegbake.bake.leafestimate`) carries the
same ``texCoord`` and transform, so an atlas's sub-rectangles line up.
"""

from __future__ import annotations

import math

import numpy as np

from .export_memo import memoized, png
from .images import encode_png

__all__ = ["bark_material", "leaf_material", "input_material", "texture_info"]

LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987
REPEAT = 10497
CLAMP = 33071
#: MIME types glTF 2.0 core allows in images.
CORE_MIME = ("image/jpeg", "image/png")


def _image_bytes(img):
    """``(bytes, mime, extension or None)`` to write for an :class:`ImageSource`."""
    if img.mime in CORE_MIME:
        return img.data, img.mime, None
    if img.mime == "image/webp":
        return img.data, img.mime, "EXT_texture_webp"
    from .textures import decode

    return encode_png(decode(img)), "image/png", None  # TGA, BMP, TIFF...: lossless PNG


def texture_info(b, ref, used: list, *, slot: str, extra=None) -> dict:
    """The textureInfo dict of a :class:`TextureRef` (image written once per content)."""
    data, mime, ext = _image_bytes(ref.image)
    s = ref.sampler or {"magFilter": LINEAR, "minFilter": LINEAR_MIPMAP_LINEAR,
                        "wrapS": REPEAT, "wrapT": REPEAT}
    sampler = b.sampler(s.get("magFilter", LINEAR), s.get("minFilter", LINEAR_MIPMAP_LINEAR),
                        s.get("wrapS", REPEAT), s.get("wrapT", s.get("wrapS", REPEAT)))
    name = ref.image.name or slot
    index = b.image_texture(data, mime, name, sampler, webp=ext is not None)
    if ext is not None and ext not in used:
        used.append(ext)
    info = {"index": index}
    if ref.tex_coord:
        info["texCoord"] = int(ref.tex_coord)
    if extra:
        info.update(extra)
    if ref.transform:
        t = {k: v for k, v in ref.transform.items() if k in ("offset", "scale", "rotation")}
        info["extensions"] = {"KHR_texture_transform": t}
        if "KHR_texture_transform" not in used:
            used.append("KHR_texture_transform")
    return info


def input_material(m, b) -> tuple[dict, list]:
    """A kept input material (bark, or the colour part of a leaf) as a glTF material."""
    used: list = []
    pbr = {"baseColorFactor": [round(float(x), 7) for x in m.base_color_factor],
           "metallicFactor": float(m.metallic_factor), "roughnessFactor": float(m.roughness_factor)}
    mat = {"name": m.name, "pbrMetallicRoughness": pbr}
    if m.base_color is not None:
        pbr["baseColorTexture"] = texture_info(b, m.base_color, used, slot="base_color")
    if m.metallic_roughness is not None:
        pbr["metallicRoughnessTexture"] = texture_info(b, m.metallic_roughness, used,
                                                       slot="metallic_roughness")
    if m.normal is not None:
        extra = {"scale": float(m.normal_scale)} if m.normal_scale != 1.0 else None
        mat["normalTexture"] = texture_info(b, m.normal, used, slot="normal", extra=extra)
    if m.occlusion is not None:
        extra = {"strength": float(m.occlusion_strength)} if m.occlusion_strength != 1.0 else None
        mat["occlusionTexture"] = texture_info(b, m.occlusion, used, slot="occlusion", extra=extra)
    if m.alpha_mode != "OPAQUE":
        mat["alphaMode"] = m.alpha_mode
        if m.alpha_mode == "MASK":
            mat["alphaCutoff"] = float(m.alpha_cutoff)
    if m.double_sided:
        mat["doubleSided"] = True
    if m.specular_factor is not None or m.specular_color_factor is not None:
        spec = {}
        if m.specular_factor is not None:
            spec["specularFactor"] = float(m.specular_factor)
        if m.specular_color_factor is not None:
            spec["specularColorFactor"] = [float(x) for x in m.specular_color_factor]
        mat["extensions"] = {"KHR_materials_specular": spec}
        used.append("KHR_materials_specular")
    mat["extras"] = {"vegbake_textures": _provenance(m)}
    return mat, used


def _provenance(m) -> dict:
    """``{slot: {"provenance", "image"[, "note"]}}`` of a kept material (what ``vegbake
    inspect`` reports)."""
    out = {}
    for slot, ref in m.textures().items():
        if slot in ("roughness", "metallic", "opacity"):
            continue  # packed into metallic_roughness / not written
        out[slot] = {"provenance": ref.provenance, "image": ref.image.name,
                     **({"note": ref.note} if ref.note else {})}
    return out


def bark_material(tree, b, material=None):
    """The bark material dict and the extensions it uses (``material``: a kept input one)."""
    if material is not None:
        return input_material(material, b)
    mat = {"name": "bark", "pbrMetallicRoughness": {
        "baseColorFactor": [0.36, 0.27, 0.2, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}}
    bark = tree.meta.get("bark_textures")
    if bark is not None:
        s = b.sampler(LINEAR, LINEAR_MIPMAP_LINEAR, REPEAT)
        mat["pbrMetallicRoughness"]["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
        mat["pbrMetallicRoughness"]["baseColorTexture"] = {
            "index": b.texture(png(bark["albedo"]), "bark_albedo", s)}
        mat["normalTexture"] = {"index": b.texture(png(bark["normal"]), "bark_normal", s)}
    return mat, []


def leaf_material(tree, b, material=None, leaf=None):
    """The leaf material dict and the extensions it uses.

    Parameters
    ----------
    material : Material, optional
        A kept input leaf material (its colour texture is the base colour of both sides).
    leaf : LeafBake, optional
        The HL2 set; default ``tree.leaf``.
    """
    leaf = tree.leaf if leaf is None and material is None else leaf
    used: list = []
    if material is not None:
        mat, used = input_material(material, b)
        mat["alphaMode"] = "MASK"
        mat["alphaCutoff"] = float(material.alpha_cutoff)
        mat["doubleSided"] = True
        base_ref = material.base_color
    else:
        mat = {"name": "leaves", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": True,
               "pbrMetallicRoughness": {"baseColorFactor": [0.25, 0.45, 0.12, 1.0],
                                        "metallicFactor": 0.0, "roughnessFactor": 0.6}}
        base_ref = None
    if leaf is None:
        return mat, used
    img = leaf.images
    p = leaf.params
    # the HL2 set lies in the colour texture's UV space: same texCoord and transform
    place = {}
    if base_ref is not None:
        if base_ref.tex_coord:
            place["texCoord"] = int(base_ref.tex_coord)
        if base_ref.transform:
            place["extensions"] = {"KHR_texture_transform": dict(base_ref.transform)}
        s = b.textures[mat["pbrMetallicRoughness"]["baseColorTexture"]["index"]]["sampler"]
    else:
        s = b.sampler(LINEAR, LINEAR_MIPMAP_LINEAR, CLAMP)
    prefix = f"{material.name}_" if material is not None else "leaf_"

    def info(index):
        return {"index": index, **{k: (dict(v) if isinstance(v, dict) else v)
                                   for k, v in place.items()}}

    def tex(key, bits=8):
        return info(b.texture(png(img[key], bits), f"{prefix}{key}", s))

    def hl2_tex(key):
        return info(b.texture(memoized(_hl2_png, img[key], leaf.hl2_scale, leaf.hl2_bias),
                              f"{prefix}{key}", s))

    m = float(p.get("roughness", 0.35))
    pbr = mat["pbrMetallicRoughness"]
    if base_ref is None:
        pbr["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
        pbr["baseColorTexture"] = tex("front_albedo")

        def back_color():
            return tex("back_albedo")
    else:
        def back_color():
            return dict(pbr["baseColorTexture"])
    if material is None or material.metallic_roughness is None:
        # glTF roughness r has GGX alpha = r^2; Beckmann m ~ alpha, so r = sqrt(m)
        pbr["roughnessFactor"] = round(math.sqrt(max(m, 0.0)), 6)
    if "normalTexture" not in mat:
        mat["normalTexture"] = tex("front_normal")
    # translucency colour (RGB) + transmission factor (A) in one texture
    trans = info(b.texture(memoized(_transmission_png, img["front_hl2"], img.get("front_albedo"),
                                    img["front_translucency"]), f"{prefix}front_transmission", s))
    t_tot = float(p.get("T_tot", 0.3))
    r_tot = float(p.get("R_tot", 0.1))
    factor = t_tot / max(t_tot + r_tot, 1e-6)
    mat.setdefault("extensions", {})
    mat["extensions"].update({
        "KHR_materials_diffuse_transmission": {
            "diffuseTransmissionFactor": round(factor, 6),
            "diffuseTransmissionTexture": dict(trans),
            "diffuseTransmissionColorFactor": [1.0, 1.0, 1.0],
            "diffuseTransmissionColorTexture": dict(trans),
        },
        "VEGBAKE_leaf": {
            "version": 1,
            "hl2Texture": hl2_tex("front_hl2"),
            "hl2Scale": [float(x) for x in np.broadcast_to(leaf.hl2_scale, 3)],
            "hl2Bias": [float(x) for x in np.broadcast_to(leaf.hl2_bias, 3)],
            "hl2Decode": "coefficient = (code - bias) / scale",
            "hl2Basis": "Half-Life 2 basis mirrored to the back hemisphere (z -> -z) in tangent space",
            "translucencyTexture": dict(trans),
            "back": {
                "baseColorTexture": back_color(),
                "normalTexture": tex("back_normal"),
                "translucencyTexture": tex("back_translucency"),
                "hl2Texture": hl2_tex("back_hl2"),
            },
            "optics": {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                       for k, v in p.items() if _jsonable(v)},
        },
    })
    if "front_hl2_r" in img:  # RGB mode: one HL2 map per colour channel, each side
        ext = mat["extensions"]["VEGBAKE_leaf"]
        ext["hl2TexturesRGB"] = [hl2_tex(f"front_hl2_{c}") for c in "rgb"]
        ext["back"]["hl2TexturesRGB"] = [hl2_tex(f"back_hl2_{c}") for c in "rgb"]
    if material is not None:
        src = (material.base_color or material.opacity)
        note = f"estimated from {src.image.name}" if src is not None else "procedural"
        prov = mat["extras"]["vegbake_textures"]
        for slot in ("normal", "thickness", "translucency", "hl2"):
            prov.setdefault(slot, {"provenance": "generated", "note": note})
    for u in ("KHR_materials_diffuse_transmission", "VEGBAKE_leaf"):
        if u not in used:
            used.append(u)
    if place.get("extensions") and "KHR_texture_transform" not in used:
        used.append("KHR_texture_transform")
    return mat, used


def _hl2_png(image, scale, bias) -> bytes:
    """The 16-bit PNG of an HL2 map's codes ``image * scale + bias``."""
    return encode_png(np.asarray(image, np.float64) * np.asarray(scale) + np.asarray(bias), 16)


def _transmission_png(hl2, albedo, translucency) -> bytes:
    """The front transmission PNG: translucency colour (RGB) and the transmission factor (A),
    the HL2 response to light straight from behind (normalised), cut by the albedo's alpha."""
    hl2 = np.asarray(hl2, np.float64)
    behind = hl2.sum(axis=-1) / math.sqrt(3.0)  # light straight from behind
    peak = float(behind.max()) if behind.size and behind.max() > 0 else 1.0
    alpha = np.clip(behind / peak, 0, 1)
    if albedo is not None:
        alpha = alpha * (np.asarray(albedo)[..., 3] > 0.5)
    return encode_png(np.concatenate([np.asarray(translucency, np.float64), alpha[..., None]], axis=-1))


def _jsonable(v):
    if isinstance(v, (int, float, str, bool, np.floating, np.integer)):
        return True
    if isinstance(v, (list, tuple)):
        return all(isinstance(x, (int, float, str, bool, np.floating, np.integer)) for x in v)
    return False
