"""Image input through OpenImageIO and a deterministic PNG encoder for glTF textures.

Reading: PNG, TIFF, EXR (anything OpenImageIO opens).  Integer images (8/16 bit)
come back as float32 in [0, 1]; float images (EXR, float TIFF) come back raw.
Values are returned as stored: no transfer function is applied (an sRGB albedo
stays sRGB-encoded).

Writing: :func:`encode_png` builds the PNG bytes itself (zlib, one ``Up`` filter
per row, no timestamps or text chunks) so the same array always gives the same
bytes, whatever the OpenImageIO version; the result can be written to a file or
embedded in a glTF buffer.  Inside :func:`png_cache` (the export of a build) the
bytes of large images are kept in the content-addressed bake cache under the sha256 of the
array: a forest's trees share the procedural leaf and bark textures, so the second tree
reads their PNG bytes back instead of compressing them again (the same bytes).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import ExportError, InputError

__all__ = ["read_image", "image_is_float", "encode_png", "quantize", "oiio_png_bytes", "png_cache",
           "PNG_KIND", "PNG_CACHE_MIN_BYTES"]

#: Cache folder of encoded PNGs (:func:`png_cache`); bump when the entry layout changes.
PNG_KIND = "png-v1"

#: Images smaller than this (array bytes) are encoded every time: their compression costs
#: less than a cache entry's read.
PNG_CACHE_MIN_BYTES = 1 << 18

_PNG_CACHE: contextvars.ContextVar = contextvars.ContextVar("vegbake_png_cache", default=None)


@contextlib.contextmanager
def png_cache(cache):
    """Within this block :func:`encode_png` keeps and reuses the bytes of large images in
    ``cache`` (a :class:`vegbake.cache.Cache`; None: no caching)."""
    token = _PNG_CACHE.set(cache)
    try:
        yield
    finally:
        _PNG_CACHE.reset(token)

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}     # channels -> PNG colour type


def _open(path, stage):
    import OpenImageIO as oiio

    p = Path(path)
    if not p.exists() and not p.is_symlink():
        raise InputError("image file not found", stage=stage, path=str(p),
                         fix="check the path (PNG, TIFF or EXR)")
    from .source import check_regular_file

    check_regular_file(p, stage, fix="pass a PNG, TIFF or EXR file")  # FIFO, device, loop
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)     # keep alpha and colour as stored
    inp = oiio.ImageInput.open(str(p), config)
    if inp is None:
        err = " ".join((oiio.geterror() or "unknown format").split())
        raise InputError(f"cannot read image ({err})", stage=stage, path=str(p),
                         fix="pass a PNG, TIFF or EXR file")
    return inp


def image_is_float(path, *, stage: str = "leaf") -> bool:
    """Whether the file stores floating-point pixels (its values are raw, not [0, 1]).

    Parameters
    ----------
    path : str or Path
    stage : str, optional

    Returns
    -------
    bool
    """
    import OpenImageIO as oiio

    inp = _open(path, stage)
    try:
        base = inp.spec().format.basetype
        return base in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
    finally:
        inp.close()


def read_image(path, *, stage: str = "leaf", channels=None):
    """Read an image as float32 ``(H, W, C)`` (see :func:`_read_image`); what libpng and other
    C libraries print on fd 2 ("iCCP: known incorrect sRGB profile") is kept off stderr."""
    from ..quiet import quiet_c_stderr

    with quiet_c_stderr():
        return _read_image(path, stage=stage, channels=channels)


def _read_image(path, *, stage: str = "leaf", channels=None):
    """Read an image as float32 ``(H, W, C)``.

    Parameters
    ----------
    path : str or Path
    stage : str, optional
        Stage name for errors.
    channels : int, optional
        Required channel count: grey is repeated to 3, a missing alpha becomes 1,
        extra channels are dropped; fewer than needed is an :class:`InputError`.

    Returns
    -------
    (H, W, C) float32
        Integer formats scaled to [0, 1]; float formats raw.
    """
    import OpenImageIO as oiio

    inp = _open(path, stage)
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        if data is None:
            err = " ".join((inp.geterror() or "read failed").split())
            raise InputError(f"cannot decode image ({err})", stage=stage, path=str(path),
                             fix="re-export the image as PNG, TIFF or EXR")
    finally:
        inp.close()
    img = np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if not np.all(np.isfinite(img)):
        raise InputError("image has NaN or infinite pixels", stage=stage, path=str(path),
                         fix="fill the holes before baking")
    if channels is None:
        return img
    c = img.shape[-1]
    if c == channels:
        return img
    if channels in (3, 4) and c in (1, 2):
        grey = np.repeat(img[..., :1], 3, axis=-1)
        if channels == 4:
            alpha = img[..., 1:2] if c == 2 else np.ones_like(img[..., :1])
            return np.concatenate([grey, alpha], axis=-1)
        return grey
    if channels == 4 and c == 3:
        return np.concatenate([img, np.ones_like(img[..., :1])], axis=-1)
    if c > channels:
        return np.ascontiguousarray(img[..., :channels])
    raise InputError(f"expected {channels} channels, found {c}", stage=stage, path=str(path),
                     fix=f"pass an image with {channels} channels")


def quantize(image, bits: int = 8):
    """Round values in [0, 1] to ``bits``-bit codes (uint8 or big-endian-ready uint16).

    Parameters
    ----------
    image : (...) float
    bits : int
        8 or 16.

    Returns
    -------
    (...) uint8 or uint16
    """
    if bits not in (8, 16):
        raise ExportError(f"PNG bit depth must be 8 or 16, got {bits}", stage="export")
    top = (1 << bits) - 1
    x = np.asarray(image, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ExportError("image has NaN or infinite values", stage="export",
                          fix="check the bake inputs")
    q = np.floor(np.clip(x, 0.0, 1.0) * top + 0.5)
    return q.astype(np.uint8 if bits == 8 else np.uint16)


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def encode_png(image, bits: int = 8, *, level: int = 6) -> bytes:
    """Encode an image with values in [0, 1] as PNG bytes (deterministic).

    Parameters
    ----------
    image : (H, W) or (H, W, C) float, uint8 or uint16, C in 1..4
        Float values are clipped to [0, 1] and rounded to ``bits``; no transfer
        function is applied (pass sRGB-encoded values for colour textures).  Integer
        codes (uint8 or uint16) are written as they are, at their own bit depth.
    bits : int, optional
        8 or 16 (ignored for integer input).
    level : int, optional
        zlib compression level.

    Returns
    -------
    bytes
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[-1] not in _COLOR_TYPES or a.shape[0] < 1 or a.shape[1] < 1:
        raise ExportError(f"cannot encode an image of shape {np.shape(image)} as PNG", stage="export",
                          fix="pass (H, W) or (H, W, C) with 1-4 channels")
    cache = _PNG_CACHE.get()
    if cache is not None and a.nbytes >= PNG_CACHE_MIN_BYTES:
        c_arr = np.ascontiguousarray(a)
        digest = hashlib.sha256(memoryview(c_arr).cast("B")).hexdigest()
        parts = {"sha256": digest, "dtype": c_arr.dtype.str, "shape": list(c_arr.shape), "bits": int(bits),
                 "level": int(level), "zlib": zlib.ZLIB_VERSION}
        hit = cache.get(PNG_KIND, parts)
        if hit is not None and "png" in hit[1]:
            return hit[1]["png"].tobytes()
        png = _encode_png(c_arr, bits, level)
        cache.put(PNG_KIND, parts, {}, {"png": np.frombuffer(png, np.uint8)})
        return png
    return _encode_png(a, bits, level)


def _encode_png(a: np.ndarray, bits: int, level: int) -> bytes:
    """:func:`encode_png` of an (H, W, C) array, no cache."""
    h, w, c = a.shape
    if a.dtype in (np.uint8, np.uint16):
        q, bits = a, 8 if a.dtype == np.uint8 else 16
    else:
        q = quantize(a, bits)
    raw = (q.astype(">u2") if bits == 16 else q).reshape(h, -1).view(np.uint8)
    raw = raw.reshape(h, -1)
    up = raw.copy()
    up[1:] = raw[1:] - raw[:-1]                       # PNG filter 2 (Up), bytewise mod 256
    rows = np.concatenate([np.full((h, 1), 2, np.uint8), up], axis=1)
    rows[0, 0] = 0                                   # first row: no filter
    rows[0, 1:] = raw[0]
    ihdr = struct.pack(">IIBBBBB", w, h, bits, _COLOR_TYPES[c], 0, 0, 0)
    return (_PNG_SIGNATURE + _chunk(b"IHDR", ihdr)
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))


def oiio_png_bytes(image) -> bytes:
    """PNG bytes of an 8-bit (H, W, C) image written by OpenImageIO (screenshots, id maps).

    OpenImageIO writes files, so the image goes through a private temporary file; the
    caller writes the bytes atomically where they belong.
    """
    import os
    import tempfile

    import OpenImageIO as oiio

    a = np.ascontiguousarray(np.asarray(image))
    if a.ndim == 2:
        a = a[..., None]
    if a.dtype != np.uint8:
        a = quantize(np.asarray(a, np.float64), 8)
    h, w, c = a.shape
    fd, tmp = tempfile.mkstemp(suffix=".png", prefix="vegbake-")
    os.close(fd)
    try:
        out = oiio.ImageOutput.create(tmp)
        spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
        from .. import __version__

        spec.attribute("Software", f"vegbake {__version__}")  # lets vegbake replace its own
        if out is None or not out.open(tmp, spec):
            raise ExportError(f"OpenImageIO cannot write PNG ({oiio.geterror()})", stage="view",
                              fix="check the OpenImageIO install (PNG support)")
        ok = out.write_image(a)
        out.close()
        if not ok:
            raise ExportError(f"OpenImageIO failed to write PNG ({oiio.geterror()})",
                              stage="view", fix="check the OpenImageIO install")
        with open(tmp, "rb") as fh:
            return fh.read()
    finally:
        os.unlink(tmp)
