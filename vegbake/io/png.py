"""A minimal, deterministic PNG encoder (8/16-bit, 1-4 channels) for glTF images.

No timestamps or software chunks are written, so the same array always gives the
same bytes (the build's byte-identical-output promise).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["png_bytes"]

_COLOR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))


def png_bytes(image: np.ndarray) -> bytes:
    """Encode an integer image as PNG.

    Parameters
    ----------
    image : (h, w) or (h, w, c) uint8 or uint16
        ``c`` in 1..4 (grey, grey+alpha, RGB, RGBA).

    Returns
    -------
    bytes
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None]
    if a.dtype not in (np.uint8, np.uint16) or a.shape[2] not in _COLOR_TYPE:
        raise ValueError(f"png_bytes needs (h, w, 1..4) uint8/uint16, got {a.shape} {a.dtype}")
    h, w, c = a.shape
    bits = 8 if a.dtype == np.uint8 else 16
    raw = a.astype(">u2") if bits == 16 else a
    rows = raw.reshape(h, -1).view(np.uint8).reshape(h, -1)
    data = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()
    ihdr = struct.pack(">IIBBBBB", w, h, bits, _COLOR_TYPE[c], 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr)
            + _chunk(b"IDAT", zlib.compress(data, 9)) + _chunk(b"IEND", b""))
