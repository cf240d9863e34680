"""The viewer's materials from a glTF: the glTF PBR inputs, ``KHR_texture_transform``, and
``VEGBAKE_leaf``'s translucency and HL2 maps."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .gltf_reader import _Reader
from .scene import Material

__all__ = ["read_material"]


def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _tex_index(info):
    if info is None:
        return None
    if isinstance(info, dict):
        return info.get("index")
    return getattr(info, "index", None)


def _vec(value, n, default):
    if value is None:
        return tuple(default)
    if isinstance(value, (int, float)):
        return tuple([float(value)] * n)
    v = [float(x) for x in value]
    return tuple((v + list(default))[:n])


def _uv_transform(info):
    """The 3 x 3 matrix of a textureInfo's KHR_texture_transform (T R S, as the extension
    defines it), or None."""
    ext = info.get("extensions") if isinstance(info, dict) else getattr(info, "extensions", None)
    t = (ext or {}).get("KHR_texture_transform") if isinstance(ext, dict) else None
    if not isinstance(t, dict):
        return None
    ox, oy = _vec(t.get("offset"), 2, (0.0, 0.0))
    sx, sy = _vec(t.get("scale"), 2, (1.0, 1.0))
    a = float(t.get("rotation", 0.0) or 0.0)
    c, s_ = np.cos(a), np.sin(a)
    tr = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], np.float64)
    rot = np.array([[c, s_, 0], [-s_, c, 0], [0, 0, 1]], np.float64)
    sc = np.diag([sx, sy, 1.0])
    return tr @ rot @ sc


def read_material(r: _Reader, index) -> Material:
    if index is None:
        return Material()
    count = len(r.g.materials or [])
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
        raise InputError(f"a primitive's material index {index!r} is out of range (the file has "
                         f"{count} material{'s' * (count != 1)})", stage="viewer",
                         path=str(r.path), fix="re-export the file, or check it with the "
                                               "Khronos glTF validator")
    m = r.g.materials[index]
    out = Material(name=m.name or "")
    pbr = m.pbrMetallicRoughness
    if pbr is not None:
        out.base_color = tuple(pbr.baseColorFactor or (1, 1, 1, 1))
        img = r.image(_tex_index(pbr.baseColorTexture))
        if pbr.baseColorTexture is not None:
            out.uv_transform = _uv_transform(pbr.baseColorTexture)
        if img is not None:
            rgba = np.ones(img.shape[:2] + (4,), np.float32)
            rgba[..., :3] = _srgb_to_linear(img[..., :3]) if img.shape[2] >= 3 else img[..., :1]
            if img.shape[2] in (2, 4):
                rgba[..., 3] = img[..., -1]
            out.albedo = rgba
    if m.normalTexture is not None:
        img = r.image(_tex_index(m.normalTexture))
        if img is not None:
            out.normal = img[..., :3]
        out.normal_scale = float(getattr(m.normalTexture, "scale", 1.0) or 1.0)
    out.alpha_mode = m.alphaMode or "OPAQUE"
    out.alpha_cutoff = float(m.alphaCutoff if m.alphaCutoff is not None else 0.5)
    out.double_sided = bool(m.doubleSided)
    ext = m.extensions or {}
    dt = ext.get("KHR_materials_diffuse_transmission") or {}
    out.leaf = bool(dt) or bool(ext.get("VEGBAKE_leaf"))
    if dt:
        out.translucency_color = _vec(dt.get("diffuseTransmissionColorFactor"), 3, (1, 1, 1))
        if not ext.get("VEGBAKE_leaf"):
            # without the HL2 map the factor is all we know of the intensity
            factor = float(dt.get("diffuseTransmissionFactor", 1.0))
            out.translucency_color = tuple(c * factor for c in out.translucency_color)
        img = r.image(_tex_index(dt.get("diffuseTransmissionColorTexture")))
        if img is not None:
            out.translucency = _srgb_to_linear(img[..., :3])
    leaf = ext.get("VEGBAKE_leaf") or {}
    if leaf:
        _leaf_extension(r, leaf, out)
    return out


def _hl2(r, info):
    img = r.image(_tex_index(info))
    if img is None:
        return None
    return img[..., :3] if img.shape[2] >= 3 else np.repeat(img[..., :1], 3, axis=2)


def _leaf_extension(r: _Reader, leaf: dict, out: Material):
    """``VEGBAKE_leaf``: HL2 maps (front, back), back-side textures, optical parameters."""
    out.hl2 = _hl2(r, leaf.get("hl2Texture"))
    scale = np.asarray(_vec(leaf.get("hl2Scale"), 3, (1, 1, 1)), np.float64)
    bias = np.asarray(_vec(leaf.get("hl2Bias"), 3, (0, 0, 0)), np.float64)
    decode = str(leaf.get("hl2Decode", "coefficient = (code - bias) / scale")).replace(" ", "")
    if "(code-bias)/scale" in decode:
        # the shader computes c = texel * s + b: s = 1 / scale, b = -bias / scale
        safe = np.where(scale == 0, 1.0, scale)
        out.hl2_scale = tuple(float(x) for x in 1.0 / safe)
        out.hl2_bias = tuple(float(x) for x in -bias / safe)
    else:
        out.hl2_scale = tuple(float(x) for x in scale)
        out.hl2_bias = tuple(float(x) for x in bias)
    img = r.image(_tex_index(leaf.get("translucencyTexture")))
    if img is not None:
        out.translucency = _srgb_to_linear(img[..., :3])
    back = leaf.get("back") or {}
    img = r.image(_tex_index(back.get("baseColorTexture")))
    if img is not None:
        out.back_albedo = _srgb_to_linear(img[..., :3])
    img = r.image(_tex_index(back.get("normalTexture")))
    if img is not None:
        out.back_normal = img[..., :3]
    out.back_hl2 = _hl2(r, back.get("hl2Texture"))
    img = r.image(_tex_index(back.get("translucencyTexture")))
    if img is not None:
        out.back_translucency = _srgb_to_linear(img[..., :3])
    if "translucencyColor" in leaf:
        out.translucency_color = _vec(leaf["translucencyColor"], 3, (1, 1, 1))
    optics = leaf.get("optics") or {}
    # shaded translucency (linear) = t(l) * srgb_to_linear(translucency) * translucency_gain
    gain = optics.get("translucency_gain", optics.get("translucencyGain"))
    if gain is not None:
        g = _vec(gain, 3, (1, 1, 1)) if not isinstance(gain, (list, tuple)) or len(gain) != 1 \
            else _vec(gain[0], 3, (1, 1, 1))
        out.translucency_color = tuple(a * b for a, b in zip(out.translucency_color, g))
    mean = optics.get("translucency_color_mean")
    if isinstance(mean, (list, tuple)) and len(mean) == 3:
        out.layer_transmittance = tuple(float(np.clip(v, 0.0, 1.0)) for v in mean)
    for key in ("roughness", "m", "beckmann_m"):
        if isinstance(optics.get(key), (int, float)):
            out.roughness = float(optics[key])
            break
    for key in ("specular_ior", "eta", "ior", "refractive_index"):
        if isinstance(optics.get(key), (int, float)):
            out.eta = float(optics[key])
            break
