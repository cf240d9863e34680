"""A conforming glTF 2.0 data reader: container, buffers, accessors, primitives, scene graph.

Shared by the loader (:mod:`vegbake.io.gltf_read`) and the viewer.  It reads what the
glTF 2.0 specification allows for geometry, or refuses with one line:

- GLB (version 2, JSON + BIN chunks) and .gltf with data: URIs or external buffers;
- accessors with any component type, byte stride and offset, ``normalized`` integers
  (spec §3.11 decoding), ``sparse`` substitution (with or without a base bufferView);
- ``KHR_mesh_quantization`` (integer positions, normals, UVs: plain accessor decoding
  plus the node transform, which the loader applies);
- ``EXT_meshopt_compression`` bufferViews, decoded with the ``meshoptimizer`` package
  (ATTRIBUTES/TRIANGLES/INDICES, filters NONE/OCTAHEDRAL/QUATERNION/EXPONENTIAL);
- primitive modes TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN (points and lines are
  reported as such);
- the scene graph: each mesh instance with its world matrix (``matrix`` or TRS), cycles
  refused.

Every index and byte range is bounds checked: a hostile file gives :class:`InputError`
or :class:`InvalidMeshError`, never an ``IndexError`` or a silent read past a buffer.

Example
-------
>>> doc = GltfData.open("tree.glb")                  # doctest: +SKIP
>>> for inst in doc.mesh_instances():                # doctest: +SKIP
...     for prim in doc.json["meshes"][inst.mesh]["primitives"]:
...         pos = doc.accessor(prim["attributes"]["POSITION"], as_float=True)
"""

from __future__ import annotations

import base64
import binascii
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, InvalidMeshError
from .glb import parse_glb as _parse_glb
from .gltf_check import MAX_ACCESSOR_VALUES, GltfShapeError, check_document
from .gltf_values import FIX as _FIX
from .gltf_values import MODES as _MODES
from .gltf_values import (COMPONENT_DTYPES, TYPE_WIDTHS, node_local_matrix,
                          normalized_to_float, triangles_from_mode)
from .source import read_bytes, short

__all__ = ["GltfData", "MeshInstance", "COMPONENT_DTYPES", "TYPE_WIDTHS",
           "GEOMETRY_EXTENSIONS", "MAX_ACCESSOR_VALUES", "triangles_from_mode", "normalized_to_float",
           "node_local_matrix"]

#: Required extensions that change geometry decoding and that this module honours.
GEOMETRY_EXTENSIONS = ("KHR_mesh_quantization", "EXT_meshopt_compression")
_DEEP = "the glTF JSON is nested too deeply to read (thousands of levels; glTF needs a few)"


@dataclass(frozen=True)
class MeshInstance:
    """One use of a mesh in the scene: node index, mesh index, world matrix (4, 4)."""

    node: int
    mesh: int
    matrix: np.ndarray
    name: str


class GltfData:
    """A parsed glTF file: its JSON and bounds-checked access to its binary data.

    Parameters
    ----------
    document : dict
        The glTF JSON.
    glb_bin : bytes or None
        The GLB BIN chunk.
    base : Path or None
        Directory external URIs are relative to (``None``: external URIs are refused).
    name : str
        File name for error messages.
    stage : str
        Stage name for error messages.
    allow_outside : bool, optional
        Read external buffers outside ``base`` (``--allow-outside-resources``; otherwise
        refused, :func:`vegbake.io.resources.resolve_resource`); ``None``: as the loader set
        it (:func:`vegbake.io.resources.allowing_outside`), else refused.
    """

    def __init__(self, document: dict, glb_bin: bytes | None = None, base: Path | None = None,
                 name: str = "", stage: str = "load", allow_outside: bool | None = None):
        if not isinstance(document, dict):
            raise InputError("the glTF JSON is not an object", stage=stage, path=name, fix=_FIX)
        try:
            check_document(document)  # every property's schema type, before anything reads it
        except GltfShapeError as exc:
            raise InvalidMeshError(str(exc), stage=stage, path=name, fix=_FIX) from None
        self.json = document
        self.bin = glb_bin
        self.base = base
        self.name = name
        self.stage = stage
        self.allow_outside = allow_outside
        self._buffers: dict = {}
        self._views: dict = {}

    # ------------------------------------------------------------------ container

    @classmethod
    def open(cls, path, stage: str = "load", allow_outside: bool | None = None) -> "GltfData":
        """Read a ``.glb`` or ``.gltf`` file (the container is told by its first bytes)."""
        path = Path(path)
        data = read_bytes(path, stage=stage)
        return cls.from_bytes(data, base=path.parent, name=str(path), stage=stage,
                              allow_outside=allow_outside)

    @classmethod
    def from_bytes(cls, data: bytes, base: Path | None = None, name: str = "",
                   stage: str = "load", allow_outside: bool | None = None) -> "GltfData":
        """Parse GLB or glTF JSON bytes."""
        if data[:4] == b"glTF":
            doc, blob = _parse_glb(data, name, stage)
        else:
            try:
                text = data.decode("utf-8-sig")
                doc = json.loads(text)
            except RecursionError:
                raise InputError("not a readable glTF file (its JSON is nested too deeply)",
                                 stage=stage, path=name, fix=_FIX) from None
            except (UnicodeDecodeError, ValueError) as exc:
                raise InputError(f"not a readable glTF file (not GLB, and not JSON: {short(exc)})",
                                 stage=stage, path=name, fix=_FIX) from None
            except RecursionError:
                raise InputError(_DEEP, stage=stage, path=name, fix=_FIX) from None
            blob = None
        asset = doc.get("asset") if isinstance(doc, dict) else None
        version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
        if isinstance(doc, dict) and not version.startswith("2"):
            raise InputError(f"glTF version {version or '(missing)'!r} is not supported "
                             "(vegbake reads glTF 2.0)", stage=stage, path=name,
                             fix="export as glTF 2.0")
        return cls(doc, blob, base, name, stage, allow_outside)

    def _bad(self, message: str) -> InvalidMeshError:
        return InvalidMeshError(message, stage=self.stage, path=self.name, fix=_FIX)

    def _list(self, key: str) -> list:
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise self._bad(f"'{key}' must be an array")
        return value

    def item(self, key: str, index, what: str | None = None) -> dict:
        """``json[key][index]`` with its index and type checked."""
        items = self._list(key)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            raise self._bad(f"{what or key} index {index!r} is out of range "
                            f"(the file has {len(items)} {key})")
        value = items[index]
        if not isinstance(value, dict):
            raise self._bad(f"{key}[{index}] is not an object")
        return value

    def required_extensions(self) -> list:
        req = self.json.get("extensionsRequired", [])
        return [str(e) for e in req] if isinstance(req, list) else []

    def refuse_required(self, honoured) -> None:
        """One-line :class:`InputError` if ``extensionsRequired`` names one not in ``honoured``.

        ``honoured`` holds names, or prefixes ending in ``*`` (``"KHR_materials_*"``).
        """
        def ok(ext):
            return any(ext == h or (h.endswith("*") and ext.startswith(h[:-1])) for h in honoured)

        bad = [e for e in self.required_extensions() if not ok(e)]
        if bad:
            raise InputError(f"requires glTF extension{'s' if len(bad) > 1 else ''} "
                             f"{', '.join(bad)}, which vegbake cannot read", stage=self.stage,
                             path=self.name, fix="export without "
                             f"{'them' if len(bad) > 1 else 'it'} (vegbake reads "
                             f"{', '.join(GEOMETRY_EXTENSIONS)})")

    # ------------------------------------------------------------------ bytes

    def buffer(self, index: int) -> bytes:
        """The bytes of buffer ``index`` (GLB chunk, data: URI or external file)."""
        if index in self._buffers:
            return self._buffers[index]
        buf = self.item("buffers", index, "buffer")
        uri = buf.get("uri")
        length = buf.get("byteLength")
        if isinstance(length, bool) or not isinstance(length, int) or length < 0:
            raise self._bad(f"buffer {index} has no valid byteLength")
        if uri is None:
            if (buf.get("extensions") or {}).get("EXT_meshopt_compression", {}).get("fallback"):
                data = b""  # placeholder of a meshopt file: only compressed views point here
                length = 0
            elif index != 0 or self.bin is None:
                raise self._bad(f"buffer {index} has no uri and there is no GLB BIN chunk")
            else:
                data = self.bin
        elif not isinstance(uri, str):
            raise self._bad(f"buffer {index} uri is not a string")
        elif uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            if not head.endswith(";base64"):
                raise self._bad(f"buffer {index} data: URI is not base64")
            try:
                data = base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError):
                raise self._bad(f"buffer {index} data: URI is not valid base64") from None
        else:
            if self.base is None:
                raise self._bad(f"buffer {index} points at an external file {uri!r}")
            from .resources import ALLOW_FLAG, resolve_resource

            target = resolve_resource(uri, base=self.base, root=self.base, referrer=self.name,
                                      what=f"buffer {index}", percent=True,
                                      allow_outside=self.allow_outside, stage=self.stage,
                                      # only build/batch/stale have the option
                                      flag=ALLOW_FLAG if self.stage == "load" else None)
            if target is None:
                raise self._bad(f"buffer {index} uri {uri[:80]!r} is not a local file")
            data = read_bytes(target, stage=self.stage)
        if len(data) < length:
            raise self._bad(f"buffer {index} holds {len(data)} bytes, its byteLength says "
                            f"{length}")
        self._buffers[index] = data
        return data

    def _range(self, data: bytes, offset, length, what: str) -> bytes:
        for v, label in ((offset, "byteOffset"), (length, "byteLength")):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise self._bad(f"{what} {label} {v!r} is invalid")
        if offset + length > len(data):
            raise self._bad(f"{what} reads bytes {offset}..{offset + length} of a "
                            f"{len(data)}-byte buffer")
        return data[offset:offset + length]

    def view(self, index: int) -> bytes:
        """The bytes of bufferView ``index``; ``EXT_meshopt_compression`` views are decoded."""
        if index in self._views:
            return self._views[index]
        bv = self.item("bufferViews", index, "bufferView")
        ext = (bv.get("extensions") or {}).get("EXT_meshopt_compression")
        if ext is not None:
            data = self._meshopt_view(index, bv, ext)
        else:
            data = self._range(self.buffer(bv.get("buffer")), bv.get("byteOffset", 0),
                               bv.get("byteLength"), f"bufferView {index}")
        self._views[index] = data
        return data

    def _meshopt_view(self, index: int, bv: dict, ext: dict) -> bytes:
        from .meshopt import MeshoptError, check_meshopt_view, decode_meshopt_view

        try:
            check_meshopt_view(bv, ext)  # before reading anything: the rules of the extension
        except MeshoptError as exc:
            raise self._bad(f"bufferView {index} EXT_meshopt_compression: {exc}") from None
        src = self._range(self.buffer(ext.get("buffer")), ext.get("byteOffset", 0),
                          ext.get("byteLength"), f"bufferView {index} (meshopt)")
        try:
            return decode_meshopt_view(bv, ext, src)
        except ImportError:  # pragma: no cover - declared dependency
            raise InputError("uses EXT_meshopt_compression and the meshoptimizer package is "
                             "not installed", stage=self.stage, path=self.name,
                             fix="pip install meshoptimizer") from None
        except MeshoptError as exc:
            raise self._bad(f"bufferView {index} EXT_meshopt_compression: {exc}") from None

    # ------------------------------------------------------------------ accessors

    def accessor(self, index: int, *, as_float: bool = False) -> np.ndarray:
        """(count, width) values of accessor ``index``, sparse substitution applied.

        Parameters
        ----------
        as_float : bool
            Return float64, decoding ``normalized`` integers to [0, 1] / [-1, 1]
            (otherwise the stored dtype).
        """
        acc = self.item("accessors", index, "accessor")
        ctype, atype, count = acc.get("componentType"), acc.get("type"), acc.get("count")
        if ctype not in COMPONENT_DTYPES or atype not in TYPE_WIDTHS:
            raise self._bad(f"accessor {index} has componentType {ctype!r} / type {atype!r}, "
                            "which glTF 2.0 does not define")
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise self._bad(f"accessor {index} count {count!r} is invalid")
        dtype, width = COMPONENT_DTYPES[ctype], TYPE_WIDTHS[atype]
        if count * width > MAX_ACCESSOR_VALUES:
            raise self._bad(f"accessor {index} holds {count * width:,} values, more than the "
                            f"{MAX_ACCESSOR_VALUES:,} vegbake reads from one accessor")
        elem = dtype.itemsize * width
        if acc.get("bufferView") is None:
            arr = np.zeros((count, width), dtype)
        else:
            bv_index = acc["bufferView"]
            data = self.view(bv_index)
            bv = self.item("bufferViews", bv_index, "bufferView")
            meshopt = (bv.get("extensions") or {}).get("EXT_meshopt_compression")
            stride = (meshopt or bv).get("byteStride") or elem
            offset = acc.get("byteOffset", 0)
            if isinstance(stride, bool) or not isinstance(stride, int) or stride < elem:
                raise self._bad(f"accessor {index}: byteStride {stride!r} is smaller than "
                                f"one element ({elem} bytes)")
            if isinstance(offset, bool) or not isinstance(offset, int) or offset < 0:
                raise self._bad(f"accessor {index} byteOffset {offset!r} is invalid")
            need = offset + (stride * (count - 1) + elem if count else 0)
            if need > len(data):
                raise self._bad(f"accessor {index} needs {need} bytes, its bufferView "
                                f"{bv_index} holds {len(data)}")
            if count == 0:
                arr = np.zeros((0, width), dtype)
            else:
                raw = np.frombuffer(data, np.uint8, count=need - offset, offset=offset)
                rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem),
                                                       strides=(stride, 1))
                arr = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
        sparse = acc.get("sparse")
        if sparse is not None:
            arr = self._apply_sparse(index, arr, sparse, dtype, width)
        if as_float:
            if acc.get("normalized") and dtype.kind in "iu":
                return normalized_to_float(arr)
            return arr.astype(np.float64)
        return arr

    def _apply_sparse(self, index, arr, sparse, dtype, width):
        if not isinstance(sparse, dict):
            raise self._bad(f"accessor {index} sparse is not an object")
        n = sparse.get("count")
        if isinstance(n, bool) or not isinstance(n, int) or not 0 < n <= len(arr):
            raise self._bad(f"accessor {index} sparse count {n!r} must be 1..{len(arr)}")
        ind, val = sparse.get("indices") or {}, sparse.get("values") or {}
        ictype = ind.get("componentType")
        if ictype not in (5121, 5123, 5125):
            raise self._bad(f"accessor {index} sparse indices componentType {ictype!r} is "
                            "invalid")
        idt = COMPONENT_DTYPES[ictype]
        idx = self._sparse_block(index, ind, idt, 1, n, "indices").reshape(-1).astype(np.int64)
        values = self._sparse_block(index, val, dtype, width, n, "values")
        if len(idx) and (idx.max() >= len(arr)):
            raise self._bad(f"accessor {index} sparse index {int(idx.max())} is out of range "
                            f"({len(arr)} elements)")
        if np.any(np.diff(idx) <= 0):
            raise self._bad(f"accessor {index} sparse indices are not strictly increasing")
        out = np.array(arr, copy=True)
        out[idx] = values
        return out

    def _sparse_block(self, index, info, dtype, width, n, what):
        bv_index = info.get("bufferView")
        offset = info.get("byteOffset", 0)
        data = self.view(bv_index)
        size = dtype.itemsize * width * n
        if isinstance(offset, bool) or not isinstance(offset, int) or offset < 0 \
                or offset + size > len(data):
            raise self._bad(f"accessor {index} sparse {what} need {size} bytes at offset "
                            f"{offset!r}, bufferView {bv_index} holds {len(data)}")
        return np.frombuffer(data, dtype, count=width * n, offset=offset).reshape(n, width)

    def indices(self, primitive: dict, n_vertices: int) -> np.ndarray:
        """(m,) int64 index list of a primitive (``0..n-1`` without ``indices``), range checked."""
        if primitive.get("indices") is None:
            return np.arange(n_vertices, dtype=np.int64)
        idx = self.accessor(primitive["indices"])
        if idx.shape[1] != 1 or idx.dtype.kind != "u":
            raise self._bad(f"accessor {primitive['indices']} used as indices must be an "
                            "unsigned integer SCALAR")
        idx = idx.reshape(-1).astype(np.int64)
        if len(idx) and idx.max() >= n_vertices:
            bad = int(np.count_nonzero(idx >= n_vertices))
            raise self._bad(f"{bad} of {len(idx)} indices are out of range "
                            f"({n_vertices} vertices)")
        return idx

    @staticmethod
    def mode_name(mode) -> str:
        return _MODES.get(mode, repr(mode))

    # ------------------------------------------------------------------ scene graph

    def mesh_instances(self) -> list[MeshInstance]:
        """Every mesh use in the default scene (or all root nodes), with its world matrix.

        Without ``scenes``, every node that is no other node's child is a root.  Node
        cycles and a node with two parents are refused.
        """
        nodes = self._list("nodes")
        parent = {}
        for i, node in enumerate(nodes):
            if not isinstance(node, dict):
                raise self._bad(f"nodes[{i}] is not an object")
            for c in node.get("children", []) or []:
                self.item("nodes", c, f"node {i} child")
                if c in parent or c == i:
                    raise self._bad(f"node {c} has two parents or is its own child (the node "
                                    "graph must be a forest)")
                parent[c] = i
        scenes = self._list("scenes")
        if scenes:
            s = self.json.get("scene", 0)
            scene = self.item("scenes", s, "scene")
            roots = scene.get("nodes", []) or []
        else:
            roots = [i for i in range(len(nodes)) if i not in parent]
        out = []
        seen = set()
        stack = [(r, np.eye(4)) for r in reversed(roots)]
        while stack:
            i, above = stack.pop()
            node = self.item("nodes", i, "scene node")
            if i in seen:
                raise self._bad(f"node {i} is reached twice (a cycle in the node graph)")
            seen.add(i)
            world = above @ node_local_matrix(node, self.name)
            if node.get("mesh") is not None:
                m = node["mesh"]
                self.item("meshes", m, f"node {i} mesh")
                name = node.get("name") or self.json["meshes"][m].get("name") or f"node{i}"
                out.append(MeshInstance(i, m, world, str(name)))
            for c in reversed(node.get("children", []) or []):
                stack.append((c, world))
        return out
