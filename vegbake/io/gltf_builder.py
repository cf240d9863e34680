"""The glTF buffer builder and the constants of vegbake's files (vegbake/io/gltf_write.py
writes with them).

:class:`_Builder` accumulates buffer views (4-byte aligned, in one binary buffer),
accessors, images, textures and samplers; images of the same bytes are written once.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EXTENSION", "LEAF_EXTENSION", "EXTENSION_VERSION", "RECORDS_PER_ROW", "ARRAY_BUFFER",
           "ELEMENT_ARRAY_BUFFER", "FLOAT", "UNSIGNED_BYTE", "SHORT", "UNSIGNED_SHORT",
           "UNSIGNED_INT", "NEAREST", "LINEAR", "LINEAR_MIPMAP_LINEAR", "REPEAT", "CLAMP"]

EXTENSION = "VEGBAKE_wind"
LEAF_EXTENSION = "VEGBAKE_leaf"
EXTENSION_VERSION = 1
#: Most branch records per texture row in the branch texture and table (4 texels each): rows
#: are 1024 texels wide at most, well inside the 2048 that WebGL2 guarantees.
RECORDS_PER_ROW = 256

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
FLOAT = 5126
UNSIGNED_BYTE = 5121
SHORT = 5122
UNSIGNED_SHORT = 5123
UNSIGNED_INT = 5125
NEAREST = 9728
LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987
REPEAT = 10497
CLAMP = 33071
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class _Builder:
    """Accumulates buffer views, accessors, images and textures."""

    def __init__(self):
        self.blob = bytearray()
        self.views, self.accessors, self.images, self.textures, self.samplers = [], [], [], [], []

    def view(self, data, target=None) -> int:
        """A buffer view of ``data`` (bytes, or any C-contiguous buffer: appended without a copy)."""
        data = memoryview(data).cast("B")
        while len(self.blob) % 4:
            self.blob.append(0)
        v = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        self.blob.extend(data)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(self, array, kind, *, target=ARRAY_BUFFER, minmax=False, ctype=FLOAT,
                 normalized=False) -> int:
        """An accessor of ``array``; with ``normalized``, floats in [0, 1] (signed types:
        [-1, 1]) become integer codes."""
        dt = {FLOAT: np.float32, UNSIGNED_BYTE: np.uint8, SHORT: np.int16,
              UNSIGNED_SHORT: np.uint16, UNSIGNED_INT: np.uint32}[ctype]
        if normalized:
            top = np.iinfo(dt).max
            low = -1 if np.iinfo(dt).min < 0 else 0
            a = np.round(np.clip(np.asarray(array, np.float64), low, 1) * top).astype(dt)
        else:
            a = np.ascontiguousarray(array).astype(dt)
        a = np.ascontiguousarray(a)  # the view appends its buffer as it is (C order)
        acc = {"bufferView": self.view(a, target), "componentType": ctype,
               "count": int(len(a)), "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = a.reshape(len(a), -1)
            acc["min"] = [float(x) for x in flat.min(axis=0)]
            acc["max"] = [float(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def sampler(self, mag, minf, wrap, wrap_t=None) -> int:
        s = {"magFilter": mag, "minFilter": minf, "wrapS": wrap,
             "wrapT": wrap if wrap_t is None else wrap_t}
        if s in self.samplers:
            return self.samplers.index(s)
        self.samplers.append(s)
        return len(self.samplers) - 1

    def texture(self, png: bytes, name: str, sampler: int) -> int:
        self.images.append({"name": name, "mimeType": "image/png",
                            "bufferView": self.view(png)})
        self.textures.append({"sampler": sampler, "source": len(self.images) - 1, "name": name})
        return len(self.textures) - 1

    def image_texture(self, data: bytes, mime: str, name: str, sampler: int, *,
                      webp: bool = False) -> int:
        """A texture of encoded image bytes as they are; one image and one texture per
        (content, sampler), however many materials use it."""
        import hashlib

        key = (hashlib.sha256(data).digest(), mime)
        cache = self.__dict__.setdefault("_images_by_content", {})
        if key not in cache:
            self.images.append({"name": name, "mimeType": mime, "bufferView": self.view(data)})
            cache[key] = len(self.images) - 1
        tkey = (cache[key], sampler)
        tcache = self.__dict__.setdefault("_textures_by_image", {})
        if tkey not in tcache:
            tex = {"sampler": sampler, "name": name}
            if webp:
                tex["extensions"] = {"EXT_texture_webp": {"source": cache[key]}}
            else:
                tex["source"] = cache[key]
            self.textures.append(tex)
            tcache[tkey] = len(self.textures) - 1
        return tcache[tkey]
