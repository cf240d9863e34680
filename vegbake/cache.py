"""A content-addressed cache of bakes that depend only on their options (the procedural leaf set).

A forest of trees built with the same options bakes the same procedural leaf set every time
(1.7-4 s a build).  The cache keeps such a result under the sha256 of everything that decides
its values: the bake's options, the seed, the source code of the vegbake package and the
versions of the numeric libraries.  A hit returns the very arrays a fresh bake would make, so
outputs are byte-identical with and without the cache (tests/test_cache.py).

Layout: ``ROOT/KIND/KEY.npz``.  Entries are written to a temporary file in the same folder and
renamed into place, so concurrent workers (``vegbake batch``) never see a partial entry; two
workers that miss at once both bake and the last rename wins with the same bytes.  A hit
touches the entry's mtime; after each store the oldest entries are removed until the cache
is under its size bound (least recently used first).  An unreadable or corrupt entry is a
miss, and is replaced.

The root is ``--cache-dir``, else ``$VEGBAKE_CACHE_DIR``, else ``$XDG_CACHE_HOME/vegbake``
(``~/.cache/vegbake``); ``--no-cache`` (or ``VEGBAKE_CACHE_DIR=off``) turns it off.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import re
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Cache", "default_cache_dir", "code_fingerprint", "open_cache", "DEFAULT_MAX_BYTES"]

#: Size bound of the whole cache (bytes); ``VEGBAKE_CACHE_MAX_MB`` overrides it.
DEFAULT_MAX_BYTES = 512 * 2**20
_OFF = ("off", "none", "0", "")
_ENTRY = re.compile(r"[0-9a-f]{64}\.npz")


def default_cache_dir() -> Path | None:
    """``$VEGBAKE_CACHE_DIR`` (``off`` disables), else the XDG cache folder ``vegbake``."""
    env = os.environ.get("VEGBAKE_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "vegbake"


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 of every ``.py`` file of the vegbake package and of the numeric libraries'
    versions: a cached bake is reused only by the code that made it."""
    import scipy

    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0")
        h.update(p.read_bytes())
    h.update(f"numpy {np.__version__} scipy {scipy.__version__}".encode())
    return h.hexdigest()


def _key(parts: dict) -> str:
    text = json.dumps({**parts, "code": code_fingerprint()}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


class Cache:
    """Arrays and a JSON header stored under a key made from ``parts``.

    Parameters
    ----------
    root : str or Path
    max_bytes : int, optional
        Size bound; the least recently used entries go first.
    """

    def __init__(self, root, max_bytes: int | None = None):
        self.root = Path(root)
        if max_bytes is None:
            env = os.environ.get("VEGBAKE_CACHE_MAX_MB")
            max_bytes = int(float(env) * 2**20) if env else DEFAULT_MAX_BYTES
        self.max_bytes = int(max_bytes)

    def path(self, kind: str, parts: dict) -> Path:
        """Where the entry of ``parts`` lives."""
        return self.root / kind / f"{_key({'kind': kind, **parts})}.npz"

    def get(self, kind: str, parts: dict):
        """``(header dict, {name: array})`` of a stored entry, or None (miss or unreadable)."""
        p = self.path(kind, parts)
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            header = json.loads(bytes(arrays.pop("__header__")).decode("utf-8"))
            os.utime(p)  # recently used
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError):
            return None
        return header, arrays

    def put(self, kind: str, parts: dict, header: dict, arrays: dict) -> Path | None:
        """Store an entry atomically, then trim the cache to its bound.  A cache that cannot
        be written (read-only, full disk) is skipped silently: the build goes on."""
        p = self.path(kind, parts)
        buf = io.BytesIO()
        head = np.frombuffer(json.dumps(header).encode("utf-8"), np.uint8)  # key order kept
        entries: dict[str, Any] = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
        np.savez(buf, __header__=head, **entries)
        tmp = None
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".", suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                f.write(buf.getvalue())
            os.replace(tmp, p)
            tmp = None
        except OSError:
            return None
        finally:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
        self.trim()
        return p

    def entries(self) -> list[tuple[float, int, Path]]:
        """``(mtime, bytes, path)`` of every entry, oldest first."""
        out = []
        for p in self.root.glob("*/*.npz"):
            if not _ENTRY.fullmatch(p.name):  # not ours (the folder may hold other things)
                continue
            try:
                st = p.stat()
            except OSError:
                continue
            out.append((st.st_mtime, st.st_size, p))
        return sorted(out)

    def trim(self) -> int:
        """Remove the least recently used entries until the total is under the bound;
        how many were removed.  The newest entry is always kept."""
        entries = self.entries()
        total = sum(n for _, n, _ in entries)
        removed = 0
        for _, n, p in entries[:-1]:
            if total <= self.max_bytes:
                break
            try:
                p.unlink()
            except OSError:
                continue
            total -= n
            removed += 1
        return removed


def open_cache(cache_dir=None, enabled: bool = True) -> Cache | None:
    """The cache at ``cache_dir`` (or the default), or None when turned off."""
    if not enabled:
        return None
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return None if root is None else Cache(root)
