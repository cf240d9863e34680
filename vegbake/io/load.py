"""Load a generator tree (OBJ, glTF/GLB, FBX, PLY) into the :class:`~vegbake.tree.Tree` document.

The model must be split into a trunk object (trunk and every branch, each a separate
triangle tube) and an optional leaves object (paper §5.1).  Objects are OBJ ``o``/``g``
groups or glTF nodes; each is also known by its material name.

The readers live beside this module: :mod:`~vegbake.io.obj` (vectorised OBJ parser),
:mod:`~vegbake.io.gltf_read` on :mod:`~vegbake.io.gltf_data` (a conforming glTF 2.0
decoder: scene graph, sparse, normalized, quantized, meshopt, Draco, strips and fans),
:mod:`~vegbake.io.fbx` (binary and ASCII FBX through ufbx) and :mod:`~vegbake.io.ply`
(header counts checked against the data).  The up axis is the file's declared one (glTF,
FBX), the one the geometry shows (:mod:`~vegbake.io.axes`, OBJ and PLY) or ``--up-axis``.  Every format ends in
:func:`vegbake.io.mesh.assemble`, which drops degenerate and duplicate triangles (counted
warnings), makes glTF-style vertices from the unique (position, uv, normal) corners in
first-occurrence order, and fills missing UVs (zeros) and normals (area weighted).

Output frames follow ``docs/conventions.md``: right handed, +Y up, metres, float64.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import InputError, InvalidMeshError, OptionsError, VegbakeError
from ..pipeline import Context
from ..tree import Tree
from .mesh import DEGENERATE_RTOL, LEAF_KEYWORDS, TRUNK_KEYWORDS, assemble
from .source import FIX_FORMAT, STAGE, check_regular_file, read_bytes, short
from ..options import LoadOptions  # noqa: F401  (defined with the other stage options)

__all__ = [
    "normal_up_axis",
    "LoadOptions",
    "load_tree",
    "TRUNK_KEYWORDS",
    "LEAF_KEYWORDS",
    "DEGENERATE_RTOL",
    "UP_AXES",
    "FORMATS",
]

#: Accepted ``up_axis`` values: the file's declared or evident axis, or a signed axis.
UP_AXES = ("AUTO", "Y", "Z", "X", "-Y", "-Z", "-X")
#: File extension -> format name.
FORMATS = {".obj": "obj", ".gltf": "gltf", ".glb": "gltf", ".ply": "ply", ".fbx": "fbx"}


def load_tree(path, options: LoadOptions = LoadOptions(), ctx: Context | None = None) -> Tree:
    """Read a tree model file into a :class:`Tree`.

    Parameters
    ----------
    path : str or os.PathLike
        ``.obj``, ``.gltf``, ``.glb``, ``.fbx`` or ``.ply`` file.
    options : LoadOptions
    ctx : Context, optional
        Receives counted warnings (dropped triangles, triangulated polygons, filled
        attributes).

    Returns
    -------
    Tree
        ``trunk`` and ``leaves`` (``None`` when the file has no leaves object);
        ``meta`` holds the counts and the chosen object names.

    Raises
    ------
    InputError
        Missing, unreadable, non-regular or unsupported file; a required glTF extension
        vegbake cannot honour.
    InvalidMeshError
        Unusable content: no faces, no trunk object, non-finite values, bad indices,
        header counts that disagree with the data, magnitudes float32 cannot hold.
    OptionsError
        Invalid ``up_axis`` or ``scale``.
    """
    ctx = ctx if ctx is not None else Context()
    path = Path(path)
    name = str(path)
    up = _check_options(options, name)
    fmt = _check_file(path)
    # only this format's reader is imported (the glTF reader's import alone takes 6 ms)
    if fmt == "obj":
        from .obj import read_obj as reader
    elif fmt == "gltf":
        from .gltf_read import read_gltf as reader
    elif fmt == "fbx":
        from .fbx import read_fbx as reader
    else:
        from .ply import read_ply as reader
    try:
        from .resources import allowing_outside

        with allowing_outside(options.allow_outside_resources):  # .mtl, textures, buffers
            src = reader(path)
        return assemble(src, path, fmt, up, options, ctx)
    except VegbakeError:
        raise
    except (ValueError, IndexError, KeyError, TypeError, UnicodeDecodeError,
            OverflowError) as exc:
        raise InvalidMeshError(f"cannot read the {fmt.upper()} data ({short(exc)})",
                               stage=STAGE, path=name, fix=FIX_FORMAT) from exc
    except MemoryError as exc:
        raise InputError("not enough memory to load the file", stage=STAGE, path=name,
                         fix="split the model or free memory") from exc


def _check_options(options: LoadOptions, name: str) -> str:
    up = normal_up_axis(options.up_axis)
    if up not in UP_AXES:
        raise OptionsError(f"up axis {options.up_axis!r} is invalid, it must be one of "
                           f"auto, {', '.join(UP_AXES[1:])}", stage=STAGE, path=name,
                           fix="pass --up-axis auto, Y or Z")
    try:
        scale = float(options.scale)
    except (TypeError, ValueError):
        scale = math.nan
    if not (math.isfinite(scale) and scale > 0):
        raise OptionsError(f"scale {options.scale!r} is invalid, it must be a finite number > 0",
                           stage=STAGE, path=name, fix="pass --scale 0.01 for centimetres")
    for label, value in (("trunk", options.trunk), ("leaves", options.leaves)):
        if value is not None and not str(value).strip():
            raise OptionsError(f"--{label} name is empty", stage=STAGE, path=name,
                               fix=f"pass --{label} NAME or leave it out")
    return up



def normal_up_axis(value) -> str:
    """``"auto"``/``"+z"``/``" y "`` -> ``"AUTO"``/``"Z"``/``"Y"`` (not checked)."""
    return str(value).strip().upper().lstrip("+")


def _check_file(path: Path) -> str:
    name = str(path)
    check_regular_file(path, STAGE, fix="pass the .obj/.glb/.gltf/.fbx/.ply file")
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"unsupported format {path.suffix or '(no extension)'!r} "
                         f"(vegbake reads {', '.join(sorted(FORMATS))})",
                         stage=STAGE, path=name, fix=FIX_FORMAT)
    if not os.access(path, os.R_OK):
        raise InputError("cannot read the file (permission denied)", stage=STAGE, path=name,
                         fix="check the file permissions")
    read_bytes(path, 1)
    return fmt
