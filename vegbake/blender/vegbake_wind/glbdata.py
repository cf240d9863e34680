"""What the Blender wind needs from a vegbake glTF file, read without Blender or vegbake.

This module runs in three places: inside Blender (the add-on's operator), in Blender's Python
as a module (``vegbake blender``), and in vegbake's own Python (the command checks the file
before it starts Blender).  It needs only the standard library and numpy, which Blender ships.

The branch table and the noise are read from their float accessors (docs/format.md:
``branchTable``, ``noiseTexture.values``), the exact float32 values vegbake wrote, never
from the PNG images: the Geometry Nodes graph looks them up by index, so nothing is
filtered or quantised on the way.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import struct
from dataclasses import dataclass

import numpy as np

__all__ = ["WindFileError", "WindData", "read_wind"]

_GLB_MAGIC = 0x46546C67
_JSON_CHUNK = 0x4E4F534A
_BIN_CHUNK = 0x004E4942
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class WindFileError(ValueError):
    """A file the Blender wind cannot use; the message is one line: file, problem, fix."""


@dataclass(frozen=True)
class WindData:
    """The wind of one vegbake file, as the Geometry Nodes graph needs it.

    Attributes
    ----------
    path : str
    params : dict
        The extension's ``parameters`` (camelCase, absolute units).
    levels : int
        Hierarchy levels with data (1..4).
    height : float
        Tree height (metres).
    packed : (rows, 4) float32
        Texel 0 of every branch-table record, ``q (1 + phase)``.
    noise : (S * S, 3) float32
        Decoded noise values, row-major: index ``row * S + column`` (row from v).
    noise_size : int
        S.
    leaf_materials : tuple of str
        glTF names of the leaf primitives' materials.
    bark_materials : tuple of str
        glTF names of the bark primitives' materials.
    nodes : tuple of dict
        The file's glTF nodes (JSON), for vegbake_lod.organize_lods.
    """

    path: str
    params: dict
    levels: int
    height: float
    packed: np.ndarray
    noise: np.ndarray
    noise_size: int
    leaf_materials: tuple
    bark_materials: tuple
    nodes: tuple = ()

    @property
    def direction_degrees(self) -> float:
        """The file's wind direction as the ``--config`` azimuth (0 = +X, 90 = -Z, glTF axes)."""
        d = self.params["windDirection"]
        return math.degrees(math.atan2(-d[2], d[0])) + 0.0


def _fail(path, problem, fix):
    raise WindFileError(f"{path}: {problem}; {fix}")


def _load(path):
    """(json document, binary chunk or None) of a .glb or .gltf file."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        _fail(path, f"cannot read it ({exc.strerror or exc})", "check the path")
    if len(raw) >= 12 and struct.unpack_from("<I", raw, 0)[0] == _GLB_MAGIC:
        try:
            doc, binary, off = None, None, 12
            while off + 8 <= len(raw):
                length, kind = struct.unpack_from("<II", raw, off)
                chunk = raw[off + 8: off + 8 + length]
                if kind == _JSON_CHUNK and doc is None:
                    doc = json.loads(chunk.decode("utf-8"))
                elif kind == _BIN_CHUNK and binary is None:
                    binary = chunk
                off += 8 + length
        except (ValueError, UnicodeDecodeError) as exc:
            _fail(path, f"a damaged GLB ({exc.__class__.__name__})", "rebuild it with vegbake build")
        if not isinstance(doc, dict):
            _fail(path, "a GLB without a JSON chunk", "rebuild it with vegbake build")
        return doc, binary
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError):
        _fail(path, "not a glTF file (neither GLB nor glTF JSON)",
              "pass the .glb that vegbake build wrote")
    if not isinstance(doc, dict):
        _fail(path, "not a glTF file (its JSON is not an object)", "pass the .glb that vegbake build wrote")
    return doc, None


def _buffer(path, doc, binary, index):
    try:
        buf = doc["buffers"][index]
    except (KeyError, IndexError, TypeError):
        _fail(path, f"buffer {index} is missing", "rebuild it with vegbake build")
    uri = buf.get("uri")
    if uri is None:
        if binary is None:
            _fail(path, "its buffer has no data", "rebuild it with vegbake build")
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    full = os.path.join(os.path.dirname(os.path.abspath(path)), uri)
    try:
        with open(full, "rb") as fh:
            return fh.read()
    except OSError:
        _fail(path, f"its buffer file {uri} is missing", "keep the .bin beside the .gltf")


def _float_accessor(path, doc, binary, index, what):
    """(count, components) float32 array of a FLOAT accessor (no sparse, any stride)."""
    try:
        acc = doc["accessors"][int(index)]
        view = doc["bufferViews"][acc["bufferView"]]
    except (KeyError, IndexError, TypeError, ValueError):
        _fail(path, f"the {what} accessor is missing", "rebuild it with vegbake build")
    if acc.get("componentType") != 5126 or acc.get("sparse") or acc.get("type") not in _COMPONENTS:
        _fail(path, f"the {what} accessor is not plain FLOAT data",
              "use the file vegbake build wrote (not one re-encoded by another tool)")
    comps = _COMPONENTS[acc["type"]]
    count = int(acc["count"])
    data = _buffer(path, doc, binary, view.get("buffer", 0))
    start = int(view.get("byteOffset", 0)) + int(acc.get("byteOffset", 0))
    stride = int(view.get("byteStride", 0)) or 4 * comps
    need = start + stride * (count - 1) + 4 * comps if count else start
    if need > len(data):
        _fail(path, f"the {what} accessor runs past its buffer", "rebuild it with vegbake build")
    arr = np.ndarray((count, comps), np.dtype("<f4"), data, start, (stride, 4))
    return np.array(arr, np.float32)


def _material_names(doc, ext, kind):
    names = []
    refs = ext.get("primitives", {})
    for key in (kind, kind + "All"):
        ref = refs.get(key)
        pairs = ref if key.endswith("All") else [ref]
        for pair in pairs or []:
            try:
                prim = doc["meshes"][pair[0]]["primitives"][pair[1]]
                name = doc["materials"][prim["material"]].get("name")
            except (KeyError, IndexError, TypeError):
                continue
            if name and name not in names:
                names.append(name)
    return tuple(names)


def read_wind(path) -> WindData:
    """Read and check the wind of a vegbake file for Blender.

    Raises
    ------
    WindFileError
        With one line naming the file, the problem and the fix.
    """
    path = os.fspath(path)
    doc, binary = _load(path)
    ext = (doc.get("extensions") or {}).get("VEGBAKE_wind")
    if not isinstance(ext, dict):
        _fail(path, "not a vegbake file (no VEGBAKE_wind extension)",
              "build the tree with `vegbake build tree.obj` and pass its .glb")
    if ext.get("windSpace") is not None:
        _fail(path, "its positions were moved by glTF-Transform quantize (windSpace)",
              "pass the file vegbake build wrote, before quantize/optimize")
    noise_info = ext.get("noiseTexture")
    if not isinstance(noise_info, dict) or noise_info.get("values") is None:
        _fail(path, "a --compact file (no float noise, 16-bit rows Blender's importer turns "
              "into 8-bit colours)", "build it again without --compact")
    rows_acc = (ext.get("attributes") or {}).get("rows", "_VEGBAKE_WIND_ROWS")
    for mesh in doc.get("meshes", []):
        for prim in mesh.get("primitives", []):
            a = prim.get("attributes", {}).get(rows_acc)
            if a is not None and doc["accessors"][a].get("componentType") != 5126:
                _fail(path, "its branch rows are 16-bit integers (a --compact file), which "
                      "Blender's importer turns into 8-bit colours", "build it again without --compact")
    try:
        params = dict(ext["parameters"])
        levels = int(ext["levels"])
        rows = int(ext["rows"])
        height = float(ext["height"])
        size = int(noise_info["size"])
        for key in ("windDirection", "amplitude", "speed", "bend", "push", "leafTurn", "gust",
                    "flutter", "flutterSpeed", "gustSpeed", "gustScale", "levelLength"):
            params[key]
    except (KeyError, TypeError, ValueError) as exc:
        _fail(path, f"its VEGBAKE_wind extension lacks {exc}", "rebuild it with vegbake build")
    table = _float_accessor(path, doc, binary, ext.get("branchTable"), "branchTable")
    if table.shape[1] != 4 or len(table) < 4 * rows:
        _fail(path, "its branch table is shorter than its rows", "rebuild it with vegbake build")
    packed = np.ascontiguousarray(table.reshape(-1, 16)[:rows, :4])
    noise = _float_accessor(path, doc, binary, noise_info["values"], "noise")
    if len(noise) != size * size or noise.shape[1] < 3:
        _fail(path, "its noise accessor does not hold size x size texels", "rebuild it with vegbake build")
    return WindData(path=path, params=params, levels=max(1, min(levels, 4)), height=height,
                    packed=packed, noise=np.ascontiguousarray(noise[:, :3]), noise_size=size,
                    leaf_materials=_material_names(doc, ext, "leaves"),
                    bark_materials=_material_names(doc, ext, "bark"), nodes=tuple(n for n in doc.get("nodes") or [] if isinstance(n, dict)))


def base_name(material_name: str) -> str:
    """A Blender material's name without the ``.001`` suffix Blender adds to duplicates."""
    return re.sub(r"\.\d{3}$", "", material_name)
