"""The GLB container (glTF 2.0 §4.4): the 12-byte header, the JSON chunk and the BIN chunk."""

from __future__ import annotations

import json
import struct

from ..errors import InputError
from .gltf_values import FIX as _FIX
from .source import short

__all__ = ["parse_glb"]

_GLB_MAGIC = 0x46546C67
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942


def parse_glb(data: bytes, name: str, stage: str):
    """(json dict, BIN chunk bytes or None) of a GLB container."""
    def bad(msg):
        return InputError(f"not a readable GLB file ({msg})", stage=stage, path=name, fix=_FIX)

    if len(data) < 20:
        raise bad("shorter than the 12-byte header and one chunk")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC:
        raise bad("wrong magic")
    if version != 2:
        raise bad(f"GLB version {version}, vegbake reads version 2")
    if length > len(data):
        raise bad(f"the header says {length} bytes, the file has {len(data)}")
    pos, doc, blob = 12, None, None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        start = pos + 8
        if start + clen > length:
            raise bad(f"chunk at byte {pos} runs past the end of the file")
        chunk = data[start:start + clen]
        if doc is None:
            if ctype != _CHUNK_JSON:
                raise bad("the first chunk is not JSON")
            try:
                doc = json.loads(chunk.decode("utf-8-sig"))
            except RecursionError:
                raise bad("JSON chunk nested too deeply") from None
            except (UnicodeDecodeError, ValueError) as exc:
                raise bad(f"JSON chunk: {short(exc)}") from None
        elif ctype == _CHUNK_BIN and blob is None:
            blob = chunk
        pos = start + ((clen + 3) & ~3)
    if doc is None:
        raise bad("no JSON chunk")
    return doc, blob
