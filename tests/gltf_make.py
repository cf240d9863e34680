"""A tiny glTF 2.0 writer for tests: any accessor encoding, sparse, meshopt, node graphs.

Written independently of vegbake's exporter so the reader is tested against files built
from the specification's rules, not against its own writer.
"""

from __future__ import annotations

import json
import struct

import numpy as np

CTYPE = {np.dtype("i1"): 5120, np.dtype("u1"): 5121, np.dtype("i2"): 5122,
         np.dtype("u2"): 5123, np.dtype("u4"): 5125, np.dtype("f4"): 5126}
TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class Doc:
    """Accumulates a glTF document and its one binary buffer."""

    def __init__(self):
        self.json = {"asset": {"version": "2.0"}, "buffers": [], "bufferViews": [],
                     "accessors": [], "meshes": [], "nodes": [], "materials": [],
                     "scenes": [{"nodes": []}], "scene": 0}
        self.bin = bytearray()

    def _align(self, n=4):
        while len(self.bin) % n:
            self.bin += b"\0"

    def view(self, data: bytes, stride=None) -> int:
        self._align()
        bv = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data)}
        if stride:
            bv["byteStride"] = stride
        self.bin += data
        self.json["bufferViews"].append(bv)
        return len(self.json["bufferViews"]) - 1

    def accessor(self, arr, *, normalized=False, stride=None, minmax=False, view=True) -> int:
        arr = np.asarray(arr)
        arr2 = arr.reshape(len(arr), -1)
        width = arr2.shape[1]
        acc = {"componentType": CTYPE[arr.dtype], "count": len(arr2), "type": TYPE[width]}
        if view:
            if stride:
                elem = arr.dtype.itemsize * width
                rows = np.zeros((len(arr2), stride), np.uint8)
                rows[:, :elem] = np.frombuffer(np.ascontiguousarray(arr2).tobytes(),
                                               np.uint8).reshape(len(arr2), elem)
                acc["bufferView"] = self.view(rows.tobytes(), stride)
            else:
                acc["bufferView"] = self.view(np.ascontiguousarray(arr2).tobytes())
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = [float(x) for x in arr2.min(axis=0)]
            acc["max"] = [float(x) for x in arr2.max(axis=0)]
        self.json["accessors"].append(acc)
        return len(self.json["accessors"]) - 1

    def sparse(self, base, indices, values) -> int:
        """Accessor of ``base`` (or zeros with ``base`` as a shape) with sparse ``values``."""
        values = np.asarray(values)
        if isinstance(base, tuple):
            n, width = base
            a = self.accessor(np.zeros((n, width), values.dtype), view=False)
        else:
            a = self.accessor(base)
        acc = self.json["accessors"][a]
        acc["sparse"] = {
            "count": len(indices),
            "indices": {"bufferView": self.view(np.asarray(indices, np.uint16).tobytes()),
                        "componentType": 5123},
            "values": {"bufferView": self.view(np.ascontiguousarray(values).tobytes())}}
        return a

    def meshopt_view(self, data: bytes, count: int, stride: int, mode: str) -> int:
        """A bufferView whose bytes are EXT_meshopt_compression ``data`` (in buffer 0), its
        uncompressed home the fallback buffer 1 (no data, as gltfpack writes it)."""
        self._align()
        ext = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data),
               "byteStride": stride, "count": count, "mode": mode}
        self.bin += data
        bv = {"buffer": 1, "byteLength": count * stride,
              "extensions": {"EXT_meshopt_compression": ext}}
        if mode == "ATTRIBUTES":
            bv["byteStride"] = stride
        self.json["bufferViews"].append(bv)
        self.fallback = True
        return len(self.json["bufferViews"]) - 1

    def material(self, name) -> int:
        self.json["materials"].append({"name": name})
        return len(self.json["materials"]) - 1

    def mesh(self, name, prims) -> int:
        self.json["meshes"].append({"name": name, "primitives": prims})
        return len(self.json["meshes"]) - 1

    def node(self, name=None, mesh=None, children=None, root=True, **trs) -> int:
        node = {k: v for k, v in trs.items()}
        if name is not None:
            node["name"] = name
        if mesh is not None:
            node["mesh"] = mesh
        if children:
            node["children"] = children
        self.json["nodes"].append(node)
        i = len(self.json["nodes"]) - 1
        if root:
            self.json["scenes"][0]["nodes"].append(i)
        return i

    def require(self, *ext):
        self.json.setdefault("extensionsUsed", []).extend(ext)
        self.json.setdefault("extensionsRequired", []).extend(ext)

    def glb(self) -> bytes:
        self._align()
        self.json["buffers"] = [{"byteLength": len(self.bin)}] if self.bin else []
        if getattr(self, "fallback", False):
            self.json["buffers"].append({"byteLength": 1 << 20, "extensions": {
                "EXT_meshopt_compression": {"fallback": True}}})
        js = json.dumps(self.json).encode()
        js += b" " * (-len(js) % 4)
        out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + (8 + len(self.bin) if self.bin else 0))
        out += struct.pack("<II", len(js), 0x4E4F534A) + js
        if self.bin:
            out += struct.pack("<II", len(self.bin), 0x004E4942) + bytes(self.bin)
        return out


def box(size=(1.0, 1.0, 1.0), centre=(0.0, 0.0, 0.0)):
    """(8, 3) float32 corners and (12, 3) uint16 outward triangles of a box."""
    s = np.asarray(size, np.float64) / 2
    c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
    v = (c * s + centre).astype(np.float32)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.uint16)
    return v, f
