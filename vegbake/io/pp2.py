"""Unreal Pivot Painter 2 textures from the branch table (``vegbake build --pp2``).

Writes the two textures Unreal's ``PivotPainter2FoliageShader`` material function samples,
in the layouts of Epic's Pivot Painter 2 MAXScript (docs/engines.md, "Unreal"):

* ``<stem>_pp2_pivot_index.exr``: RGB "Pivot Position (16-bit)", the element's pivot in
  Unreal's local frame and units (cm); A "Parent Index (Int as float)": the half float whose
  bits are ``parent + 1024`` (a root names itself), which ``ms_PivotPainter2_UnpackIntegerAsFloat``
  turns back into the integer.
* ``<stem>_pp2_xvector_extent.exr``: RGB "X Vector (8-bit)", ``(axis + 1) / 2`` in Unreal's
  frame; A "X Extent (8-bit)", ``clip(extent_cm / 8, 1, 256) / 256`` (decoded as ``A * 2048``:
  8 to 2048 cm, as the MAXScript stores it).

Both are RGBA 16-bit float OpenEXR (OpenImageIO).  One element per branch-table row (the
wind's data rows, levels 0..3); texel ``i`` (row-major from the top-left) holds element
``i``; every vertex carries its element's texel centre as ``TEXCOORD_1`` (a trunk vertex its
deepest row, a leaf vertex the row of the twig it hangs from).

Frames: glTF is right handed, +Y up, metres; Unreal is left handed, +Z up, centimetres, and
its glTF importer maps ``(x, y, z) -> 100 (x, z, y)`` (Epic's glTF exporter's ConvertVector
is the same swap), so the textures hold ``100 (x, z, y)`` positions and ``(x, z, y)`` axes.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["PP2_SUFFIXES", "MAX_ELEMENTS", "texture_size", "pack_index", "to_unreal",
           "row_parents", "vertex_elements", "element_uvs", "pp2_textures", "pp2_paths",
           "pp2_files", "pp2_uv_set"]

#: File name suffixes beside the output (``tree.glb`` -> ``tree_pp2_pivot_index.exr``).
PP2_SUFFIXES = ("_pp2_pivot_index.exr", "_pp2_xvector_extent.exr")
#: ``index + 1024`` must stay a finite half float (bits <= 0x7BFF).
MAX_ELEMENTS = 0x7BFF - 1024 + 1
#: The EXR header's Software attribute (vegbake.io.outputs.written_by_vegbake reads it).
EXR_SOFTWARE = "vegbake --pp2"
#: The glTF UV set holding the element (TEXCOORD_1; Unreal's UV channel 1).
pp2_uv_set = 1


def texture_size(n: int) -> tuple[int, int]:
    """Width and height of the PP2 texture for ``n`` elements, as the MAXScript picks them.

    The script looks for a width <= 256 that divides ``n`` exactly, counting down from
    ``ceil(n / 2)`` (in steps of two when ``n / 2`` is even); without one (or when the
    height would pass 256) it takes ``h = floor(sqrt n)``, ``w = ceil(n / h)``.
    """
    n = int(n)
    if n <= 0:
        return 1, 1
    half = math.ceil(n / 2)
    w = min(half, 256)
    step = 2 if (n / 2) % 2 == 0 else 1
    while w > 1 and n % w:
        w = max(w - step, 1)
    if w == 1 or n / w > 256:
        h = math.floor(math.sqrt(n))
        return math.ceil(n / h), h
    return w, n // w


def pack_index(index: np.ndarray) -> np.ndarray:
    """(n,) int -> (n,) float16 whose bit pattern is ``index + 1024`` (PP2 "Int as float")."""
    return (np.asarray(index, np.int64) + 1024).astype(np.uint16).view(np.float16)


def to_unreal(v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(..., 3) glTF (right handed, +Y up) -> Unreal (left handed, +Z up): ``scale (x, z, y)``."""
    v = np.asarray(v, np.float64)
    return v[..., [0, 2, 1]] * scale


def row_parents(tree) -> np.ndarray:
    """(r,) int64: the data row each branch-table row hangs from; a root row names itself."""
    wd, br = tree.wind, tree.branches
    r = len(wd.table)
    parent = np.arange(r, dtype=np.int64)
    row = wd.row_of_branch
    p = br.parent
    ok = (row >= 0) & (p >= 0)
    prow = np.where(ok, row[np.where(p >= 0, p, 0)], -1)
    ok &= (prow >= 0) & (prow != row)
    parent[row[ok]] = prow[ok]
    return parent


def vertex_elements(rows: np.ndarray) -> np.ndarray:
    """(n, 4) rows per level (-1: none) -> (n,) the deepest row (0 when a vertex has none)."""
    rows = np.asarray(rows, np.int64)
    valid = rows >= 0
    deepest = np.where(valid.any(axis=1), 3 - np.argmax(valid[:, ::-1], axis=1), 0)
    out = rows[np.arange(len(rows)), deepest]
    return np.where(out >= 0, out, 0)


def element_uvs(elements: np.ndarray, w: int, h: int) -> np.ndarray:
    """(n,) element -> (n, 2) float32 texel centres, glTF/Unreal UV (v down from the top)."""
    e = np.asarray(elements, np.int64)
    return np.stack([(e % w + 0.5) / w, (e // w + 0.5) / h], axis=1).astype(np.float32)


def pp2_textures(tree) -> dict:
    """The PP2 texel data and per-vertex UVs of a tree after the wind stage.

    Returns
    -------
    dict
        ``pivot_index``, ``xvector_extent``: (h, w, 4) float16; ``size``: (w, h);
        ``uv``: {"bark": (n_trunk, 2), "leaves": (n_leaf, 2) or None} float32.
    """
    from ..errors import OptionsError

    wd = tree.wind
    if wd is None:
        raise OptionsError("--pp2 needs the wind data, and this tree has none", stage="export",
                           fix="build a tree with a trunk (branches) to get the wind")
    if getattr(tree, "lods", ()):
        raise OptionsError("--pp2 with --lods is not supported (the textures index LOD 0's "
                           "vertices only)", stage="export", fix="build without --lods")
    t = np.asarray(wd.table, np.float64)
    r = len(t)
    if r > MAX_ELEMENTS:
        raise OptionsError(f"the tree has {r} branch-table rows, Pivot Painter 2 holds at most "
                           f"{MAX_ELEMENTS} elements", stage="export",
                           fix="build without --pp2, or use a tree with fewer branches")
    w, h = texture_size(r)
    base, length, up, right = t[:, 4:7], t[:, 7], t[:, 8:11], t[:, 12:15]
    axis = np.cross(right, up)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-30)
    tex1 = np.zeros((w * h, 4), np.float16)
    tex2 = np.zeros((w * h, 4), np.float16)
    tex1[:r, :3] = to_unreal(base, 100.0)
    tex1[:r, 3] = pack_index(row_parents(tree))
    tex1[r:, 3] = pack_index(np.arange(r, w * h))  # unused texels: roots of their own
    tex2[:r, :3] = (to_unreal(axis) + 1.0) / 2.0
    tex2[:r, 3] = np.clip(length * 100.0 / 8.0, 1.0, 256.0) / 256.0
    uv = {"bark": element_uvs(vertex_elements(wd.rows), w, h),
          "leaves": (element_uvs(vertex_elements(wd.leaf_rows), w, h)
                     if tree.leaves is not None and len(wd.leaf_rows) else None)}
    return {"pivot_index": tex1.reshape(h, w, 4), "xvector_extent": tex2.reshape(h, w, 4),
            "size": (w, h), "uv": uv}


def encode_exr(pixels: np.ndarray) -> bytes:
    """(h, w, 4) float16 -> the bytes of an RGBA half-float OpenEXR (ZIP), same bytes each time."""
    import OpenImageIO as oiio

    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, oiio.HALF)
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", "")  # else OpenImageIO writes the clock as capDate
    spec.attribute("Software", EXR_SOFTWARE)  # how a rebuild knows vegbake wrote the file
    fd, tmp = tempfile.mkstemp(suffix=".exr")
    os.close(fd)
    try:
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise RuntimeError(f"OpenImageIO cannot write EXR: {oiio.geterror()}")
        # float16 -> float32 is exact, and back to half is then exact too (parent bits kept)
        ok = out.write_image(np.ascontiguousarray(pixels, np.float32))
        out.close()
        if not ok:
            raise RuntimeError(f"OpenImageIO cannot write EXR: {oiio.geterror()}")
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)


def pp2_paths(out) -> list[Path]:
    """The two texture paths beside ``out``."""
    out = Path(out)
    return [out.with_name(out.stem + s) for s in PP2_SUFFIXES]


def pp2_files(data: dict, out) -> dict[Path, bytes]:
    """``{path: bytes}`` of both textures beside ``out`` (the caller writes them atomically)."""
    p1, p2 = pp2_paths(out)
    return {p1: encode_exr(data["pivot_index"]), p2: encode_exr(data["xvector_extent"])}
