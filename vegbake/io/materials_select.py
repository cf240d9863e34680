"""Which of the input's materials the output keeps, and what is said about bad textures.

A mesh (trunk or leaves) keeps the input's materials when at least one of its materials has
a usable texture; otherwise it gets vegbake's procedural bark or leaf, as for an input
without materials (the example presets' Kd-only .mtl files build byte-identical outputs).
Each texture that could not be used is one warning line naming the material, the statement,
the file, the problem and the fallback taken; with ``--strict-textures`` the first is an
error (exit 2, no output).
"""

from __future__ import annotations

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
    defined = src.materials or {}
    materials: list = []
    part_mats: dict = {}
    strict = bool(getattr(options, "strict_textures", False))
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
            index[n] = len(materials)
            materials.append(m.replace(kind=kind))
        part_mats[label] = [index[p.material] for p in parts]
    return tuple(materials), part_mats
