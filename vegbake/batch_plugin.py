"""The worker plugin a batch registers for its run: the Dask profiler off while trees build.

A Dask worker samples the stack of its task threads every 10 ms (``distributed.worker.profile``,
on by default, for the dashboard's profile page) and folds the samples every second; on
this project's 2-core machine that cost 6-10 % of a worker's CPU time per tree
(bench_batch's trees, 0.225 -> 0.202 CPU s a tree, medians of 4 interleaved passes; docs/bench.md,
"Many trees").  :class:`QuietProfiler` stops the two periodic callbacks while a batch runs and
starts again those it stopped when the batch unregisters it (``teardown``), so a user's
long-lived cluster keeps its dashboard; a worker that joins during the batch (a replacement
for one that died) gets it too.  Bytes do not change: only the workers' bookkeeping does.

Imported only by :func:`vegbake.batch.run_batch` when it has trees to build (it imports
``distributed``).
"""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["QuietProfiler", "PLUGIN_NAME", "PROFILER_CALLBACKS"]

#: The name the plugin is registered under (one per cluster: a second batch replaces it).
PLUGIN_NAME = "vegbake-quiet-profiler"
#: A Dask worker's periodic callbacks of its statistical profiler.
PROFILER_CALLBACKS = ("profile", "profile-cycle")


class QuietProfiler(WorkerPlugin):
    """Stops a worker's profiler callbacks at ``setup``, restarts them at ``teardown``.

    Both run on the worker's event loop, where its periodic callbacks live."""

    idempotent = False

    def __init__(self):
        self.stopped: list[str] = []

    def setup(self, worker) -> None:
        self.stopped = []
        for name in PROFILER_CALLBACKS:
            pc = getattr(worker, "periodic_callbacks", {}).get(name)
            if pc is not None and pc.is_running():
                pc.stop()
                self.stopped.append(name)

    def teardown(self, worker) -> None:
        for name in self.stopped:
            pc = getattr(worker, "periodic_callbacks", {}).get(name)
            if pc is not None and not pc.is_running():
                pc.start()
        self.stopped = []
