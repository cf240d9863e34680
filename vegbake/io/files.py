"""Writing files atomically: a temporary file beside the target, then a rename.

A failed or interrupted write never leaves a partial output file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import ExportError

__all__ = ["atomic_write_bytes"]


def atomic_write_bytes(path, data: bytes, *, stage: str = "export") -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        raise ExportError(f"cannot write ({exc.strerror or exc})", stage=stage, path=str(path),
                          fix="choose a writable output path") from None
