"""Reference shaders (WGSL, GLSL 4.50, HLSL) and a small loader with ``#include`` templating.

The stage files are real files in ``wgsl/`` and ``glsl/``, loaded with
:mod:`importlib.resources`; the wind and lighting includes are generated from their one
source in ``source/*.vsl`` (:mod:`vegbake.shaders.vsl`).  Two template features, both of which fail loudly:

* ``#include "name"`` on a line of its own is replaced by the file ``name`` from the same
  language folder (recursively, each file at most once; a cycle or a missing file raises);
* ``{{ NAME }}`` is replaced by ``str(variables["NAME"])``; a name that is not given raises.

The wind function (``wind.wgsl`` / ``wind.glsl`` / ``wind.hlsl``) follows ``docs/wind.md`` exactly and is
held to the numpy oracle ``vegbake.wind.animate`` by ``tests/test_shaders.py``.
"""

from __future__ import annotations

import re
from importlib import resources

from ..errors import VegbakeError

__all__ = ["ShaderError", "LANGUAGES", "list_shaders", "read_source", "load", "expand", "DEFAULTS",
           "BRANCH_FETCHES_PER_LEVEL", "branch_fetches_per_vertex"]

LANGUAGES = ("wgsl", "glsl", "hlsl")

#: Template variables every shader may use (callers may override or add).
DEFAULTS = {
    "MAX_LEVELS": 4,          # hierarchy levels with unique wind data (paper §5.1.2)
    "WORKGROUP_SIZE": 64,     # compute workgroup size of the animation pass
    "POISSON_TAPS": 6,        # shadow-map PCF taps (paper §3.3.1)
    "WIND_GROUP": 0,          # bind group of the wind data (compute pass: 0, vertex path: 2)
    "MOTION_VECTORS": 1,      # animation pass also writes the previous frame's position (0: copy)
    "SKY_GROUP": 1,           # bind group of the sky uniform (sky and ground passes)
    "LAYER_MIN_RANGE": 0.0625,  # leaf-layer slices per texel span at least 1/16 of the leaves'
                                # light depth (lighting.vsl layer_coordinate)
}

#: One RGBA32F texel per level (``docs/wind.md``: the packed quaternion texel).
BRANCH_FETCHES_PER_LEVEL = 1


def branch_fetches_per_vertex(levels: int = 4) -> int:
    """Branch-table fetches per vertex: one per level (the paper needs 3 per level, 12)."""
    return int(levels) * BRANCH_FETCHES_PER_LEVEL


class ShaderError(VegbakeError, ValueError):
    """A shader template could not be expanded (missing include, variable, or cycle)."""

    def __init__(self, message: str, *, fix: str = ""):
        super().__init__(message, stage="shaders", fix=fix)


_INCLUDE = re.compile(r'^[ \t]*#include[ \t]+"([^"]+)"[ \t]*$', re.M)
_VARIABLE = re.compile(r"\{\{\s*([A-Za-z_][A-Za-z0-9_]*)\s*\}\}")


def _folder(language: str):
    if language not in LANGUAGES:
        raise ShaderError(f"language {language!r} is invalid, it must be one of {LANGUAGES}")
    return resources.files(__name__).joinpath(language)


def list_shaders(language: str) -> list[str]:
    """The file names in one language folder and those generated from VSL, sorted."""
    from .vsl import GENERATED

    folder = _folder(language)
    files = [p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")] \
        if folder.is_dir() else []
    return sorted(set(files) | set(GENERATED.get(language, {})))


def read_source(name: str, language: str = "wgsl") -> str:
    """The raw text of one shader file (no templating); the wind and lighting includes are
    generated from their one VSL source (``vegbake.shaders.vsl``)."""
    from .vsl import generate, generated_name

    stem = generated_name(name, language)
    if stem is not None:
        return generate(stem, language)
    path = _folder(language).joinpath(name)
    if not path.is_file():
        raise ShaderError(f"no {language} shader named {name!r} "
                          f"(found: {', '.join(list_shaders(language))})",
                          fix="check the #include name or the file name")
    return path.read_text(encoding="utf-8")


def _expand(name: str, language: str, stack: list[str], done: set[str],
            text: str | None = None) -> str:
    if name in stack:
        raise ShaderError(f"include cycle: {' -> '.join(stack + [name])}")
    if text is None:
        text = read_source(name, language)

    def repl(match):
        inc = match.group(1)
        if inc in stack or inc == name:
            raise ShaderError(f"include cycle: {' -> '.join(stack + [name, inc])}")
        if inc in done:
            return f"// (already included: {inc})"
        done.add(inc)
        return _expand(inc, language, stack + [name], done)

    return _INCLUDE.sub(repl, text)


def load(name: str, language: str = "wgsl", **variables) -> str:
    """Expand ``name``'s includes and ``{{ VARIABLES }}``; raise :class:`ShaderError` on a miss.

    Parameters
    ----------
    name : str
        File name inside ``vegbake/shaders/<language>/``, e.g. ``"animate.comp.wgsl"``.
    language : {"wgsl", "glsl"}
    **variables
        Template values, merged over :data:`DEFAULTS`.
    """
    return _finish(name, language, _expand(name, language, [], {name}), variables)


def expand(source: str, language: str = "wgsl", **variables) -> str:
    """:func:`load` for shader text of your own: its ``#include`` lines name vegbake's files
    (e.g. a harness that calls ``cook_torrance`` from ``lighting.wgsl``)."""
    _folder(language)
    return _finish("<source>", language, _expand("<source>", language, [], set(), source),
                   variables)


def _finish(name: str, language: str, text: str, variables: dict) -> str:
    values = {**DEFAULTS, **variables}
    missing = sorted({m.group(1) for m in _VARIABLE.finditer(text)} - set(values))
    if missing:
        raise ShaderError(f"{name}: template variable(s) {', '.join(missing)} not given",
                          fix="pass them to vegbake.shaders.load(..., NAME=value)")
    text = _VARIABLE.sub(lambda m: str(values[m.group(1)]), text)
    if language == "glsl":
        # GLSL wants #version first and #extension before any declaration: hoist both above
        # whatever an include put before them.
        lines = text.splitlines()
        version = [ln for ln in lines if ln.strip().startswith("#version")]
        ext = [ln for ln in lines if ln.strip().startswith("#extension")]
        rest = [ln for ln in lines if not ln.strip().startswith(("#version", "#extension"))]
        head = version[:1] + list(dict.fromkeys(ln.strip() for ln in ext))
        text = "\n".join(head + rest) + "\n"
    return text
