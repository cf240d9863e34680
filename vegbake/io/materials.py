"""glTF materials for bark and leaves, with the baked textures when present.

Leaves: baseColorTexture (alpha MASK), normalTexture, roughness from the leaf
parameters, doubleSided, ``KHR_materials_diffuse_transmission`` (the translucency
colour in RGB of one texture, the transmission factor in its alpha, so engines
without vegbake's shaders still show translucency) and ``VEGBAKE_leaf`` with the
HL2 map, back-side textures and optical parameters.
"""

from __future__ import annotations

import math

import numpy as np

from .images import encode_png

__all__ = ["bark_material", "leaf_material"]

LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987
REPEAT = 10497
CLAMP = 33071


def bark_material(tree, b):
    """The bark material dict and the extensions it uses."""
    mat = {"name": "bark", "pbrMetallicRoughness": {
        "baseColorFactor": [0.36, 0.27, 0.2, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}}
    bark = tree.meta.get("bark_textures")
    if bark is not None:
        s = b.sampler(LINEAR, LINEAR_MIPMAP_LINEAR, REPEAT)
        mat["pbrMetallicRoughness"]["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
        mat["pbrMetallicRoughness"]["baseColorTexture"] = {
            "index": b.texture(encode_png(bark["albedo"]), "bark_albedo", s)}
        mat["normalTexture"] = {"index": b.texture(encode_png(bark["normal"]), "bark_normal", s)}
    return mat, []


def leaf_material(tree, b):
    """The leaf material dict and the extensions it uses."""
    leaf = tree.leaf
    mat = {"name": "leaves", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": True,
           "pbrMetallicRoughness": {"baseColorFactor": [0.25, 0.45, 0.12, 1.0],
                                    "metallicFactor": 0.0, "roughnessFactor": 0.6}}
    if leaf is None:
        return mat, []
    img = leaf.images
    p = leaf.params
    s = b.sampler(LINEAR, LINEAR_MIPMAP_LINEAR, CLAMP)

    def tex(key, bits=8):
        return b.texture(encode_png(img[key], bits), f"leaf_{key}", s)

    def hl2_tex(key):
        code = np.asarray(img[key], np.float64) * np.asarray(leaf.hl2_scale) + np.asarray(leaf.hl2_bias)
        return b.texture(encode_png(code, 16), f"leaf_{key}", s)

    m = float(p.get("roughness", 0.35))
    pbr = mat["pbrMetallicRoughness"]
    pbr["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
    pbr["baseColorTexture"] = {"index": tex("front_albedo")}
    # glTF roughness r has GGX alpha = r^2; Beckmann m ~ alpha, so r = sqrt(m)
    pbr["roughnessFactor"] = round(math.sqrt(max(m, 0.0)), 6)
    mat["normalTexture"] = {"index": tex("front_normal")}
    # translucency colour (RGB) + transmission factor (A) in one texture
    hl2 = np.asarray(img["front_hl2"], np.float64)
    behind = hl2.sum(axis=-1) / math.sqrt(3.0)  # light straight from behind
    peak = float(behind.max()) if behind.size and behind.max() > 0 else 1.0
    alpha = np.clip(behind / peak, 0, 1)
    if "front_albedo" in img:
        alpha = alpha * (np.asarray(img["front_albedo"])[..., 3] > 0.5)
    trans_rgba = np.concatenate([np.asarray(img["front_translucency"], np.float64),
                                 alpha[..., None]], axis=-1)
    trans_idx = b.texture(encode_png(trans_rgba), "leaf_front_transmission", s)
    t_tot = float(p.get("T_tot", 0.3))
    r_tot = float(p.get("R_tot", 0.1))
    factor = t_tot / max(t_tot + r_tot, 1e-6)
    mat["extensions"] = {
        "KHR_materials_diffuse_transmission": {
            "diffuseTransmissionFactor": round(factor, 6),
            "diffuseTransmissionTexture": {"index": trans_idx},
            "diffuseTransmissionColorFactor": [1.0, 1.0, 1.0],
            "diffuseTransmissionColorTexture": {"index": trans_idx},
        },
        "VEGBAKE_leaf": {
            "version": 1,
            "hl2Texture": {"index": hl2_tex("front_hl2")},
            "hl2Scale": [float(x) for x in np.broadcast_to(leaf.hl2_scale, 3)],
            "hl2Bias": [float(x) for x in np.broadcast_to(leaf.hl2_bias, 3)],
            "hl2Decode": "coefficient = (code - bias) / scale",
            "hl2Basis": "Half-Life 2 basis mirrored to the back hemisphere (z -> -z) in tangent space",
            "translucencyTexture": {"index": trans_idx},
            "back": {
                "baseColorTexture": {"index": tex("back_albedo")},
                "normalTexture": {"index": tex("back_normal")},
                "translucencyTexture": {"index": tex("back_translucency")},
                "hl2Texture": {"index": hl2_tex("back_hl2")},
            },
            "optics": {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                       for k, v in p.items() if _jsonable(v)},
        },
    }
    if "front_hl2_r" in img:  # RGB mode: one HL2 map per colour channel, each side
        ext = mat["extensions"]["VEGBAKE_leaf"]
        ext["hl2TexturesRGB"] = [{"index": hl2_tex(f"front_hl2_{c}")} for c in "rgb"]
        ext["back"]["hl2TexturesRGB"] = [{"index": hl2_tex(f"back_hl2_{c}")} for c in "rgb"]
    return mat, ["KHR_materials_diffuse_transmission", "VEGBAKE_leaf"]


def _jsonable(v):
    if isinstance(v, (int, float, str, bool, np.floating, np.integer)):
        return True
    if isinstance(v, (list, tuple)):
        return all(isinstance(x, (int, float, str, bool, np.floating, np.integer)) for x in v)
    return False
