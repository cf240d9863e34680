"""``vegbake batch SRC... -o OUTDIR``: many trees on a Dask cluster (docs/pipeline.md)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import sys
import time
from pathlib import Path

import click

from ..errors import OptionsError, VegbakeError
from .buildopts import SECTIONS, build_options, force_option, format_option, job_from_options
from .helpfmt import SectionedCommand
from .common import cache_options, json_option, verbosity_options

__all__ = ["batch"]

STAGE = "batch"
#: Exit codes count failed trees up to this many.
MAX_EXIT = 100


#: Signals a terminal sends to its whole foreground process group (Ctrl-C, a closed
#: terminal): the local workers must not act on them, this process tears them down.
_GROUP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGHUP") if hasattr(signal, n))
#: The resource tracker's "leaked semaphore objects" warning after an interrupted batch.
_TRACKER_WARNING = "ignore::UserWarning:multiprocessing.resource_tracker"


@contextlib.contextmanager
def _children_without_terminal_signals():
    """Processes multiprocessing spawns meanwhile start with SIGINT and SIGHUP blocked.

    Ctrl-C reaches every process of the terminal's process group; a Dask worker then
    printed a KeyboardInterrupt traceback (often while still importing distributed).  A
    blocked signal stays blocked across fork and exec, so the workers (restarted ones
    too) and multiprocessing's resource tracker never act on it, while this process keeps
    its handlers and stops them.  The mask is set only in the thread that spawns, around
    the spawn (distributed spawns from its own threads), through
    ``multiprocessing.util.spawnv_passfds``, which every spawn goes through.
    """
    from multiprocessing import util

    real = util.spawnv_passfds

    def spawn(path, args, passfds):
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _GROUP_SIGNALS)
        try:
            return real(path, args, passfds)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    env = os.environ.get("PYTHONWARNINGS")
    usable = hasattr(signal, "pthread_sigmask") and bool(_GROUP_SIGNALS)
    if usable:
        util.spawnv_passfds = spawn
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, (env, _TRACKER_WARNING)))
    try:
        yield
    finally:
        if usable:
            util.spawnv_passfds = real
        if env is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = env


#: Floors for the timeouts a loaded machine needs (Dask's defaults: connect 30 s, and a
#: nanny gives its worker process 4 s to stop, then 5 s to be joined after SIGKILL): at load 15
#: a worker that held a default-chain build (wgpu, a large heap) took longer, and the close
#: raised ``TimeoutError`` after every output was written.
CONNECT_TIMEOUT_S = 120.0
#: A worker process's time to stop (then SIGKILL, and as long again to be joined).
WORKER_STOP_S = 60.0
#: The client's and the cluster's close (the workers are closed first).
CLOSE_TIMEOUT_S = 120.0
#: Starts of the local cluster before the batch gives up with one line.
CLUSTER_STARTS = 2
#: What a Dask cluster raises when it is slow or gone (``TimeoutError`` is ``OSError``'s
#: sibling; CommClosedError is an IOError; "Nanny failed to start" is a RuntimeError).
_CLUSTER_ERRORS = (TimeoutError, OSError, RuntimeError)


def _cluster_config():
    """At least :data:`CONNECT_TIMEOUT_S` for connecting (workers copy the config at spawn)."""
    import dask
    from dask.utils import parse_timedelta

    from ..batch import WORKER_ENV

    connect = max(CONNECT_TIMEOUT_S, parse_timedelta(
        dask.config.get("distributed.comm.timeouts.connect"), "s") or 0.0)
    spawn_env = {**dask.config.get("distributed.nanny.pre-spawn-environ"), **WORKER_ENV}
    return {"distributed.nanny.pre-spawn-environ": spawn_env,
            "distributed.comm.timeouts.connect": f"{connect}s"}


#: The local scheduler's HTTP server (health and metrics routes; Dask starts it whatever
#: ``dashboard_address`` says) on a free loopback port, with no dashboard.
SCHEDULER_HTTP = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}


def _local_client(workers: int):
    """A local cluster and its client: started up to :data:`CLUSTER_STARTS` times (a
    start that times out is torn down and tried again), else one line, exit 1."""
    from distributed import Client, LocalCluster

    import dask

    from ..batch import WORKER_ENV

    last = None
    for _ in range(CLUSTER_STARTS):
        cluster = client = None
        # before the spawn, so before numpy loads in the worker; the nanny reads it at its start
        saved = {k: os.environ.pop(k) for k in WORKER_ENV if k in os.environ}  # ours win
        try:
            with dask.config.set(_cluster_config()):
                # no dashboard, and the scheduler's HTTP routes on a free loopback port: Dask's
                # default 8787 is often a user's own cluster's (a busy port was a warning line)
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL,
                                       scheduler_kwargs=SCHEDULER_HTTP)
                client = Client(cluster)
            return client, cluster
        except _CLUSTER_ERRORS as exc:
            last = exc
            _close_quietly(client, cluster)
        finally:
            for k in WORKER_ENV:
                os.environ.pop(k, None)
            os.environ.update(saved)
    raise ClusterError(f"the local Dask cluster of {workers} worker(s) did not start "
                       f"({_describe(last)}), {CLUSTER_STARTS} tries", stage=STAGE,
                       fix="re-run the batch on a less loaded machine, or with fewer --workers")


class ClusterError(VegbakeError, RuntimeError):
    """The Dask cluster did not start or stopped answering (not a tree's fault)."""

    exit_code = 1


def _describe(exc) -> str:
    """``TypeName: message`` of an exception and of the cause Dask wraps in it, one line."""
    parts = []
    while exc is not None and len(parts) < 3:
        text = " ".join(str(exc).split())
        parts.append(f"{type(exc).__name__}: {text}" if text else type(exc).__name__)
        exc = exc.__cause__ or exc.__context__
    return " <- ".join(parts)


async def _close_workers(cluster, timeout: float) -> None:
    import asyncio

    done = await asyncio.gather(*(w.close(timeout=timeout) for w in list(cluster.workers.values())),
                                return_exceptions=True)
    for exc in done:  # each nanny is closed even when its worker's join timed out
        if isinstance(exc, BaseException):
            raise exc


def _close_quietly(client, cluster) -> str | None:
    """Close the client and the local cluster; never raises.  The workers get
    :data:`WORKER_STOP_S` to stop (Dask's own close gives them 4 s); a worker process
    still alive after every try is killed.  Returns what went wrong (one line), or None."""
    import signal as _signal

    problems = []
    pids = []
    if cluster is not None:
        for w in list(getattr(cluster, "workers", {}).values()):
            proc = getattr(getattr(w, "process", None), "process", None)
            if getattr(proc, "pid", None):
                pids.append(proc.pid)
    steps = []
    if client is not None:
        steps.append(("client", lambda: client.close(timeout=CLOSE_TIMEOUT_S)))
    if cluster is not None:
        steps.append((f"workers (given {WORKER_STOP_S:g} s to stop)",
                      lambda: cluster.sync(_close_workers, cluster, WORKER_STOP_S)))
        steps.append(("cluster", lambda: cluster.close(timeout=CLOSE_TIMEOUT_S)))
    for what, step in steps:
        try:
            step()
        except Exception as exc:  # noqa: BLE001 - a close must not fail a finished batch
            problems.append(f"{what}: {_describe(exc)}")
    if problems:  # a worker process the nanny lost track of: still our (unjoined) child
        import multiprocessing

        for child in multiprocessing.active_children():
            if child.pid in pids:
                with contextlib.suppress(OSError):
                    os.kill(child.pid, _signal.SIGKILL)
                child.join(10.0)
    return "; ".join(problems) or None


def _vegbake_version() -> str:
    from .. import __version__

    return __version__


def _check_versions(client, address: str) -> None:
    """Every worker must run this vegbake version (else its bytes and stamps differ)."""
    from .. import __version__

    try:
        versions = client.run(_vegbake_version)
    except Exception as exc:  # a worker without vegbake cannot unpickle the call
        raise OptionsError(f"a worker of {address} cannot run vegbake ({type(exc).__name__}: "
                           f"{exc})", stage=STAGE,
                           fix=f"pip install 'vegbake[batch]=={__version__}' on every worker") from None
    bad = {w: v for w, v in versions.items() if v != __version__}
    if bad:
        w, v = next(iter(bad.items()))
        raise OptionsError(f"worker {w} runs vegbake {v}, this is {__version__} "
                           f"({len(bad)} of {len(versions)} workers differ)", stage=STAGE,
                           fix=f"pip install 'vegbake[batch]=={__version__}' on every worker")


def _remote_client(address: str, quiet: bool):
    from distributed import Client

    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise OptionsError(f"cannot reach the Dask scheduler at {address} ({exc})", stage=STAGE,
                           fix="start one with `dask scheduler` (and `dask worker ADDRESS` on "
                               "each machine), or check the address") from None
    _check_versions(client, address)
    if not quiet:
        n = len(client.scheduler_info().get("workers", {}))
        link = client.dashboard_link or "no dashboard (install bokeh on the scheduler)"
        click.echo(f"{STAGE}: scheduler {address}, {n} worker(s); dashboard {link}", err=True)
        if n == 0:
            click.echo(f"{STAGE}: no workers yet: tasks wait until `dask worker {address}` "
                       "joins", err=True)
    return client


def _absolute(job):
    """The job with its config and leaf-set paths absolute: workers run in other directories
    (the stamp records paths relative to each output, so its bytes do not change)."""
    import dataclasses

    config = os.path.abspath(job.config) if job.config else None
    leaf = os.path.abspath(job.bake.leaf_dir) if job.bake.leaf_dir else None
    return dataclasses.replace(job, config=config,
                               bake=dataclasses.replace(job.bake, leaf_dir=leaf))


def _line(rec: dict) -> str:
    eta = f", ETA {rec['eta']}" if rec["done"] < rec["total"] and rec.get("eta") else ""
    head = f"{STAGE}: [{rec['done']:>{len(str(rec['total']))}}/{rec['total']}{eta}]"
    if rec["status"] == "failed":
        return f"{head} failed {rec['input']}: {rec['error']}"
    if rec["status"] == "skipped":
        return f"{head} up to date {rec['output']}"
    return f"{head} built {rec['output']} in {rec['seconds']:.2f} s"


@click.command("batch", cls=SectionedCommand, sections=SECTIONS)
@click.argument("sources", metavar="SRC...", nargs=-1, required=True,
                type=click.Path(path_type=Path))
@click.option("-o", "--output", "outdir", required=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Output directory: SRC NAME.obj becomes OUTDIR/NAME.glb.")
@click.option("--workers", type=int, default=None,
              help="Worker processes of the local Dask cluster.  [default: one per CPU, at most "
                   "one per tree]")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Use a running Dask cluster (`dask scheduler` + `dask worker`) instead.  "
                   "[default: a local cluster]")
@format_option("glb")
@click.option("--depfile", "depfiles", is_flag=True,
              help="Also write a make depfile for every tree, OUT.d beside its output "
                   "(OUTDIR/NAME.glb.d), as a bare `build --depfile` does.")
@click.option("--rebuild", is_flag=True, help="Build every tree, even those up to date.")
@force_option
@build_options
@cache_options
@json_option
@verbosity_options
def batch(sources, outdir, workers, scheduler, fmt, depfiles, rebuild, force, cache_dir, no_cache,
          as_json, verbose, quiet, **options):
    """Build every SRC (model files, or directories of them) into OUTDIR on Dask.

    One task per tree, each written atomically by its worker; the bytes are those of
    `vegbake build SRC -o OUTDIR/NAME.glb` with the same options.  Outputs whose build
    stamp is up to date are skipped.  A bad tree fails alone with its one-line error; the
    exit code is the number of trees that failed (at most 100).  A worker that dies during
    a tree leaves no output file and its task runs again on another worker.  The stamps
    are read before any cluster starts: when every output is up to date, none starts.
    """
    from ..batch import plan_batch

    if workers is not None and scheduler is not None:
        raise OptionsError("--workers and --scheduler exclude each other", stage=STAGE,
                           fix="size a remote cluster with its `dask worker` processes")
    if workers is not None and workers < 1:
        raise OptionsError(f"--workers must be >= 1, got {workers}", stage=STAGE,
                           fix="pass --workers 2")
    job = _absolute(job_from_options(fmt=fmt, stage=STAGE, **options))
    items = plan_batch(sources, outdir, job, depfiles=depfiles, force=force)
    with _children_without_terminal_signals():
        _run(items, job, workers=workers, scheduler=scheduler, rebuild=rebuild,
             cache_dir=cache_dir, no_cache=no_cache, as_json=as_json, quiet=quiet)


def _run(items, job, *, workers, scheduler, rebuild, cache_dir, no_cache, as_json, quiet):
    """The batch once planned: the cluster (if a tree needs building), the runs, the summary."""
    from ..batch import run_batch, split_up_to_date
    from ..cache import default_cache_dir

    t0 = time.perf_counter()
    split = split_up_to_date(items, job, skip_up_to_date=not rebuild)
    cache = None
    if not no_cache:
        root = cache_dir or default_cache_dir()
        cache = os.path.abspath(root) if root is not None else None
    client = cluster = None
    if split[1] and scheduler is not None:
        client = _remote_client(scheduler, quiet)
    elif split[1]:
        n = workers or max(1, min(os.cpu_count() or 1, len(split[1])))
        client, cluster = _local_client(n)
    n_workers = len(client.scheduler_info().get("workers", {})) if client is not None else 0

    from ..progress import Progress

    bar = Progress(STAGE, len(items), unit="tree", enabled=not (quiet or as_json))

    def show(done, total, rec):
        bar.update(1)
        if as_json:
            click.echo(json.dumps(rec, sort_keys=True, default=float))
            return
        if quiet and rec["status"] != "failed":
            return
        line = _line(rec)
        if bar.active:
            from tqdm import tqdm

            tqdm.write(line, file=sys.stderr)
        else:
            click.echo(line, err=True)

    try:
        records = run_batch(items, job, client, report=show, split=split, cache_dir=cache)
    except (TimeoutError, OSError) as exc:  # the cluster, not a tree: trees already written are kept
        raise ClusterError(f"the Dask cluster stopped answering ({_describe(exc)})", stage=STAGE,
                           fix="re-run the batch: finished trees are up to date and skipped") from None
    finally:
        bar.close()
        problem = _close_quietly(client, cluster)
        if problem and not (quiet or as_json):
            click.echo(f"{STAGE}: note: the cluster was slow to close ({problem}); every "
                       "output is written", err=True)
    seconds = time.perf_counter() - t0
    counts = {s: sum(r["status"] == s for r in records) for s in ("built", "skipped", "failed")}
    summary = {"record": "summary", "total": len(records), **counts, "seconds": seconds,
               "workers": n_workers, "scheduler": scheduler or "local",
               "trees_per_minute": 60.0 * counts["built"] / seconds if seconds > 0 else 0.0}
    if as_json:
        click.echo(json.dumps(summary, sort_keys=True, default=float))
    elif not quiet or counts["failed"]:
        click.echo(f"{STAGE}: {len(records)} trees: {counts['built']} built, {counts['skipped']} "
                   f"up to date, {counts['failed']} failed in {seconds:.1f} s on {n_workers} "
                   f"worker(s)", err=True)
    sys.exit(min(counts["failed"], MAX_EXIT))
