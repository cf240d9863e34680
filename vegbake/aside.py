"""Stages run beside others: the AO cast on the cores the single-threaded stages leave idle.

A serial ``vegbake build`` spends most of its time in the AO, which casts on every core, while
hierarchy, wind and bark run on one.  The AO reads only the meshes (which those stages do not
change), the leaf set's transmittance and colour, its options and its own seed
(``Context.rng("ao")``), so it can run in a thread beside them with the same result.  What a
stage reports (logs, warnings, counts, times) goes to an :class:`AsideContext` and is replayed
into the build's context where the stage would have run, so the report and the printed lines
come in the serial order; its progress bar is drawn only once the build waits for it (no two
bars at once).  When the main stages fail (or are interrupted), the side stage is cancelled at
its next chunk of rays and the main error stands.
"""

from __future__ import annotations

import dataclasses
import os
import threading

from .errors import VegbakeError
from .pipeline import Context

__all__ = ["AsideContext", "Cancelled", "overlap_enabled", "OVERLAP_ENV"]

#: ``VEGBAKE_AO_OVERLAP=0`` runs every stage in order (the AO after bark).
OVERLAP_ENV = "VEGBAKE_AO_OVERLAP"


class Cancelled(VegbakeError):
    """A side stage stopped because the main stages failed."""


def wait_for(future, poll: float = 0.1):
    """``future.result()``, waking every ``poll`` s so that a Ctrl-C is seen while it waits.

    A signal sent to the process (a terminal's Ctrl-C, ``kill -INT``) may be taken by any of its
    threads; Python then runs the handler in the main thread only when that thread next runs
    bytecode, and a main thread blocked in an untimed ``result()`` does not, until the AO it
    waits for has cast to its end."""
    from concurrent.futures import TimeoutError as FutureTimeout

    while True:
        try:
            return future.result(timeout=poll)
        except FutureTimeout:
            if future.done():  # the AO's own TimeoutError, not the poll's
                raise


def overlap_enabled(ao: bool, device: str, ctx) -> bool:
    """Whether the AO runs beside hierarchy, wind and bark: a serial CPU build (``ctx.threads``
    0: one casting thread per core; batch workers cast in one) on more than one core."""
    if not ao or device != "cpu" or int(getattr(ctx, "threads", 0) or 0) != 0:
        return False
    if os.environ.get(OVERLAP_ENV, "1").strip().lower() in ("0", "off", "no", "false"):
        return False
    return (os.cpu_count() or 1) > 1


class _DeferredBar:
    """A progress bar counted at once and drawn only after :meth:`show` (the build's own bar)."""

    def __init__(self, ctx, stage: str, total, unit: str, cancel: threading.Event):
        self._ctx, self._stage, self._unit, self._cancel = ctx, stage, unit, cancel
        self._total, self.done, self._real = total, 0, None
        self._lock = threading.Lock()

    @property
    def total(self):
        return self._total

    @total.setter
    def total(self, value) -> None:
        with self._lock:
            self._total = value
            if self._real is not None:
                self._real.total = value

    @property
    def active(self) -> bool:
        return self._real is not None and self._real.active

    def update(self, n=1) -> None:
        """Add ``n`` finished units; raises :class:`Cancelled` once the build gave up (the
        casting loop calls ``update(0)`` before each chunk)."""
        if self._cancel.is_set():
            raise Cancelled("stopped: the build failed in another stage", stage=self._stage)
        with self._lock:
            self.done += n
            if self._real is not None:
                self._real.update(n)

    def set(self, done) -> None:
        self.update(done - self.done)

    def show(self) -> None:
        with self._lock:
            if self._real is None and self._total:
                self._real = self._ctx.progress_bar(self._stage, self._total, unit=self._unit)
                self._real.set(self.done)

    def close(self) -> None:
        with self._lock:
            if self._real is not None:
                self._real.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class AsideContext(Context):
    """A :class:`~vegbake.pipeline.Context` for a stage run beside others.

    It has the build context's settings (seed, verbosity, cache, threads...); logs, warnings,
    counts and times are kept here and handed over by :meth:`replay`.  ``live``: progress is
    drawn at once (a stage run ahead of the others, alone), else deferred (:meth:`show_progress`).
    """

    _OWN = ("warnings", "times", "counts", "_told")

    def __init__(self, ctx: Context, *, live: bool = False):
        super().__init__(**{f.name: getattr(ctx, f.name) for f in dataclasses.fields(ctx)
                            if f.init and f.name not in self._OWN})
        for key, value in vars(ctx).items():  # attributes set on the build's context
            if not key.startswith("_") and key not in self.__dict__:
                setattr(self, key, value)
        self._ctx, self._live = ctx, live
        self._records: list = []
        self._side_bars: list = []
        self._lock = threading.Lock()
        self.cancel = threading.Event()

    def log(self, stage: str, message: str, level: int = 1) -> None:
        with self._lock:
            self._records.append(("log", (stage, message, level)))

    def warn(self, stage: str, message: str, count: int = 1, now: bool = False) -> None:
        with self._lock:
            self._records.append(("warn", (stage, message, count, now)))

    def progress_bar(self, stage: str, total, unit: str = "it"):  # type: ignore[override]
        if self._live:
            return self._ctx.progress_bar(stage, total, unit=unit)
        bar = _DeferredBar(self._ctx, stage, total, unit, self.cancel)
        with self._lock:
            self._side_bars.append(bar)
        return bar

    def step(self, stage: str, done: int, total: int) -> None:
        if self._live:
            return self._ctx.step(stage, done, total)
        if self.cancel.is_set():
            raise Cancelled("stopped: the build failed in another stage", stage=stage)

    def show_progress(self) -> None:
        """Draw the side stage's live bars from now on (the build now waits for it)."""
        with self._lock:
            bars = list(self._side_bars)
        for bar in bars:
            bar.show()

    def replay(self) -> None:
        """Hand the side stage's logs, warnings, counts and times to the build's context, in
        the order they were made."""
        ctx = self._ctx
        for kind, args in self._records:
            (ctx.log if kind == "log" else ctx.warn)(*args)
        for key, value in self.counts.items():
            if isinstance(value, dict) and isinstance(ctx.counts.get(key), dict):
                ctx.counts[key].update(value)
            else:
                ctx.counts[key] = value
        for key, value in self.times.items():
            ctx.times[key] = ctx.times.get(key, 0.0) + value
        self._records.clear()
