"""Live progress bars for long stages: percent, count, rate and ETA on stderr.

Usage, from a stage that has a :class:`vegbake.pipeline.Context`::

    with ctx.progress_bar("ao", total=n_points, unit="pt") as bar:
        for chunk in chunks:
            ...                       # work
            bar.update(len(chunk))    # thread-safe

or, with absolute counts, ``ctx.step("ao", done, total)`` (the bar closes when
``done == total``).  Outside a pipeline, ``Progress(label, total)`` directly.

A bar is drawn only when it is enabled (the context allows progress: not ``-q``,
not ``--json``) *and* its stream is a terminal; otherwise every call is a no-op
costing well under a microsecond, so logs, pipes and CI stay clean.  The
environment variable ``VEGBAKE_PROGRESS=1`` forces bars on (for a terminal that
does not say it is one), ``VEGBAKE_PROGRESS=0`` forces them off.

While a bar is open a background timer redraws it every
:data:`REFRESH_SECONDS`, so elapsed time and ETA stay live even when one step of
the work takes long.  The drawing is tqdm's.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["Progress", "progress_enabled", "REFRESH_SECONDS"]

#: Longest time between two redraws of an open bar, in seconds.
REFRESH_SECONDS = 1.0


def progress_enabled(stream=None) -> bool:
    """Whether a bar on ``stream`` (default stderr) would be drawn.

    ``VEGBAKE_PROGRESS=1`` / ``0`` overrides; otherwise only a terminal gets bars.
    """
    env = os.environ.get("VEGBAKE_PROGRESS", "").strip()
    if env in ("0", "1"):
        return env == "1"
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Progress:
    """A progress bar over ``total`` units of work.

    Parameters
    ----------
    label : str
        Shown before the bar (the stage name).
    total : int or float
        Units of work; values <= 0 give a disabled bar.
    unit : str
        Name of one unit ("pt", "ray", "leaf"...).
    stream : file, optional
        Default ``sys.stderr``.
    enabled : bool
        False: a no-op bar.  True: drawn when the stream is a terminal (see
        :func:`progress_enabled`).

    Notes
    -----
    :meth:`update` and :meth:`set` may be called from several threads.  Use the
    bar as a context manager or call :meth:`close`.
    """

    def __init__(self, label: str, total, *, unit: str = "it", stream=None, enabled: bool = True):
        self.label = label
        self._total = total
        self.done = 0
        self._lock = threading.Lock()
        self._bar = None
        self._stop = None
        stream = sys.stderr if stream is None else stream
        if enabled and total and total > 0 and progress_enabled(stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit=unit, file=stream, leave=False,
                             dynamic_ncols=True, mininterval=0.2, maxinterval=REFRESH_SECONDS,
                             smoothing=0.1, unit_scale=total >= 10_000)
            self._stop = threading.Event()
            threading.Thread(target=self._tick, name=f"progress-{label}", daemon=True).start()

    @property
    def total(self):
        """Units of work; may be re-estimated while the bar runs (the ETA follows)."""
        return self._total

    @total.setter
    def total(self, value) -> None:
        with self._lock:
            self._total = value
            if self._bar is not None:
                self._bar.total = value
                self._bar.refresh()

    @property
    def active(self) -> bool:
        """Whether this bar draws anything."""
        return self._bar is not None

    def update(self, n=1) -> None:
        """Add ``n`` finished units."""
        with self._lock:
            self.done += n
            if self._bar is not None:
                self._bar.update(n)

    def set(self, done) -> None:
        """Set the finished units to ``done`` (absolute)."""
        with self._lock:
            step = done - self.done
            self.done = done
            if self._bar is not None and step:
                self._bar.update(step)

    def _tick(self) -> None:
        while not self._stop.wait(REFRESH_SECONDS):
            with self._lock:
                if self._bar is None:
                    return
                self._bar.refresh()

    def close(self) -> None:
        """Stop the timer and erase the bar (idempotent)."""
        with self._lock:
            if self._stop is not None:
                self._stop.set()
            if self._bar is not None:
                self._bar.close()
                self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
