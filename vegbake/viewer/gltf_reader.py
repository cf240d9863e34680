"""The viewer's glTF reader: the document through the conforming reader
(:mod:`vegbake.io.gltf_data`), accessors as float arrays, embedded and external images."""

from __future__ import annotations

import base64
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.gltf_data import GEOMETRY_EXTENSIONS, GltfData, normalized_to_float

__all__ = ["decode_image"]


def decode_image(data: bytes, mime: str = "") -> np.ndarray:
    """PNG/JPEG bytes to (h, w, c) float32 in [0, 1] (16-bit kept at full precision)."""
    if "webp" in mime or (data[:4] == b"RIFF" and data[8:12] == b"WEBP"):
        from ..io.textures import _decode_pil  # OpenImageIO may be built without WebP

        return _decode_pil(data)
    suffix = ".jpg" if "jpeg" in mime or data[:2] == b"\xff\xd8" else ".png"
    import OpenImageIO as oiio

    fd, tmp = tempfile.mkstemp(suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # PNG alpha is unassociated, and glTF means it so: without this OIIO premultiplies
        # (the leaves' translucency texture carries a transmission factor in its alpha)
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)
        inp = oiio.ImageInput.open(tmp, config)
        if inp is None:
            raise InputError(f"cannot decode an embedded image ({oiio.geterror()})",
                             stage="viewer", fix="re-export the file")
        try:
            spec = inp.spec()
            fmt = spec.format
            pixels = inp.read_image(0, 0, 0, spec.nchannels, "uint16" if fmt.size() > 1 else "uint8")
        finally:
            inp.close()
        scale = 65535.0 if pixels.dtype == np.uint16 else 255.0
        return pixels.astype(np.float32).reshape(spec.height, spec.width, spec.nchannels) / scale
    finally:
        os.unlink(tmp)


class _Reader:
    def __init__(self, path: Path):
        import pygltflib

        self.path = path
        # bytes through the conforming reader (vegbake/io/gltf_data.py): the document's shape
        # (schema types, indices in range), sparse accessors, KHR_mesh_quantization,
        # EXT_meshopt_compression, bounds checks, one-line errors; first, so that pygltflib
        # below only ever sees a well-formed document
        self.data = GltfData.open(path, stage="viewer")
        from ..io.gltf_scene import scene_features

        unmodelled = scene_features(self.data)
        if unmodelled:  # the viewer draws each mesh once, at rest: it would draw these wrong
            raise InputError(f"uses {', '.join(unmodelled)}, which the viewer does not draw",
                             stage="viewer", path=str(path),
                             fix="build it with `vegbake build` (which applies them) and view "
                             "the result")
        try:
            if path.suffix.lower() == ".glb":
                self.g = pygltflib.GLTF2().load_binary(str(path))
            else:
                self.g = pygltflib.GLTF2().load(str(path))
        except FileNotFoundError:
            raise InputError("file not found", stage="viewer", path=str(path),
                             fix="check the path (run `vegbake build` first)") from None
        except Exception as exc:
            raise InputError(f"not a readable glTF ({exc})", stage="viewer", path=str(path),
                             fix="pass a .glb written by `vegbake build`") from None
        self.data.refuse_required(GEOMETRY_EXTENSIONS + ("KHR_materials_*", "KHR_texture_transform",
                                                         "EXT_texture_webp",
                                                         "VEGBAKE_*"))

    def view_bytes(self, index: int) -> bytes:
        return self.data.view(index)

    def accessor(self, index: int) -> np.ndarray:
        """Accessor values through the conforming reader (sparse, meshopt, normalized).

        Normalized integers come back as float32 in [0, 1] / [-1, 1]; other integers keep
        their dtype (rows: 65535 means "none" in UNSIGNED_SHORT)."""
        arr = self.data.accessor(index)
        if self.data.json["accessors"][index].get("normalized") and arr.dtype.kind in "iu":
            return normalized_to_float(arr).astype(np.float32)
        return arr

    def image(self, texture_index) -> np.ndarray | None:
        if texture_index is None or self.g.textures is None or texture_index >= len(self.g.textures):
            return None
        tex = self.g.textures[texture_index]
        source = tex.source
        if source is None:  # EXT_texture_webp (vegbake keeps a WebP input as it is)
            source = ((tex.extensions or {}).get("EXT_texture_webp") or {}).get("source")
        if source is None:
            return None
        img = self.g.images[source]
        if img.bufferView is not None:
            data = self.view_bytes(img.bufferView)
        elif img.uri and img.uri.startswith("data:"):
            data = base64.b64decode(img.uri.split(",", 1)[1])
        elif img.uri:
            from ..io.resources import resolve_resource
            from ..io.source import read_bytes

            target = resolve_resource(img.uri, base=self.path.parent, root=self.path.parent,
                                      referrer=self.path, what=f"image {tex.source}",
                                      percent=True, stage="viewer", flag=None)
            if target is None:  # a remote URI: not fetched
                return None
            data = read_bytes(target, stage="viewer")
        else:
            return None
        return decode_image(data, img.mimeType or "")
