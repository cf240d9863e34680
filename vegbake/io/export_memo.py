"""Export work done ahead, beside the AO: pure functions of the finished tree's arrays.

On a serial build the AO casts on every core while the main thread runs hierarchy, wind and
bark, then waits; the export then starts from nothing.  Most of the export does not read the
AO: the tangents, the wind's displacement bound and the PNG encodings of the leaf set, the
branch table and the noise.  `prepare_export` (vegbake/io/export_prep.py) runs those while the main thread waits
for the AO (vegbake/run.py) and keeps each result in an :class:`ExportMemo` under the
identity of its arguments; the export (:func:`vegbake.run.export_tree`) calls the same
functions through :func:`memoized` and takes a kept result only where every argument is the
same object.  The bytes are the same: the same functions on the same arrays.
"""

from __future__ import annotations

import contextlib
from contextvars import ContextVar

__all__ = ["ExportMemo", "memoized", "png", "using"]

_SCALARS = (int, float, str, bool, bytes, type(None))
_MEMO: ContextVar = ContextVar("vegbake_export_memo", default=None)


class ExportMemo:
    """Results of pure functions kept by the identity of their (non-scalar) arguments."""

    def __init__(self):
        self._items: dict = {}

    def __len__(self) -> int:
        return len(self._items)

    def call(self, fn, *args):
        key = (fn.__module__, fn.__qualname__,
               tuple(("=", a) if isinstance(a, _SCALARS) else id(a) for a in args))
        hit = self._items.get(key)
        if hit is not None and all(x is y for x, y in zip(hit[0], args)):
            return hit[1]
        value = fn(*args)
        self._items[key] = (args, value)  # the arguments kept alive: their ids stay theirs
        return value


def memoized(fn, *args):
    """``fn(*args)``, or its kept result within :func:`using` an :class:`ExportMemo`."""
    memo = _MEMO.get()
    return fn(*args) if memo is None else memo.call(fn, *args)


@contextlib.contextmanager
def using(memo: ExportMemo | None):
    """Within this block :func:`memoized` keeps and reuses results in ``memo`` (None: none)."""
    token = _MEMO.set(memo)
    try:
        yield
    finally:
        _MEMO.reset(token)


def png(image, bits: int = 8) -> bytes:
    """:func:`~vegbake.io.images.encode_png` of ``image`` at ``bits`` through the memo."""
    from .images import encode_png

    return memoized(encode_png, image, bits)
