"""Many trees on a Dask cluster: one task per tree, written atomically by the worker.

The driver (:func:`run_batch`) plans the outputs, skips those whose build stamp says they
are up to date, submits one :func:`build_one` task per remaining tree (the largest source
file first: :func:`largest_first`) and collects one
record per tree as the tasks finish.  A task never raises for a user's mistake: a bad tree
comes back as a failure record with its one-line error, and the others go on.  A worker
that dies in the middle of a tree (killed, out of memory, its machine gone) is noticed by
the scheduler, which runs the task again on another worker (up to
``distributed.scheduler.allowed-failures`` times, 3 by default); the dead worker leaves at
most a hidden temporary file, which the driver removes at the end.

Workers run exactly the code path of ``vegbake build`` (:func:`vegbake.build`) with
paths made absolute, so the bytes are those of a serial build to the same output path.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import OptionsError, VegbakeError
from .io.files import temp_glob
from .job import BuildJob, output_paths

__all__ = ["BatchItem", "plan_batch", "build_one", "split_up_to_date", "run_batch", "find_sources",
           "largest_first",
           "SOURCE_SUFFIXES", "WORKER_ENV", "TASK_THREADS", "tune_worker_malloc"]

#: What a directory given as SRC contributes (non-recursive).
SOURCE_SUFFIXES = (".obj", ".glb", ".gltf", ".fbx", ".ply")
STAGE = "batch"
#: The environment the local cluster's worker processes start with (before they import
#: numpy): one BLAS/OpenMP thread each, since a worker builds one tree per worker thread and
#: the cluster has one worker thread per core (more threads only oversubscribe the cores).
#: ``None`` unsets: Dask's nanny gives workers ``MALLOC_TRIM_THRESHOLD_=65536`` by default
#: (``distributed.nanny.pre-spawn-environ``), and setting it switches off glibc's dynamic
#: mmap threshold, so every array over 128 KiB is a fresh mmap, zero-filled page by page and
#: unmapped when freed: a tree then took 1.3-1.7x the CPU time of the same build without it
#: (bench/bench_batch.py; docs/pipeline.md, "Measured").
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "MALLOC_TRIM_THRESHOLD_": None}
#: glibc ``mallopt`` parameters and the values a worker that was started with a fixed
#: threshold (any ``dask worker`` with Dask's defaults) is given before its first tree: the
#: limits glibc's dynamic threshold reaches by itself on 64-bit Linux (mmap 32 MiB, trim
#: twice that), so large arrays are reused from the heap as in a serial build.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
WORKER_MALLOPT = {M_MMAP_THRESHOLD: 32 << 20, M_TRIM_THRESHOLD: 64 << 20}
#: CPU threads one tree's stages use inside a worker (the AO casting threads): one per
#: worker thread.  A serial ``vegbake build`` uses one per CPU.
TASK_THREADS = 1


@dataclass(frozen=True)
class BatchItem:
    """One tree of the batch: absolute source and output paths (what workers open), and
    the paths as the user gave them (what reports show)."""

    source: str
    output: str
    depfile: str | None = None
    force: bool = False
    shown_source: str = ""
    shown_output: str = ""


def find_sources(paths) -> list[Path]:
    """Files given, and the model files directly inside directories given (sorted)."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(q for q in p.iterdir() if q.suffix.lower() in SOURCE_SUFFIXES
                          and q.is_file() and not q.name.startswith("."))
        else:
            out.append(p)
    return out


def plan_batch(sources, outdir, job: BuildJob, *, depfiles: bool = False,
               force: bool = False) -> list[BatchItem]:
    """OUTDIR/NAME.glb (or .gltf) for each source; two sources of one name are an error.
    ``force``: overwrite existing outputs vegbake did not write (as ``build --force``)."""
    outdir = Path(outdir)
    items, seen = [], {}
    for src in find_sources(sources):
        name = src.stem + "." + job.fmt
        if name in seen:
            raise OptionsError(f"two inputs would write {outdir / name}: {seen[name]} and {src}",
                               stage=STAGE, path=str(src), fix="rename one, or batch them "
                               "into different output directories")
        seen[name] = src
        out = (outdir / name).absolute()
        items.append(BatchItem(str(src.absolute()), str(out), str(out) + ".d" if depfiles else None,
                               force=force, shown_source=str(src),
                               shown_output=str(outdir / name)))
    if not items:
        raise OptionsError("no input trees", stage=STAGE,
                           fix=f"give model files or directories holding {', '.join(SOURCE_SUFFIXES)}")
    return items


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


_MALLOC_TUNED: list = []


def tune_worker_malloc() -> bool:
    """Once per process: when ``MALLOC_TRIM_THRESHOLD_`` (or another of glibc's fixed
    thresholds) is in this process's environment, apply :data:`WORKER_MALLOPT`.  True when
    it was applied (now or before); False elsewhere (no such variable, or no glibc)."""
    if _MALLOC_TUNED:
        return _MALLOC_TUNED[0]
    fixed = any(os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_",
                                            "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_"))
    done = False
    if fixed and sys.platform.startswith("linux"):
        import ctypes

        try:
            mallopt = ctypes.CDLL(None).mallopt
            done = all(mallopt(k, v) == 1 for k, v in WORKER_MALLOPT.items())
        except (OSError, AttributeError):  # not glibc (musl has no mallopt)
            done = False
    _MALLOC_TUNED.append(done)
    return done


def build_one(item: BatchItem, job: BuildJob, cache_dir: str | None = None) -> dict:
    """Build one tree (on a worker); always returns a record, never raises for bad input.

    ``cache_dir``: the bake cache shared by the workers (vegbake/cache.py), None for none.
    The stages run :data:`TASK_THREADS` threads (the bytes do not depend on it).

    Returns
    -------
    dict
        ``status`` "built" with ``seconds``, ``cpu_seconds`` (the worker process's CPU
        time during the task, every thread), ``times``, ``counts``, ``warnings``, ``files``,
        or "failed" with ``error`` (the one line ``vegbake build`` would print).
    """
    from .api import build as build_file
    from .cache import open_cache
    from .pipeline import Context

    tune_worker_malloc()
    ctx = Context(seed=job.seed, verbosity=0, progress=False, threads=TASK_THREADS,
                  cache=open_cache(cache_dir, enabled=cache_dir is not None))
    t0, c0 = time.perf_counter(), time.process_time()
    rec = {"record": "tree", "input": item.shown_source or item.source,
           "output": item.shown_output or item.output, "worker": _worker_name()}
    try:
        report = build_file(item.source, item.output, job, depfile=item.depfile,
                            force=item.force, ctx=ctx)
    except VegbakeError as exc:
        return {**rec, "status": "failed", "error": exc.one_line(), "exit_code": exc.exit_code,
                "seconds": time.perf_counter() - t0}
    except MemoryError:
        return {**rec, "status": "failed", "error": "out of memory", "exit_code": 1,
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # a vegbake bug: report it on this tree, keep the batch going
        return {**rec, "status": "failed", "exit_code": 1, "seconds": time.perf_counter() - t0,
                "error": f"internal error ({type(exc).__name__}: {exc}); please report it"}
    return {**rec, "status": "built", "seconds": report["seconds"],
            "cpu_seconds": time.process_time() - c0, "times": report["times"],
            "counts": report["counts"], "warnings": report["warnings"], "files": report["files"]}


def _remove_orphans(items) -> int:
    """Delete temporary files a killed writer left beside the outputs; how many."""
    n = 0
    for item in items:
        for out in output_paths(Path(item.output), "gltf" if item.output.endswith(".gltf") else "glb"):
            for tmp in out.parent.glob(temp_glob(out)):
                try:
                    tmp.unlink()
                    n += 1
                except OSError:
                    pass
    return n


def _eta(done: int, total: int, elapsed: float) -> str | None:
    """Time left for ``total - done`` tasks at the rate so far; None before the first."""
    if done >= total:
        return "0:00:00"
    if done == 0:
        return None
    left = int(round(elapsed / done * (total - done)))
    return f"{left // 3600}:{left // 60 % 60:02d}:{left % 60:02d}"


def split_up_to_date(items, job: BuildJob, *, skip_up_to_date: bool = True):
    """Read every output's build stamp before any cluster starts.

    Returns
    -------
    (list of dict, list of (BatchItem, str))
        The "skipped" records of outputs that are up to date, and the items to build with
        the first reason each is stale (``"forced"`` when ``skip_up_to_date`` is False).
    """
    from .stamp import stale_reasons

    skipped, todo = [], []
    wanted = job.options()
    for item in items:
        reasons = stale_reasons(item.output, wanted) if skip_up_to_date else ["forced"]
        if not reasons:
            skipped.append({"record": "tree", "input": item.shown_source or item.source,
                            "output": item.shown_output or item.output,
                            "status": "skipped", "reason": "up to date"})
        else:
            todo.append((item, reasons[0]))
    return skipped, todo


def largest_first(todo):
    """``todo``'s ``(item, reason)`` pairs, the largest source file first (ties in order).

    Longest-processing-time-first order: the workers take the big trees while many are left,
    so the last tree to finish is a small one and the workers' shares end close together
    (a build's time grows with its triangles, and so with its file).  A file that cannot be
    read counts as empty (its build reports the error)."""
    def size(pair):
        try:
            return os.stat(pair[0].source).st_size
        except OSError:
            return 0

    return sorted(todo, key=lambda pair: -size(pair))


def run_batch(items, job: BuildJob, client, *, skip_up_to_date: bool = True, on_record=None,
              report=None, split=None, cache_dir=None) -> list[dict]:
    """Build ``items`` on ``client``'s cluster; one record per item, in completion order.

    Parameters
    ----------
    items : list of BatchItem
    job : BuildJob
        The same options for every tree.
    client : distributed.Client or None
        None only when nothing is left to build.
    skip_up_to_date : bool
        Skip an item whose output's stamp matches its inputs and ``job`` (status "skipped").
    on_record : callable, optional
        Called with each record as it arrives (``done``/``total`` and ``eta`` added).
    report : callable, optional
        ``report(done, total, record)`` for progress displays.
    split : tuple, optional
        What :func:`split_up_to_date` returned for ``items`` (so the driver can skip
        starting a cluster when nothing is stale); computed here when not given.
    cache_dir : str, optional
        The workers' bake cache (vegbake/cache.py); None: no cache.

    Returns
    -------
    list of dict
    """
    total = len(items)
    skipped, todo = (split if split is not None
                     else split_up_to_date(items, job, skip_up_to_date=skip_up_to_date))
    records = list(skipped)
    done = 0

    t_submit = None
    built = 0  # tasks finished: the ETA is their rate times the tasks left (skips are free)

    def emit(rec):
        nonlocal done, built
        done += 1
        if rec["status"] != "skipped":
            built += 1
        eta = (_eta(built, len(todo), time.perf_counter() - t_submit) if t_submit is not None
               else None)
        rec.update(done=done, total=total, eta=eta)
        if on_record is not None:
            on_record(rec)
        if report is not None:
            report(done, total, rec)

    for rec in records:
        emit(rec)
    futures = {}
    quiet = _quiet_profiler(client) if todo else False
    try:
        t_submit = time.perf_counter()
        for i, (item, why) in enumerate(largest_first(todo)):
            key = f"vegbake-build-{i}-{Path(item.source).name}-{os.urandom(4).hex()}"
            fut = client.submit(build_one, item, job, cache_dir, key=key, pure=False)
            futures[fut] = (item, why)
        if futures:
            from distributed import as_completed
        for fut in as_completed(list(futures)) if futures else ():
            item, why = futures[fut]
            if fut.status == "finished":
                rec = fut.result()
            else:
                exc = fut.exception()
                msg = (f"the workers building it died {_allowed_failures()} times (out of memory? "
                       "killed?)" if type(exc).__name__ == "KilledWorker"
                       else f"task failed ({type(exc).__name__}: {exc})")
                shown = item.shown_source or item.source
                rec = {"record": "tree", "input": shown, "output": item.shown_output or item.output,
                       "status": "failed", "exit_code": 1,
                       "error": f"{STAGE}: {shown}: {msg}; re-run the batch"}
            rec["reason"] = why
            records.append(rec)
            emit(rec)
            fut.release()
    finally:
        if quiet:
            _unregister_quietly(client)
    _remove_orphans(items)
    return records


def _quiet_profiler(client) -> bool:
    """Register :class:`vegbake.batch_plugin.QuietProfiler` on ``client``'s workers for the
    batch; False where it could not be (an older cluster, a timeout): the trees build anyway."""
    try:
        from .batch_plugin import PLUGIN_NAME, QuietProfiler

        client.register_plugin(QuietProfiler(), name=PLUGIN_NAME)
        return True
    except Exception:  # only a saving of CPU time: never a reason to fail a batch
        return False


def _unregister_quietly(client) -> None:
    """The profiler back on the workers the batch quieted (``QuietProfiler.teardown``)."""
    try:
        from .batch_plugin import PLUGIN_NAME

        client.unregister_worker_plugin(PLUGIN_NAME)
    except Exception:  # a worker or the scheduler already gone: nothing left to restore
        pass


def _allowed_failures() -> int:
    import dask

    return int(dask.config.get("distributed.scheduler.allowed-failures", 3)) + 1
