"""Standalone shaders for other engines: every stage with its includes and variables expanded.

``vegbake shaders OUT/`` writes one self-contained file per stage and variant (no
``#include``, no ``{{ }}``) plus ``shaders.json``, a manifest of what each file is.  GLSL comes
in two targets:

* ``vulkan``: the reference GLSL 4.50 as the viewer compiles it (separate ``texture2D`` /
  ``sampler`` objects, ``layout(set = s, binding = b)``);
* ``opengl``: GLSL 4.50 core for OpenGL: combined samplers (``sampler2D``,
  ``sampler2DShadow``), no ``set =``, bindings renumbered per OpenGL binding space (uniform
  blocks, storage blocks, texture units), the Vulkan-only ``GL_EXT_samplerless_texture_functions``
  dropped (``texelFetch`` on a ``sampler2D`` is core GLSL).  The header of each file lists the
  bindings.

* ``webgl``: the wind function alone (``wind.glsl``) as a GLSL ES 3.00 chunk for WebGL2
  vertex shaders (``wind.webgl.glsl`` and the same text as an ES module,
  ``vegbake-wind.glsl.js``): the uniform block becomes ``vb_*`` uniforms, the branch-table
  storage buffer a ``sampler2D`` of the RGBA32F 2D layout read with ``texelFetch``.
  ``js/three/vegbake-wind.glsl.js`` is this output, the repository's one copy of the chunk
  (tests check it is current; the plain ``.glsl`` the same command writes beside it is
  git-ignored there).

WGSL is WebGPU's only target.  HLSL (``--lang hlsl``) is the wind and leaf translucency as
includes for Unreal custom nodes and Unity Shader Graph (:func:`hlsl_files`).  docs/shaders.md
and docs/engines.md say how to drop the files into an engine.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from itertools import product

from . import DEFAULTS, ShaderError, list_shaders, load, read_source

__all__ = ["TARGETS", "HLSL_FILES", "ShaderFile", "stage_files", "to_opengl", "export_shaders",
           "hlsl_files", "js_files"]

TARGETS = ("vulkan", "opengl", "webgl")

#: Variables that select a variant (each written as 0 and 1) rather than a tunable constant.
SWITCHES = ("LEAVES", "WIND_IN_VERTEX")

#: Per-file template values: the wind data's bind group next to the frame (0) and material (1)
#: groups in the vertex path, group 0 in the stand-alone animation pass (as the viewer does).
FILE_VARIABLES = {"tree.vert": {"WIND_GROUP": 2}, "tree.vert.wgsl": {"WIND_GROUP": 2},
                  "animate.comp": {"WIND_GROUP": 0}, "animate.comp.wgsl": {"WIND_GROUP": 0}}

_GLSL_STAGE = {".vert": "vert", ".frag": "frag", ".comp": "comp"}
_WGSL_ENTRY = re.compile(r"@(vertex|fragment|compute)\b[^f]*fn\s+(\w+)", re.S)
_VARIABLE = re.compile(r"\{\{\s*([A-Za-z_][A-Za-z0-9_]*)\s*\}\}")


@dataclass
class ShaderFile:
    """One written shader: its file name, source file, stage(s) and template values."""

    name: str
    source: str
    language: str
    target: str
    stages: list
    variables: dict
    text: str
    bindings: list | None = None


def _raw_variables(name: str, language: str, seen=None) -> set[str]:
    """Template variables used by ``name`` and everything it includes."""
    seen = set() if seen is None else seen
    if name in seen:
        return set()
    seen.add(name)
    text = read_source(name, language)
    found = {m.group(1) for m in _VARIABLE.finditer(text)}
    for inc in re.findall(r'^[ \t]*#include[ \t]+"([^"]+)"', text, re.M):
        found |= _raw_variables(inc, language, seen)
    return found


def stage_files(language: str) -> list[str]:
    """Files of ``language`` that are whole stages (GLSL: ``#version``; WGSL: an entry point)."""
    out = []
    for name in list_shaders(language):
        text = read_source(name, language)
        if language == "glsl" and re.search(r"^\s*#version", text, re.M):
            out.append(name)
        elif language == "wgsl" and re.search(r"@(vertex|fragment|compute)\b", text):
            out.append(name)
    return out


def _variant_name(name: str, switches: dict) -> str:
    if not switches:
        return name
    tag = ".".join(f"{k.lower()}{v}" for k, v in sorted(switches.items()))
    head, dot, ext = name.partition(".")
    return f"{head}.{tag}.{ext}" if dot else f"{name}.{tag}"


# ------------------------------------------------------------------ Vulkan GLSL -> OpenGL GLSL
_LAYOUT = re.compile(r"layout\s*\(([^)]*)\)\s*(uniform|readonly\s+buffer|writeonly\s+buffer|"
                     r"buffer)\s+(\w+)\s+(\w+)?")
_COMBINE = re.compile(r"\b(sampler2D|sampler2DShadow|sampler2DArray|samplerCube)\s*\(\s*(\w+)\s*,\s*\w+\s*\)")


def to_opengl(text: str) -> tuple[str, list[dict]]:
    """Rewrite expanded Vulkan-flavoured GLSL 4.50 as OpenGL GLSL 4.50 core.

    Parameters
    ----------
    text : str
        A fully expanded stage (``vegbake.shaders.load``).

    Returns
    -------
    text : str
    bindings : list of dict
        ``{"name", "kind" ("uniform block" | "storage block" | "texture unit"), "binding",
        "vulkan": [set, binding]}`` per resource, in declaration order.
    """
    # which textures are sampled as shadow maps
    shadow = {m.group(2) for m in _COMBINE.finditer(text) if m.group(1) == "sampler2DShadow"}
    text = _COMBINE.sub(r"\2", text)
    counters = {"uniform block": 0, "storage block": 0, "texture unit": 0}
    bindings = []
    out_lines = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#extension GL_EXT_samplerless_texture_functions"):
            continue
        m = re.match(r"layout\s*\(([^)]*)\)\s*uniform\s+(sampler|samplerShadow)\s+(\w+)\s*;", s)
        if m:  # separate sampler objects do not exist in OpenGL: the texture carries the state
            continue
        m = re.match(r"(\s*)layout\s*\(([^)]*)\)\s*(.*)$", line)
        if m and "binding" in m.group(2):
            indent, quals, rest = m.groups()
            q = dict(re.findall(r"(\w+)\s*=\s*(\w+)", quals))
            flags = [x.strip() for x in quals.split(",") if "=" not in x and x.strip()]
            vk = [int(q.get("set", 0)), int(q["binding"])]
            tex = re.match(r"uniform\s+(texture2D|texture2DArray|textureCube)\s+(\w+)\s*;(.*)", rest)
            if tex:
                kind, tname = "texture unit", tex.group(2)
                ctype = {"texture2D": "sampler2DShadow" if tname in shadow else "sampler2D",
                         "texture2DArray": "sampler2DArray", "textureCube": "samplerCube"}[tex.group(1)]
                rest = f"uniform {ctype} {tname};{tex.group(3)}"
                name = tname
            elif re.match(r"uniform\b", rest):
                kind, name = "uniform block", re.match(r"uniform\s+(\w+)", rest).group(1)
            elif re.search(r"\bbuffer\b", rest):
                kind = "storage block"
                name = re.search(r"buffer\s+(\w+)", rest).group(1)
            else:
                out_lines.append(line)
                continue
            b = counters[kind]
            counters[kind] += 1
            bindings.append({"name": name, "kind": kind, "binding": b, "vulkan": vk})
            keep = flags + [f"{k} = {v}" for k, v in q.items() if k not in ("set", "binding")]
            line = f"{indent}layout({', '.join(keep + [f'binding = {b}'])}) {rest}"
        out_lines.append(line)
    text = "\n".join(out_lines) + "\n"
    if re.search(r"\bset\s*=", text):
        raise ShaderError("OpenGL conversion left a `set =` qualifier",
                          fix="report this: a layout the converter does not know")
    return text, bindings


def _code_sub(pattern, repl, text):
    """``re.sub`` on the code of each line, leaving ``//`` comments alone."""
    out = []
    for ln in text.splitlines():
        code, sep, comment = ln.partition("//")
        out.append(re.sub(pattern, repl, code) + sep + comment)
    return "\n".join(out) + "\n"


def to_webgl(text: str) -> tuple[str, list[dict]]:
    """Expanded ``wind.glsl`` (Vulkan GLSL 4.50) as a GLSL ES 3.00 chunk for WebGL2.

    The ``WindParams`` block becomes one uniform per member named ``vb_<member>``; the
    ``Branches`` storage buffer becomes ``uniform highp sampler2D vb_branches`` (the branch
    table's 2D RGBA32F layout, ``vb_branch_width`` texels wide) read by ``vb_branch(i)``;
    ``noise_tex`` becomes ``vb_noise``.

    Returns
    -------
    text : str
    uniforms : list of dict
        ``{"name", "type"}`` of every uniform the chunk declares.
    """
    block = re.search(r"layout\([^)]*\)\s*uniform\s+WindParams\s*\{(.*?)\}\s*wind\s*;", text, re.S)
    if not block:
        raise ShaderError("wind.glsl has no `uniform WindParams {...} wind;` block",
                          fix="update vegbake/shaders/export.py:to_webgl to the new layout")
    members = re.findall(r"^\s*(\w+)\s+(\w+)\s*;", block.group(1), re.M)
    uniforms = [{"name": f"vb_{n}", "type": t} for t, n in members]
    decl = "\n".join(f"uniform {t} vb_{n};" for t, n in members)
    text = text[:block.start()] + decl + text[block.end():]
    text = _code_sub(r"\bwind\.(\w+)", r"vb_\1", text)
    buf = re.search(r"layout\([^)]*\)\s*readonly\s+buffer\s+Branches\s*\{[^}]*\}\s*;", text, re.S)
    if not buf:
        raise ShaderError("wind.glsl has no `readonly buffer Branches` block",
                          fix="update vegbake/shaders/export.py:to_webgl to the new layout")
    text = text[:buf.start()] + (
        "uniform highp sampler2D vb_branches;   // RGBA32F, branchTableLayout: texel i at (i % w, i / w)\n"
        "uniform int vb_branch_width;\n"
        "vec4 vb_branch(int i) {\n"
        "    return texelFetch(vb_branches, ivec2(i - vb_branch_width * (i / vb_branch_width),"
        " i / vb_branch_width), 0);\n}") + text[buf.end():]
    text = _code_sub(r"\bbranches\[([^\]]+)\]", r"vb_branch(int(\1))", text)
    text = re.sub(r"layout\([^)]*\)\s*uniform\s+texture2D\s+noise_tex\s*;",
                  "uniform highp sampler2D vb_noise;", text)
    text = _code_sub(r"\bnoise_tex\b", "vb_noise", text)
    text = "\n".join(ln for ln in text.splitlines() if not ln.strip().startswith("#extension")
                     and not ln.strip().startswith("#version")) + "\n"
    uniforms += [{"name": "vb_branches", "type": "sampler2D"},
                 {"name": "vb_branch_width", "type": "int"},
                 {"name": "vb_noise", "type": "sampler2D"}]
    code = "\n".join(ln.split("//", 1)[0] for ln in text.splitlines())
    for bad in ("layout(", "set =", "buffer ", "texture2D "):
        if bad in code:
            raise ShaderError(f"WebGL conversion left {bad!r} in wind.glsl",
                              fix="update vegbake/shaders/export.py:to_webgl")
    return text, uniforms


def webgl_files(defines: dict | None = None) -> list[ShaderFile]:
    """The WebGL2 wind chunk as ``wind.webgl.glsl`` and an ES module ``vegbake-wind.glsl.js``."""
    variables = {**DEFAULTS, **(defines or {}), "WIND_GROUP": 0}
    text, uniforms = to_webgl(load("wind.glsl", "glsl", **variables))
    used = {k: variables[k] for k in sorted(_raw_variables("wind.glsl", "glsl"))}
    head = ("// vegbake GLSL ES 3.00 (webgl) from wind.glsl; a chunk for WebGL2 vertex shaders\n"
            f"// variables: {', '.join(f'{k}={v}' for k, v in used.items())}\n"
            "// generated by `vegbake shaders --target webgl`: do not edit, regenerate.\n"
            "// uniforms: " + ", ".join(f"{u['type']} {u['name']}" for u in uniforms) + "\n")
    glsl = head + text
    js = ("// Generated by `vegbake shaders js/three --target webgl` from "
          "vegbake/shaders/glsl/wind.glsl: do not edit, regenerate.\n"
          f"export const UNIFORMS = {json.dumps(uniforms)};\n"
          "export default `\n" + glsl.replace("\\", "\\\\").replace("`", "\\`")
          .replace("${", "\\${") + "`;\n")
    common = dict(source="wind.glsl", language="glsl", target="webgl", stages=["chunk"],
                  variables=used)
    return [ShaderFile(name="wind.webgl.glsl", text=glsl, **common),
            ShaderFile(name="vegbake-wind.glsl.js", text=js, **common)]


#: The HLSL includes for engines, in the order an engine would read them.
HLSL_FILES = ("wind.hlsl", "lighting.hlsl", "vegbake.hlsl", "vegbake_unity.hlsl")


def hlsl_files(defines: dict | None = None) -> list[ShaderFile]:
    """The HLSL includes, each self-contained (its includes inlined): ``wind.hlsl`` and
    ``lighting.hlsl`` (generated from VSL), ``vegbake.hlsl`` (both, plus
    ``vegbake_wind_params``: the Unreal custom-node include) and ``vegbake_unity.hlsl``
    (Shader Graph custom functions)."""
    files = []
    for name in HLSL_FILES:
        variables = {**DEFAULTS, **(defines or {})}
        used = {k: variables[k] for k in sorted(_raw_variables(name, "hlsl"))}
        f = ShaderFile(name=name, source=name, language="hlsl", target="d3d", stages=["include"],
                       variables=used, text=load(name, "hlsl", **variables))
        f.text = _header(f) + f.text
        files.append(f)
    return files


def js_files(defines: dict | None = None) -> list[ShaderFile]:
    """``wind.mjs``: the wind in JavaScript (float64), generated from ``source/wind.vsl``;
    ``js/wind.mjs`` is this output (tests check it is current)."""
    from . import _finish
    from .vsl import generate

    variables = {**DEFAULTS, **(defines or {})}
    used = {k: variables[k] for k in sorted(set(_VARIABLE.findall(generate("wind", "js"))))}
    text = ("// Generated by `vegbake shaders js --lang js` from vegbake/shaders/source/wind.vsl "
            "(float64 JavaScript):\n// do not edit, regenerate.  "
            + ", ".join(f"{k}={v}" for k, v in used.items()) + "\n"
            + _finish("wind.mjs", "js", generate("wind", "js"), variables))
    return [ShaderFile(name="wind.mjs", source="wind.vsl", language="js", target="node",
                       stages=["module"], variables=used, text=text)]


def _header(f: ShaderFile) -> str:
    c = "//"
    lines = [f"{c} vegbake {f.language.upper()} ({f.target}) from {f.source}; stages: "
             f"{', '.join(f.stages)}",
             f"{c} variables: " + ", ".join(f"{k}={v}" for k, v in sorted(f.variables.items())),
             f"{c} generated by `vegbake shaders`: every include and variable expanded."]
    if f.bindings:
        lines.append(f"{c} OpenGL bindings (kind binding <- Vulkan set, binding):")
        lines += [f"{c}   {b['name']}: {b['kind']} {b['binding']} <- {b['vulkan'][0]}, "
                  f"{b['vulkan'][1]}" for b in f.bindings]
    return "\n".join(lines) + "\n"


def export_shaders(language: str = "glsl", target: str = "vulkan",
                   defines: dict | None = None) -> list[ShaderFile]:
    """Every stage and variant of ``language`` for ``target``, expanded.

    Parameters
    ----------
    language : {"glsl", "wgsl", "hlsl"}
    target : {"vulkan", "opengl", "webgl"}
        GLSL only; WGSL and HLSL have one target each and accept "vulkan", the default.
    defines : dict, optional
        Template values over :data:`vegbake.shaders.DEFAULTS` (e.g. ``{"POISSON_TAPS": 12}``).

    Returns
    -------
    list of ShaderFile
    """
    if target not in TARGETS:
        raise ShaderError(f"target {target!r} is invalid, it must be one of {TARGETS}")
    if language in ("wgsl", "hlsl", "js") and target != "vulkan":
        raise ShaderError(f"--target {target} applies to GLSL only ({language.upper()} has one "
                          "target)", fix="pass --lang glsl --target opengl, or drop --target")
    defines = dict(defines or {})
    if language == "glsl" and target == "webgl":
        return webgl_files(defines)
    unknown = sorted(set(defines) - set(DEFAULTS) - set(SWITCHES))
    if unknown:
        raise ShaderError(f"unknown shader variable(s) {', '.join(unknown)}",
                          fix=f"use one of {', '.join(sorted(set(DEFAULTS) | set(SWITCHES)))}")
    if language == "hlsl":
        return hlsl_files(defines)
    if language == "js":
        return js_files(defines)
    files = []
    for name in stage_files(language):
        used = _raw_variables(name, language)
        switches = [s for s in SWITCHES if s in used and s not in defines]
        for values in product((0, 1), repeat=len(switches)):
            sw = dict(zip(switches, values))
            variables = {**DEFAULTS, **FILE_VARIABLES.get(name, {}), **defines, **sw}
            text = load(name, language, **variables)
            used_values = {k: variables[k] for k in sorted(used)}
            if language == "glsl":
                stages = [_GLSL_STAGE.get("." + name.rsplit(".", 1)[-1], "unknown")]
            else:
                stages = [f"{kind}:{fn}" for kind, fn in _WGSL_ENTRY.findall(text)]
            f = ShaderFile(name=_variant_name(name, sw), source=name, language=language,
                           target=target if language == "glsl" else "webgpu", stages=stages,
                           variables=used_values, text=text)
            if language == "glsl" and target == "opengl":
                f.text, f.bindings = to_opengl(text)
            files.append(f)
    for f in files:
        body = f.text
        if language == "glsl":  # #version must stay the first line
            first, _, rest = body.partition("\n")
            f.text = first + "\n" + _header(f) + rest
        else:
            f.text = _header(f) + body
    return files


def manifest(files: list[ShaderFile]) -> str:
    """``shaders.json``: what each written file is (stable order, for diffing)."""
    return json.dumps([{"file": f.name, "source": f.source, "language": f.language,
                        "target": f.target, "stages": f.stages, "variables": f.variables,
                        **({"bindings": f.bindings} if f.bindings is not None else {})}
                       for f in files], indent=1) + "\n"
