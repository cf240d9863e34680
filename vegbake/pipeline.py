"""Run stages over the tree document, timing and reporting each one.

A stage is ``stage(tree, options, ctx) -> tree``.  The :class:`Context` carries what
would otherwise be global state: the seed, the logger, warnings and progress.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .progress import Progress

__all__ = ["Context", "run_stages", "Stage", "out_of_memory"]

#: What sizes each stage's memory, for an out-of-memory error's fix.
MEMORY_FIX = {
    "load": "split or simplify the model, or use a machine with more memory",
    "budget": "simplify the model, or use a machine with more memory",
    "hierarchy": "simplify the trunk mesh, or use a machine with more memory",
    "wind": "pass a smaller --noise-size or simplify the mesh, or use a machine with more memory",
    "leaf": "pass a smaller --leaf-size (or --no-translucency), or use a machine with more memory",
    "bark": "use a machine with more memory (the bark maps follow --screen-height)",
    "ao": "pass fewer --ao-rays (or --no-ao), or use a machine with more memory",
    "lod": "pass fewer --lods, or use a machine with more memory",
    "export": "pass --compact (16-bit attributes), or use a machine with more memory",
}


def out_of_memory(stage: str, exc: MemoryError):
    """A one-line :class:`~vegbake.errors.OutOfMemoryError` for a MemoryError raised in
    ``stage``: what was being allocated (numpy's message) and the option that sizes it."""
    from .errors import OutOfMemoryError, VegbakeError

    if isinstance(exc, VegbakeError):
        return exc
    detail = " ".join(str(exc).split())[:160]
    what = f": {detail[0].lower()}{detail[1:]}" if detail else ""
    return OutOfMemoryError(f"out of memory in the {stage} stage{what}", stage=stage,
                            fix=MEMORY_FIX.get(stage, "use a machine with more memory"))


@dataclass
class Context:
    """Per-run state passed to every stage.

    Attributes
    ----------
    seed : int
        Base seed; each stage derives its own generator with :meth:`rng`.
    verbosity : int
        0 quiet, 1 normal, 2 verbose.
    progress : bool
        Show progress lines on stderr for long stages.
    warnings : dict
        ``{(stage, message): count}`` counted warnings.
    times : dict
        ``{stage: seconds}``.
    counts : dict
        Free-form numbers for the report.
    cache : vegbake.cache.Cache, optional
        Where option-only bakes (the procedural leaf set) are kept between builds; None
        (the default of library calls) bakes every time.
    threads : int
        CPU threads a stage may run at once (the AO casting threads); 0 (the default): one
        per CPU.  ``vegbake batch`` workers run with 1: each worker thread builds one tree,
        and the cluster has one worker thread per core.  The output does not depend on it.
    """

    seed: int = 0
    verbosity: int = 1
    progress: bool = True
    warnings: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    stream: object = None
    cache: object = None
    threads: int = 0
    _told: set = field(default_factory=set, repr=False)

    def rng(self, stage: str) -> np.random.Generator:
        """A generator seeded from the base seed and the stage name (stable)."""
        salt = sum((i + 1) * ord(c) for i, c in enumerate(stage))
        return np.random.default_rng([self.seed, salt])

    def _out(self):
        return self.stream if self.stream is not None else sys.stderr

    def log(self, stage: str, message: str, level: int = 1) -> None:
        """Write ``stage: message`` to stderr when verbosity allows."""
        if self.verbosity >= level:
            print(f"{stage}: {message}", file=self._out(), flush=True)

    def warn(self, stage: str, message: str, count: int = 1, now: bool = False) -> None:
        """Count a warning; it is printed once, with its count, at the end.

        ``now``: print it at once instead (and not again at the end), for a warning that
        makes the rest of a long build pointless (a tree 284 m tall from a unit mistake):
        the user can stop it and fix the option.  It stays in ``warnings`` (the reports).
        """
        if count <= 0:
            return
        key = (stage, message)
        self.warnings[key] = self.warnings.get(key, 0) + int(count)
        if now and key not in self._told:
            self._told.add(key)
            if self.verbosity >= 1:
                print(f"{stage}: warning: {message}", file=self._out(), flush=True)

    def progress_bar(self, stage: str, total, unit: str = "it") -> Progress:
        """A live bar (percent, rate, ETA) for ``total`` units of a long stage.

        Drawn on stderr only when progress is on (not ``-q``/``--json``) and stderr
        is a terminal; see :mod:`vegbake.progress`.  Use it as a context manager.
        """
        return Progress(stage, total, unit=unit, stream=self._out(),
                        enabled=self.progress and self.verbosity >= 1)

    def step(self, stage: str, done: int, total: int) -> None:
        """Absolute progress of a long stage: ``done`` of ``total`` units.

        Opens the stage's bar on the first call and closes it when ``done >= total``.
        """
        bars = self.__dict__.setdefault("_bars", {})
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = self.progress_bar(stage, total)
        bar.set(done)
        if done >= total:
            bar.close()
            del bars[stage]

    def warning_lines(self) -> list[str]:
        """The warnings still to print (those given ``now=True`` were printed already)."""
        return [f"{stage}: warning: {msg} ({n}x)" if n > 1 else f"{stage}: warning: {msg}"
                for (stage, msg), n in self.warnings.items() if (stage, msg) not in self._told]


Stage = Callable[..., object]


def run_stages(tree, stages, ctx: Context):
    """Run ``[(name, fn, options), ...]`` in order; ``fn(tree, options, ctx)``.

    Records each stage's wall time in ``ctx.times`` and the process's CPU time during it (every
    thread's) in ``ctx.counts["cpu_seconds"]``: a stage's own where the stages run one after
    the other (``VEGBAKE_AO_OVERLAP=0``); with the AO beside them (vegbake/aside.py) the stages
    it overlaps also count its threads' (bench/bench_bigtree.py runs serially).
    """
    for name, fn, options in stages:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            tree = fn(tree, options, ctx)
        except MemoryError as exc:
            raise out_of_memory(name, exc) from None
        ctx.times[name] = ctx.times.get(name, 0.0) + time.perf_counter() - t0
        cpu = ctx.counts.setdefault("cpu_seconds", {})
        cpu[name] = round(cpu.get(name, 0.0) + time.process_time() - c0, 4)
        record_peak_memory(ctx, name)
        ctx.log(name, f"done in {ctx.times[name]:.2f} s", level=2)
    return tree


def record_peak_memory(ctx: Context, stage: str) -> None:
    """``ctx.counts["max_rss_mib"][stage]``: the process's peak resident memory so far, MiB.

    Taken at the end of each stage, so the stage that first shows a higher figure is the
    one that raised the peak (the bench's per-stage memory, bench/bench_bigtree.py)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not on POSIX
        return
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    ctx.counts.setdefault("max_rss_mib", {})[stage] = round(rss, 1)
