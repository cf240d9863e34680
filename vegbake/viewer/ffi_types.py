"""Faster first use of each wgpu struct type: cffi parses a type string with only the
typedef names that string mentions.

wgpu-py (ABI mode) makes every descriptor with ``ffi.new("WGPUSomething *")``; cffi parses each
new type string once per process with pycparser, and before each parse it declares every
typedef name its cdef knows (about 430 for wgpu-native's ``webgpu.h``), so each type's first
use costs pycparser a few hundred lines, and a process that renders uses about 80 types.
Measured in fresh processes (5 interleaved pairs, quiet 2-core machine): ``vegbake view
tree.glb --screenshot`` 2.82 -> 1.96 s median, the same PNG; a cold default LOD chain of the
demo tree (``--no-ao --no-cache``, 2 pairs) 24.4 / 23.2 -> 23.0 / 23.2 s (within the runs'
spread; cProfile's 4-8 s for the parsing is mostly the profiler's own cost), the same GLB.
A typedef name that does not occur in the parsed string cannot change how pycparser reads it, so
:func:`speed_up` hands cffi's parser only those that occur.  The parsed types, and so every
struct and every frame, are the same.

Only the parser's own ``_parse`` is wrapped (cffi calls it under ``ffi._lock`` when it parses
a type at run time); where cffi's internals differ from what this expects nothing is changed.
"""

from __future__ import annotations

import re

__all__ = ["speed_up", "speed_up_wgpu"]

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def speed_up(ffi) -> bool:
    """Wrap ``ffi``'s type parser (idempotent); True where it is (now) wrapped.

    Parameters
    ----------
    ffi : cffi.FFI
        wgpu-py's (``wgpu.backends.wgpu_native._ffi.ffi``).
    """
    parser = getattr(ffi, "_parser", None)
    parse = getattr(parser, "_parse", None)
    if parse is None or not isinstance(getattr(parser, "_declarations", None), dict):
        return False
    if getattr(parse, "_vegbake_fast", False):
        return True

    def fast_parse(csource):
        words = set(_WORD.findall(csource))
        full = parser._declarations
        # _parse reads only the "typedef NAME" keys, to declare NAME a type for pycparser
        parser._declarations = {k: v for k, v in full.items()
                                if k.startswith("typedef ") and k[8:] in words}
        try:
            return parse(csource)
        finally:
            parser._declarations = full

    fast_parse._vegbake_fast = True  # type: ignore[attr-defined]
    parser._parse = fast_parse
    return True


def speed_up_wgpu() -> bool:
    """:func:`speed_up` on wgpu-py's native backend's ``ffi`` (False where it is not there)."""
    try:
        from wgpu.backends.wgpu_native._ffi import ffi
    except (ImportError, AttributeError):  # pragma: no cover - another wgpu layout
        return False
    return speed_up(ffi)
