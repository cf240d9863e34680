"""How vegbake encodes its vertex and wind data as glTF accessors (docs/format.md,
"Encodings"): tangents, wind rows and weights (FLOAT, or ``compact`` 16-bit codes), curve
offsets, UVs, AO colours, the branch table's 2D layout and 16-bit texture, the noise values.
"""

from __future__ import annotations

import numpy as np

from ..geometry.tangents import vertex_tangents
from .export_memo import memoized
from .gltf_builder import (RECORDS_PER_ROW, SHORT, UNSIGNED_BYTE, UNSIGNED_SHORT)

__all__ = ["branch_layout", "branch_texture", "NO_ROW"]


def _mesh_tangents(mesh):
    """The mesh's own tangents (a LOD level keeps LOD 0's), else from UV derivatives."""
    own = getattr(mesh, "tangents", None)
    if own is not None:
        return own
    return memoized(vertex_tangents, mesh.positions, mesh.normals, mesh.uvs, mesh.faces)


#: ``_VEGBAKE_WIND_ROWS`` code of "no branch at this level" when rows are UNSIGNED_SHORT.
NO_ROW = 65535


def _rows_accessor(b, rows, compact=False):
    """Rows as VEC4 FLOAT (-1 for none); with ``compact``, VEC4 UNSIGNED_SHORT (NO_ROW for -1)
    when they fit."""
    rows = np.asarray(rows)
    if compact and (rows.size == 0 or rows.max() < NO_ROW):
        return b.accessor(np.where(rows < 0, NO_ROW, rows), "VEC4", ctype=UNSIGNED_SHORT)
    return b.accessor(rows.astype(np.float32), "VEC4")


def _weights_accessor(b, w, compact=False):
    """Weights as VEC4 FLOAT; with ``compact``, normalised UNSIGNED_SHORT (the wind stage has
    already rounded them to these 16-bit steps, so both encodings hold the same values)."""
    if compact:
        return b.accessor(w, "VEC4", ctype=UNSIGNED_SHORT, normalized=True)
    return b.accessor(np.asarray(w, np.float32), "VEC4")


def _curve_accessors(b, curve, scale, compact=False):
    """Curve offsets (n, 4, 3) as three VEC4 attributes ``_VEGBAKE_WIND_CURVE_X/Y/Z``:
    component k of X, Y, Z is level k's offset (the columns of the shaders' mat3x4).  FLOAT;
    with ``compact``, normalised SHORT of ``C / curveScale`` (the wind stage has already
    rounded the offsets to these steps, so both encodings hold the same values)."""
    c = np.asarray(curve, np.float64)
    if compact:
        c = c / np.asarray(scale, np.float64)[None, :, None]
        return {f"_VEGBAKE_WIND_CURVE_{name}": b.accessor(c[:, :, j], "VEC4", ctype=SHORT,
                                                          normalized=True)
                for j, name in enumerate("XYZ")}
    return {f"_VEGBAKE_WIND_CURVE_{name}": b.accessor(
        np.ascontiguousarray(c[:, :, j].astype(np.float32)), "VEC4") for j, name in enumerate("XYZ")}


def _curve_scale(wd):
    return np.ones(4) if wd.curve_scale is None else np.asarray(wd.curve_scale, np.float64)


def _uv_accessor(b, uv):
    """TEXCOORD_0 as normalised UNSIGNED_SHORT when every UV lies in [0, 1], else FLOAT."""
    uv = np.asarray(uv)
    if uv.size and uv.min() >= 0 and uv.max() <= 1:
        return b.accessor(uv, "VEC2", ctype=UNSIGNED_SHORT, normalized=True)
    return b.accessor(uv, "VEC2")


def _color_accessor(b, rgb):
    """RGB in [0, 1] as VEC4 normalised UNSIGNED_BYTE (alpha 1): 8-bit steps are 0.4 %,
    below the AO bake's 2 % error, and VEC4 keeps vertex elements 4-byte aligned."""
    return b.accessor(_vec4(rgb, 1.0), "VEC4", ctype=UNSIGNED_BYTE, normalized=True)


def _vec4(a, fill=0.0):
    a = np.asarray(a, np.float64)
    if a.shape[1] == 4:
        return a
    out = np.full((len(a), 4), fill)
    out[:, : a.shape[1]] = a
    return out


def _pow2(n: int) -> int:
    return 1 << max(0, int(n) - 1).bit_length()


def branch_layout(rows: int) -> tuple[int, int]:
    """(records per texture row, texture rows) of the 2D branch layout of ``rows`` records.

    Both the texture width (4 texels per record) and the height are powers of two, so the
    table is a power-of-two RGBA texture at most ``4 * RECORDS_PER_ROW`` = 1024 texels wide.
    Record r, texel j sits at ``(4 (r % per_row) + j, r // per_row)``; in row-major order that
    is texel ``4 r + j``, so the 2D layout is the linear table padded with zero records.
    """
    per_row = min(_pow2(max(rows, 1)), RECORDS_PER_ROW)
    return per_row, _pow2(-(-max(rows, 1) // per_row))


def branch_texture(table: np.ndarray):
    """The 16-bit RGBA branch texture of the 64-byte records and its decode constants.

    Record r occupies texels ``(4 (r % per_row) + j, r // per_row)`` (:func:`branch_layout`),
    j = 0..3; texel j channel c holds ``table[r, 4 j + c]`` as
    ``value = code / 65535 * scale + offset`` with the per-(j, c) ``scale``/``offset``
    returned here.

    Returns
    -------
    image : (h, w, 4) uint16
        h and w powers of two.
    scale, offset : (16,) float
    """
    r = len(table)
    lo = table.min(axis=0).astype(np.float64) if r else np.zeros(16)
    hi = table.max(axis=0).astype(np.float64) if r else np.ones(16)
    scale = np.where(hi > lo, hi - lo, 1.0)
    codes = np.round((table - lo) / scale * 65535).astype(np.uint16)
    per_row, h = branch_layout(r)
    img = np.zeros((h * per_row, 16), np.uint16)
    img[:r] = codes
    img = img.reshape(h, per_row * 4, 4)
    return img, scale, lo


def _padded_table(table: np.ndarray) -> np.ndarray:
    """The float table in its 2D layout: (h * per_row * 4, 4) float32, zero records past the end."""
    per_row, h = branch_layout(len(table))
    out = np.zeros((h * per_row, 16), np.float32)
    out[:len(table)] = table
    return out.reshape(-1, 4)


def _noise_accessor(b, codes) -> int:
    """The decoded noise (``code / 65535 * 2 - 1``) as RGBA32F texels, row-major (S * S, 4),
    alpha 0: a web engine uploads it as a float texture without decoding a 16-bit PNG."""
    s = codes.shape[0]
    vals = np.zeros((s * s, 4), np.float32)
    vals[:, :3] = (codes.reshape(s * s, -1)[:, :3].astype(np.float64) / 65535.0 * 2.0 - 1.0)
    return b.accessor(vals, "VEC4", target=None)
