"""Which of the input's materials the output keeps, and what is said about bad textures.

A mesh (trunk or leaves) keeps the input's materials when at least one of its materials has
a usable texture; otherwise it gets vegbake's procedural bark or leaf, as for an input
without materials (the example presets' Kd-only .mtl files build byte-identical outputs).
Each texture that could not be used is one warning line naming the material, the statement,
the file, the problem and the fallback taken; with ``--strict-textures`` the first is an
error (exit 2, no output).
"""

from __future__ import annotations

from pathlib import Path

from ..materials import Material
from .source import STAGE
from .textures import TextureProblem

__all__ = ["select_materials"]

_FIX = ("fix the file or the material's path (textures are looked up relative to the .mtl or "
        ".gltf), or drop --strict-textures to build with the fallback")


def _fallback(kind: str, material: Material | None, kept: bool) -> str:
    if not kept:
        return "using vegbake's procedural " + ("leaf" if kind == "leaves" else "bark")
    if material is not None and material.base_color is None:
        return ("using its colour factor and an estimated leaf" if kind == "leaves"
                else "using its colour factor without a colour map")
    return "building the material without that map"


def select_materials(src, trunk_parts, leaf_parts, options, ctx, name):
    """``(materials, {"trunk": [index per part], "leaves": [...]})`` for the loaded meshes.

    Raises
    ------
    TextureProblem
        With ``options.strict_textures``, for the first texture that cannot be used.
    """
    defined = dict(src.materials or {})
    materials: list = []
    part_mats: dict = {}
    strict = bool(getattr(options, "strict_textures", False))
    from .obj import MISSING_MTL

    for line in defined.pop(MISSING_MTL, ()):
        if strict:
            raise TextureProblem(line, stage=STAGE, path=name, fix=_FIX)
        ctx.warn(STAGE, f"{line}; its materials are unknown, using vegbake's procedural bark "
                 "and leaf for them")
    for label, kind, parts in (("trunk", "bark", trunk_parts), ("leaves", "leaves", leaf_parts)):
        if not parts:
            continue
        names = list(dict.fromkeys(p.material for p in parts))
        used = [defined.get(n) for n in names]
        kept = any(m is not None and m.has_textures for m in used)
        for n, m in zip(names, used):
            for line in (m.problems if m is not None else ()):
                if strict:
                    raise TextureProblem(line, stage=STAGE, path=name, fix=_FIX)
                ctx.warn(STAGE, f"{line}; {_fallback(kind, m, kept)}")
        if not kept:
            continue
        index = {}
        for n, m in zip(names, used):
            if m is None:
                m = Material(name=n or kind, source="default")
            if kind == "leaves" and m.opacity is not None:
                m = _with_cutout(m)
            index[n] = len(materials)
            materials.append(m.replace(kind=kind))
        part_mats[label] = [index[p.material] for p in parts]
    return tuple(materials), part_mats


def _with_cutout(m: Material) -> Material:
    """A leaf material whose cutout is a separate opacity map (MTL ``map_d``): one RGBA base
    colour texture, the colour map's pixels with the opacity as alpha, lossless PNG (glTF's
    MASK reads the base colour's alpha).  Without a colour map the colour is the factor."""
    import numpy as np

    from ..materials import ImageSource, TextureRef
    from .images import encode_png
    from .textures import decode

    op = decode(m.opacity.image)
    alpha = op[..., 3] if (m.opacity_channel == "a" and op.shape[-1] in (2, 4)) else op[..., 0]
    if m.base_color is not None:
        rgb = decode(m.base_color.image)
        rgb = np.repeat(rgb[..., :1], 3, -1) if rgb.shape[-1] < 3 else rgb[..., :3]
        if alpha.shape != rgb.shape[:2]:
            from ..bake.leafestimate import _resize

            alpha = _resize(alpha, rgb.shape[:2])
        ref = m.base_color
        names = f"{ref.image.name} + {m.opacity.image.name}"
    else:
        rgb = np.ones(alpha.shape + (3,), np.float32)
        ref = m.opacity
        names = m.opacity.image.name
    rgba = np.concatenate([rgb, np.clip(alpha, 0, 1)[..., None]], -1)
    h, w = rgba.shape[:2]
    img = ImageSource(data=encode_png(rgba), mime="image/png",
                      name=f"{Path(ref.image.name).stem}_cutout.png", width=w, height=h)
    new = TextureRef(image=img, tex_coord=ref.tex_coord, transform=ref.transform,
                     sampler=ref.sampler, provenance="converted",
                     note=f"colour and cutout of {names} in one RGBA PNG (lossless)")
    return m.replace(base_color=new, opacity=None)
