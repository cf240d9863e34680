"""VSL: the one source of the wind and lighting maths, and its generator (docs/shaders.md).

``vegbake/shaders/source/NAME.vsl`` is written once; :func:`generate` turns it into WGSL,
GLSL 4.50 or HLSL text (the loader serves it as ``NAME.wgsl``, ``NAME.glsl``, ``NAME.hlsl``,
so ``#include "wind.wgsl"`` keeps working), and ``vegbake.shaders.export.to_webgl`` turns the
GLSL into GLSL ES 3.00, and ``emit_js`` writes the float64 JavaScript ``js/wind.mjs``.  The
committed generated files (``js/three/vegbake-wind.glsl.js``, ``js/wind.mjs``) are regenerated
and compared byte for byte by tests.
"""

from __future__ import annotations

import functools
from importlib import resources

from .emit import emit
from .emit_js import emit_js
from .parse import VslError, parse

__all__ = ["VslError", "SOURCES", "GENERATED", "generate", "source_text", "generated_name"]

#: The VSL sources (file stem) that the generator serves, and the languages of each.
SOURCES = {"wind": ("wgsl", "glsl", "hlsl"), "lighting": ("wgsl", "glsl", "hlsl"),
           "shading": ("wgsl", "glsl"), "frame": ("wgsl", "glsl"), "material": ("wgsl", "glsl"),
           "ids": ("wgsl", "glsl"), "animate": ("wgsl", "glsl"),
           "lod_fade": ("wgsl", "glsl", "hlsl")}
_EXT = {"wgsl": ".wgsl", "glsl": ".glsl", "hlsl": ".hlsl"}
#: language -> {served file name: source stem}
GENERATED = {lang: {f"{s}{ext}": s for s, langs in SOURCES.items() if lang in langs}
             for lang, ext in _EXT.items()}


def source_text(stem: str) -> str:
    """The VSL text of ``source/STEM.vsl``."""
    return resources.files("vegbake.shaders").joinpath("source", f"{stem}.vsl").read_text(
        encoding="utf-8")


def generated_name(name: str, language: str) -> str | None:
    """The VSL stem that ``name`` in ``language`` is generated from, or None."""
    return GENERATED.get(language, {}).get(name)


@functools.lru_cache(maxsize=None)
def _generate(stem: str, target: str, text: str) -> str:
    module = parse(text, f"source/{stem}.vsl")
    return emit_js(module) if target == "js" else emit(module, target)


def generate(stem: str, target: str) -> str:
    """``source/STEM.vsl`` in ``target`` ("wgsl", "glsl", "hlsl" or "js"), template variables
    left in."""
    return _generate(stem, target, source_text(stem))
