"""``EXT_meshopt_compression`` bufferViews: validate against the extension's rules, then decode.

The C decoder (meshoptimizer's ``meshopt_decode*``) asserts on what the extension forbids
(a QUATERNION filter with ``byteStride`` 4 writes past its buffer and aborts the process),
so every rule of the extension's "For the extension object to be valid" list is checked
here first, and a file that breaks one is refused with one line naming the bufferView:

- ``mode`` is ATTRIBUTES, TRIANGLES or INDICES; ``filter`` NONE, OCTAHEDRAL, QUATERNION or
  EXPONENTIAL;
- the parent bufferView's ``byteStride`` (when given) equals the extension's, and its
  ``byteLength`` is ``count * byteStride``;
- ATTRIBUTES: ``byteStride`` divisible by 4 and at most 256;
- TRIANGLES: ``count`` divisible by 3; TRIANGLES and INDICES: ``byteStride`` 2 or 4 and no
  filter;
- OCTAHEDRAL: ``byteStride`` 4 or 8; QUATERNION: 8; EXPONENTIAL: divisible by 4.

Decoding writes into a ``count * byteStride`` byte array for every mode and element size
(the Python wrapper's index decoders return a ``uint32`` array whatever the element size,
which holds packed 16-bit pairs for ``byteStride`` 2).
"""

from __future__ import annotations

import ctypes

import numpy as np

__all__ = ["MeshoptError", "decode_meshopt_view", "MODES", "FILTERS", "MAX_DECODED_BYTES"]

MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL")
#: Largest decoded bufferView vegbake allocates (2 GiB).
MAX_DECODED_BYTES = 1 << 31


class MeshoptError(ValueError):
    """A rule of EXT_meshopt_compression broken, or data the decoder rejects (message only)."""


def _int(value, label, positive=True):
    if isinstance(value, bool) or not isinstance(value, int) or value < (1 if positive else 0):
        raise MeshoptError(f"{label} {value!r} is invalid")
    return value


def check_meshopt_view(bv: dict, ext: dict) -> tuple:
    """Check the extension object of one bufferView; ``(count, stride, mode, filter)``.

    Parameters
    ----------
    bv : dict
        The parent bufferView.
    ext : dict
        Its ``extensions.EXT_meshopt_compression`` object.

    Raises
    ------
    MeshoptError
        Naming the rule broken.
    """
    if not isinstance(ext, dict):
        raise MeshoptError("EXT_meshopt_compression is not an object")
    count = _int(ext.get("count"), "count", positive=False)
    stride = _int(ext.get("byteStride"), "byteStride")
    mode, filt = ext.get("mode"), ext.get("filter", "NONE")
    if mode not in MODES:
        raise MeshoptError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    if filt not in FILTERS:
        raise MeshoptError(f"filter {filt!r} is not one of {', '.join(FILTERS)}")
    parent = bv.get("byteStride")
    if parent is not None and parent != stride:
        raise MeshoptError(f"byteStride {stride} differs from the bufferView's {parent!r}")
    length = bv.get("byteLength")
    if length != count * stride:
        raise MeshoptError(f"the bufferView's byteLength {length!r} is not count x byteStride "
                           f"= {count} x {stride}")
    if count * stride > MAX_DECODED_BYTES:
        raise MeshoptError(f"decoded data would be {count * stride} bytes")
    if mode == "ATTRIBUTES":
        if stride % 4 or stride > 256:
            raise MeshoptError(f"ATTRIBUTES byteStride {stride} must be a multiple of 4 up to 256")
        if filt == "OCTAHEDRAL" and stride not in (4, 8):
            raise MeshoptError(f"OCTAHEDRAL filter needs byteStride 4 or 8, not {stride}")
        if filt == "QUATERNION" and stride != 8:
            raise MeshoptError(f"QUATERNION filter needs byteStride 8, not {stride}")
        # EXPONENTIAL: a multiple of 4, which ATTRIBUTES already requires
    else:
        if stride not in (2, 4):
            raise MeshoptError(f"{mode} byteStride {stride} must be 2 or 4")
        if filt != "NONE":
            raise MeshoptError(f"{mode} data cannot have the filter {filt}")
        if mode == "TRIANGLES" and count % 3:
            raise MeshoptError(f"TRIANGLES count {count} is not divisible by 3")
    return count, stride, mode, filt


def _lib():
    from meshoptimizer._loader import lib

    ptr, size = ctypes.c_void_p, ctypes.c_size_t
    for name in ("meshopt_decodeFilterOct", "meshopt_decodeFilterQuat",
                 "meshopt_decodeFilterExp"):
        fn = getattr(lib, name)
        fn.argtypes = [ptr, size, size]
        fn.restype = None
    for name in ("meshopt_decodeVertexBuffer", "meshopt_decodeIndexBuffer",
                 "meshopt_decodeIndexSequence"):
        fn = getattr(lib, name)
        fn.argtypes = [ptr, size, size, ptr, size]
        fn.restype = ctypes.c_int
    return lib


def decode_meshopt_view(bv: dict, ext: dict, src: bytes) -> bytes:
    """The ``count * byteStride`` decoded bytes of a compressed bufferView.

    Parameters
    ----------
    bv, ext : dict
        The bufferView and its ``EXT_meshopt_compression`` object (checked with
        :func:`check_meshopt_view` first).
    src : bytes
        The compressed bytes (``ext.byteLength`` of ``ext.buffer`` at ``ext.byteOffset``).

    Raises
    ------
    MeshoptError
        A broken rule, or data the decoder reports as malformed.
    ImportError
        The ``meshoptimizer`` package is missing.
    """
    count, stride, mode, filt = check_meshopt_view(bv, ext)
    if count == 0:
        return b""
    lib = _lib()
    out = np.zeros(count * stride, np.uint8)
    inp = np.frombuffer(src, np.uint8)
    if len(inp) == 0:
        raise MeshoptError("the compressed data is empty")
    fn = {"ATTRIBUTES": lib.meshopt_decodeVertexBuffer,
          "TRIANGLES": lib.meshopt_decodeIndexBuffer,
          "INDICES": lib.meshopt_decodeIndexSequence}[mode]
    rc = fn(out.ctypes.data, count, stride, inp.ctypes.data, len(inp))
    if rc != 0:
        raise MeshoptError(f"the {mode} data does not decode (meshoptimizer error {rc})")
    if filt != "NONE":
        {"OCTAHEDRAL": lib.meshopt_decodeFilterOct, "QUATERNION": lib.meshopt_decodeFilterQuat,
         "EXPONENTIAL": lib.meshopt_decodeFilterExp}[filt](out.ctypes.data, count, stride)
    return out.tobytes()
