"""Keep stderr for vegbake's own lines: Python warnings counted, library notices silenced.

- :func:`capture_python_warnings` (the CLI wraps every command in it): each Python warning
  raised while a command runs is counted by (category, message) and printed at the end as
  one ``vegbake: warning: ...`` line with its count, instead of Python's two-line form.
  When Python was started with ``-W`` or ``PYTHONWARNINGS`` the user asked for Python's
  own handling, and it is left alone (``-W error`` then turns any warning into a failure,
  which the tests use to prove the CLI raises none).
- :func:`import_colour`: colour-science without its "Matplotlib related API features are
  not available" notice (vegbake never plots).
- :func:`quiet_c_stderr`: output a C library writes to file descriptor 2 (libpng's
  "iCCP: known incorrect sRGB profile") is collected and returned instead of printed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings

__all__ = ["capture_python_warnings", "import_colour", "quiet_c_stderr", "CaughtWarnings"]


class CaughtWarnings:
    """Python warnings counted by (category, first line of the message)."""

    def __init__(self):
        self.counts: dict = {}

    def add(self, message, category, *args, **kwargs) -> None:
        text = str(message).strip().split("\n", 1)[0]
        key = (getattr(category, "__name__", str(category)), text[:200])
        self.counts[key] = self.counts.get(key, 0) + 1

    def lines(self) -> list[str]:
        out = []
        for (cat, text), n in self.counts.items():
            out.append(f"vegbake: warning: {cat}: {text}" + (f" ({n}x)" if n > 1 else ""))
        return out


@contextlib.contextmanager
def capture_python_warnings():
    """Count Python warnings raised inside the block (see the module docstring)."""
    caught = CaughtWarnings()
    if sys.warnoptions:  # -W / PYTHONWARNINGS: the user chose Python's handling
        yield caught
        return
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        old = warnings.showwarning
        warnings.showwarning = caught.add
        try:
            yield caught
        finally:
            warnings.showwarning = old


def import_colour():
    """``import colour`` without Matplotlib and without its notice.

    colour-science's package import always runs ``colour.plotting``, which imports Matplotlib
    when it is installed (1-2 s of a cold build here; vegbake never plots). Unless Matplotlib
    is already loaded, it is hidden for the import (``sys.modules["matplotlib"] = None``), so
    ``colour.plotting`` takes its no-Matplotlib branch; the stand-ins that branch puts into
    ``sys.modules`` (``MagicMock`` objects for ``cycler``, ``matplotlib.*``, ``mpl_toolkits.*``)
    are removed again afterwards, so a later ``import matplotlib`` loads the real one.
    """
    if "colour" in sys.modules:
        return sys.modules["colour"]
    hide = "matplotlib" not in sys.modules
    before = set(sys.modules)
    if hide:
        sys.modules["matplotlib"] = None  # type: ignore[assignment]
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*[Mm]atplotlib.*")
            import colour
    finally:
        if hide:
            from unittest.mock import MagicMock

            for name in set(sys.modules) - before:
                if sys.modules[name] is None or isinstance(sys.modules[name], MagicMock):
                    del sys.modules[name]
            if sys.modules.get("matplotlib", 0) is None:
                del sys.modules["matplotlib"]
    return colour


@contextlib.contextmanager
def quiet_c_stderr(into: list | None = None):
    """Collect what C code writes to fd 2 inside the block; lines are appended to ``into``."""
    fd = 2  # C libraries write to the process's fd 2, whatever sys.stderr is
    try:
        os.fstat(fd)
    except OSError:  # no fd 2 at all
        yield into if into is not None else []
        return
    sink = into if into is not None else []
    with tempfile.TemporaryFile() as tmp:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        saved = os.dup(fd)
        os.dup2(tmp.fileno(), fd)
        try:
            yield sink
        finally:
            with contextlib.suppress(Exception):
                sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", "replace")
            sink.extend(line.strip() for line in text.splitlines() if line.strip())
