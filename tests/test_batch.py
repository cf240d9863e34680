"""`vegbake batch` on dask.distributed: serial bytes, failures alone, a killed worker."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import distributed  # the `batch` extra; `make install` installs it
import pytest

from vegbake.cli import main
from vegbake.examples import write_example

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--no-ao", "--no-translucency", "--noise-size", "16"]


def _vegbake(*args, timeout=240):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "vegbake", *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _records(stdout):
    recs = [json.loads(line) for line in stdout.splitlines() if line.startswith("{")]
    return [r for r in recs if r["record"] == "tree"], [r for r in recs if r["record"] == "summary"]


@pytest.fixture(scope="module")
def forest(tmp_path_factory):
    d = tmp_path_factory.mktemp("forest")
    for i in range(3):
        write_example(d / "trees" / f"t{i}.obj", "small", i)
    serial = d / "serial"
    for i in range(3):  # `vegbake build`, in this process
        with pytest.raises(SystemExit) as exc:
            main(["build", str(d / "trees" / f"t{i}.obj"), "-o", str(serial / f"t{i}.glb"), "-q",
                  *FAST])
        assert exc.value.code == 0
    return d


def test_batch_matches_serial_builds_and_a_bad_tree_fails_alone(forest, tmp_path):
    trees = tmp_path / "trees"
    trees.mkdir()
    for i in range(3):
        for ext in (".obj", ".mtl"):
            (trees / f"t{i}{ext}").write_bytes((forest / "trees" / f"t{i}{ext}").read_bytes())
    (trees / "bad.obj").write_text("v 0 0 0\nthis is no OBJ\n")
    (trees / "empty.ply").write_bytes(b"")
    # same depth as serial/ relative to the inputs, so the stamps' relative paths agree
    outdir = forest / "batch_out"
    inputs = [trees, forest / "trees"]  # both: same names -> refused before any work
    res = _vegbake("batch", *inputs, "-o", outdir, "--workers", "2", *FAST)
    assert res.returncode == 2 and "two inputs would write" in res.stderr
    assert res.stderr.count("\n") == 1 and not outdir.exists()

    srcs = [forest / "trees" / f"t{i}.obj" for i in range(3)] + [trees / "bad.obj",
                                                                 trees / "empty.ply"]
    res = _vegbake("batch", *srcs, "-o", outdir, "--workers", "2", "--json", "--depfile", *FAST)
    assert res.returncode == 2, res.stderr  # exit code: the number of failed trees
    trees_, (summary,) = _records(res.stdout)
    by_name = {Path(r["input"]).name: r for r in trees_}
    assert sorted(by_name) == ["bad.obj", "empty.ply", "t0.obj", "t1.obj", "t2.obj"]
    for name in ("bad.obj", "empty.ply"):
        bad = by_name[name]
        assert bad["status"] == "failed" and name in bad["error"] and "\n" not in bad["error"]
    assert "Traceback" not in res.stderr
    for i in range(3):
        rec = by_name[f"t{i}.obj"]
        assert rec["status"] == "built"
        assert rec["counts"]["branches"] > 10 and set(rec["times"]) >= {"load", "wind", "export"}
        assert isinstance(rec["warnings"], list) and rec["worker"].startswith("tcp://")
        assert (outdir / f"t{i}.glb").read_bytes() == (forest / "serial" / f"t{i}.glb").read_bytes()
    assert {r["total"] for r in trees_} == {5}
    assert summary["built"] == 3 and summary["failed"] == 2 and summary["workers"] == 2
    # progress: done/total on every record, an ETA once a task has finished
    assert sorted(r["done"] for r in trees_) == [1, 2, 3, 4, 5]
    assert all(r["eta"] for r in trees_) and max(trees_, key=lambda r: r["done"])["eta"] == "0:00:00"
    assert sorted(p.name for p in outdir.iterdir()) == ["t0.glb", "t0.glb.d", "t1.glb", "t1.glb.d",
                                                        "t2.glb", "t2.glb.d"]
    dep = (outdir / "t0.glb.d").read_text()
    assert dep.startswith(f"{outdir / 't0.glb'}:") and str(forest / "trees" / "t0.mtl") in dep

    # up to date by the stamp: skipped; an edited tree is the only one rebuilt
    mtl = forest / "trees" / "t1.mtl"
    original = mtl.read_bytes()
    try:
        mtl.write_bytes(original + b"# edited\n")
        res = _vegbake("batch", *srcs[:3], "-o", outdir, "--workers", "1", *FAST)
    finally:
        mtl.write_bytes(original)
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("] up to date") == 2 and res.stderr.count("] built ") == 1
    assert "t1.glb in" in res.stderr and "[3/3]" in res.stderr


class SlowFirstTree(distributed.WorkerPlugin):
    """On a worker: the first tree of the batch stops at ``where`` (``"compute"``: after the
    stages, before export, as in a long bake; ``"write"``: its output fully written to the
    temporary file, before the rename), records its process id in ``marker`` and sleeps.
    Trees after the marker exists run normally."""

    def __init__(self, marker, where):
        self.marker, self.where = str(marker), where

    def _stop_here(self, tree):
        """Stop the first tree that gets here; the marker holds "pid tree-stem"."""
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, f"{os.getpid()} {tree}".encode())
        os.close(fd)
        time.sleep(120)

    def setup(self, worker):
        import types

        import vegbake.run as build
        import vegbake.io.files as files

        plugin = self
        if self.where == "compute":
            real = build.build_tree

            def build_tree(path, *args, **kwargs):
                tree = real(path, *args, **kwargs)
                plugin._stop_here(Path(path).stem)
                return tree

            build.build_tree = build_tree
        else:  # the writer's os.replace, in vegbake.io.files only
            shim = types.SimpleNamespace(**{k: getattr(os, k) for k in dir(os) if not k.startswith("__")})

            def replace(src, dst):
                if str(dst).endswith(".glb"):
                    plugin._stop_here(Path(dst).stem)
                return os.replace(src, dst)

            shim.replace = replace
            files.os = shim


@pytest.mark.parametrize("where", ["compute", "write"])
def test_killed_worker_leaves_no_partial_file_and_its_tree_is_retried(forest, tmp_path, where):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    from distributed import Client, LocalCluster

    marker = tmp_path / "slow.pid"
    outdir = forest / f"killed_{where}"
    outdir.mkdir()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        client.register_plugin(SlowFirstTree(marker, where))
        pids = client.run(os.getpid)
        srcs = [forest / "trees" / f"t{i}.obj" for i in range(3)]
        proc = subprocess.Popen(
            [sys.executable, "-m", "vegbake", "batch", *map(str, srcs), "-o", str(outdir),
             "--scheduler", cluster.scheduler_address, "--json", *FAST],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT)))
        deadline = time.monotonic() + 120
        while not (marker.exists() and marker.read_text()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        victim, stopped = marker.read_text().split()
        victim = int(victim)
        victim_addr = next(a for a, p in pids.items() if p == victim)
        # mid-tree: the stopped tree has no output yet (the other worker may already have
        # finished one of the others); stopped in the write, only the writer's temporary file
        assert not (outdir / f"{stopped}.glb").exists()
        if where == "write":
            (tmp,) = [p for p in outdir.iterdir() if p.name.endswith(".tmp")]
            assert tmp.name.startswith(f".{stopped}.glb") and tmp.stat().st_size > 1000
        os.kill(victim, signal.SIGKILL)
        out, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err
        head = err.splitlines()[0]  # the scheduler, its workers and the dashboard link
        assert cluster.scheduler_address in head and "2 worker(s)" in head
        assert re.search(r"dashboard http://127\.0\.0\.1:\d+/status", head), head
        recs, (summary,) = _records(out)
        assert summary["built"] == 3 and summary["failed"] == 0
        # the interrupted tree was built again, by another worker
        story = client.run_on_scheduler(
            lambda dask_scheduler: [(t[0], t[1], t[2]) for t in dask_scheduler.transition_log])
        # (the dead worker held the stopped tree and maybe one queued behind it)
        keys = {k for k, start, finish in story if start == "processing" and finish == "released"}
        assert 1 <= len(keys) <= 2, story
        for key in keys:
            assert sum(1 for k, s, f in story if k == key and f == "processing") == 2
            assert (key, "processing", "memory") in story
        assert all(r["worker"] != victim_addr for r in recs)

        if where == "compute":  # once is enough: a relative --config reaches workers elsewhere
            _relative_config_reaches_workers(cluster, srcs[0], tmp_path)
    assert sorted(p.name for p in outdir.iterdir()) == ["t0.glb", "t1.glb", "t2.glb"]
    for i in range(3):
        assert (outdir / f"t{i}.glb").read_bytes() == (forest / "serial" / f"t{i}.glb").read_bytes()


def _relative_config_reaches_workers(cluster, src, tmp_path):
    """The driver runs in tmp_path, the workers in the test's directory."""
    (tmp_path / "wind.toml").write_text("[wind]\nstrength = 0.5\n")
    res = subprocess.run(
        [sys.executable, "-m", "vegbake", "batch", str(src), "-o", "cfg_out",
         "--scheduler", cluster.scheduler_address, "--config", "wind.toml", "-q", *FAST],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
        env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert res.returncode == 0, res.stderr
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with pytest.raises(SystemExit) as exc:
            main(["build", str(src), "-o", "cfg_serial/t0.glb", "--config", "wind.toml", "-q",
                  *FAST])
    finally:
        os.chdir(cwd)
    assert exc.value.code == 0
    assert (tmp_path / "cfg_out/t0.glb").read_bytes() == (tmp_path / "cfg_serial/t0.glb").read_bytes()


def test_workers_run_one_thread_per_tree_and_the_bytes_do_not_change(forest, tmp_path):
    """Worker processes start with one BLAS/OpenMP thread (set before they import numpy) and
    cast a tree's AO in one thread (a serial build: one per CPU): 2 workers on 2 cores then
    run 2 threads, not 2 x 2.  The output is the serial build's, byte for byte."""
    from vegbake.batch import WORKER_ENV
    from vegbake.cli.batch import _local_client

    client, cluster = _local_client(1)
    try:
        (env,) = client.run(lambda: {k: os.environ.get(k) for k in WORKER_ENV}).values()
    finally:
        client.close()
        cluster.close()
    # one BLAS thread; no fixed malloc trim threshold (Dask's nanny sets 64 KiB by default)
    assert env == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                   "MALLOC_TRIM_THRESHOLD_": None}

    ao = ["--ao-rays", "4", "--no-translucency", "--noise-size", "16"]
    src = forest / "trees" / "t0.obj"
    serial = _vegbake("build", src, "-o", tmp_path / "serial" / "t0.glb", "--json", *ao)
    assert serial.returncode == 0, serial.stderr
    report = json.loads(serial.stdout)
    assert report["counts"]["ao_threads"] == (os.cpu_count() or 1)
    res = _vegbake("batch", src, "-o", tmp_path / "batch", "--workers", "1", "--json", *ao)
    assert res.returncode == 0, res.stderr
    (rec,), _ = _records(res.stdout)
    assert rec["status"] == "built" and rec["counts"]["ao_threads"] == 1
    assert (tmp_path / "batch" / "t0.glb").read_bytes() == (tmp_path / "serial" / "t0.glb").read_bytes()


_FAULTS = """
import resource, sys
import numpy as np
from vegbake.batch import tune_worker_malloc

def faults():  # minor page faults of 50 allocations of a 2 MiB array, each freed
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(50):
        a = np.ones(1 << 18)
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0

before = faults()
tuned = tune_worker_malloc()
print(before, tuned, faults(), tune_worker_malloc())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_worker_with_a_fixed_trim_threshold_reuses_large_arrays_again():
    """A `dask worker` started with Dask's defaults has MALLOC_TRIM_THRESHOLD_=65536, which
    fixes glibc's mmap threshold at 128 KiB: every large array is mapped and zero-filled
    afresh (one page fault per 4 KiB page).  Before its first tree the worker raises the
    thresholds (build_one -> tune_worker_malloc), and freed arrays are reused."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MALLOC_TRIM_THRESHOLD_="65536")
    out = subprocess.run([sys.executable, "-c", _FAULTS], env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    before, tuned, after, again = int(out[0]), out[1], int(out[2]), out[3]
    assert before >= 50 * 500  # 512 pages of 4 KiB per array, every time
    assert tuned == again == "True" and after < 2000  # the heap is reused
    env.pop("MALLOC_TRIM_THRESHOLD_")  # glibc's dynamic threshold: nothing to do
    out = subprocess.run([sys.executable, "-c", _FAULTS], env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out[1] == "False" and int(out[0]) < 5000


#: `vegbake batch` in a fresh process with Dask made as slow as a loaded machine: the
#: nanny's own close timeout (5 s: the worker process must stop in 4 s) cut to 1 ms, so its
#: join times out as it did at load 15 after a default-chain batch.  The first placeholder is the time
#: vegbake gives a worker to stop; the second, how many nanny starts time out first.
_SLOW_DASK = """
import sys
import distributed.nanny as nanny
import vegbake.cli.batch as cli_batch
from vegbake.cli import main

nanny.Nanny.close.__defaults__ = (0.001, "nanny-close")
cli_batch.WORKER_STOP_S = @CLOSE@
real_start, starts = nanny.Nanny.start_unsafe, []

async def start_unsafe(self):
    starts.append(1)
    if len(starts) <= @FAIL@:
        raise TimeoutError("simulated: the worker did not connect in time")
    return await real_start(self)

nanny.Nanny.start_unsafe = start_unsafe
main(sys.argv[1:])
"""


@pytest.fixture
def port_8787_taken():
    """Dask's default dashboard port held, as a user's own cluster or notebook holds it."""
    sock = socket.socket()
    try:
        sock.bind(("127.0.0.1", 8787))
        sock.listen()
    except OSError:  # already held by something else: just as good
        pass
    yield
    sock.close()


@pytest.mark.parametrize("case", ["close timing out", "start never succeeds"])
def test_dask_timeouts_under_load_are_never_a_traceback(tmp_path, case, port_8787_taken):
    """A dask TimeoutError was once printed as a traceback after the batch's output was
    written (load 15, the default LOD chain): Dask's 5 s nanny close.  Now the workers get
    60 s to stop (WORKER_STOP_S), a close that still times out after every output is written
    is a note (exit 0), a cluster start that times out is tried again (the first start fails
    here), and one that never starts is one line (exit 1, nothing written).  Port 8787 is
    held: the scheduler's HTTP server once took it by default and warned when it was busy
    (two more lines after the error)."""
    write_example(tmp_path / "trees" / "t0.obj", "small", 0)
    close, fail = {"close timing out": (0.001, 1), "start never succeeds": (60.0, 99)}[case]
    code = _SLOW_DASK.replace("@CLOSE@", repr(close)).replace("@FAIL@", str(fail))
    env = dict(os.environ, PYTHONPATH=str(ROOT), VEGBAKE_LODS="1")
    res = subprocess.run([sys.executable, "-c", code, "batch", str(tmp_path / "trees"), "-o",
                          str(tmp_path / "out"), "--workers", "1", *FAST], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    if case == "start never succeeds":
        assert res.returncode == 1 and not (tmp_path / "out" / "t0.glb").exists()
        (line,) = res.stderr.splitlines()
        assert line.startswith("vegbake: error: batch: the local Dask cluster of 1 worker(s) "
                               "did not start") and "TimeoutError: simulated" in line
        assert "fewer --workers" in line
        return
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "out" / "t0.glb").stat().st_size > 0
    lines = res.stderr.splitlines()
    assert lines[-1].startswith("batch: 1 trees: 1 built, 0 up to date, 0 failed")
    notes = [ln for ln in lines if "slow to close" in ln]
    assert len(notes) == 1 and "workers (given 0.001 s to stop): TimeoutError" in notes[0]
    # nothing else of Dask's (one run in ~10 under load had one more line, not kept: any
    # other line must at least not be an error or a traceback's)
    others = [ln for ln in lines if not ln.startswith("batch: ")]
    assert not any(w in ln for ln in others for w in ("Traceback", "Exception", "Error")), \
        res.stderr


def test_the_largest_source_is_submitted_first(tmp_path):
    """Longest first: the workers take the big trees while many are left, so the batch does
    not end waiting on one big tree; equal sizes keep their order, a missing file goes last."""
    from vegbake.batch import BatchItem, largest_first

    sizes = {"a": 10, "b": 300, "c": 10, "d": 50}
    items = []
    for name, n in sizes.items():
        (tmp_path / f"{name}.obj").write_bytes(b"v 0 0 0\n" * n)
        items.append((BatchItem(str(tmp_path / f"{name}.obj"), str(tmp_path / f"{name}.glb")), "new"))
    items.insert(1, (BatchItem(str(tmp_path / "gone.obj"), str(tmp_path / "gone.glb")), "new"))
    order = [Path(item.source).stem for item, _ in largest_first(items)]
    assert order == ["b", "d", "a", "c", "gone"]


def test_the_dask_profiler_is_off_while_the_batch_builds_and_back_after(tmp_path, monkeypatch):
    """Dask's statistical profiler (a stack sample every 10 ms) costs a worker CPU time per
    tree; the batch stops it on every worker for its run and starts it again at the end."""
    import vegbake.batch as batch
    from distributed import Client, LocalCluster, get_worker
    from vegbake.batch import plan_batch, run_batch
    from vegbake.cli.buildopts import job_from_options

    def probe(item, job, cache_dir=None):
        running = get_worker().periodic_callbacks["profile"].is_running()
        return {"record": "tree", "input": item.source, "output": item.output, "status": "built",
                "profiling": running}

    monkeypatch.setattr(batch, "build_one", probe)
    for i in range(2):
        write_example(tmp_path / "trees" / f"t{i}.obj", "small", i)
    job = job_from_options(fmt="glb", trunk=None, leaves=None, up_axis="auto", scale=1.0, config=None,
                           noise_size=16, no_ao=True, no_hl2=True, leaf_dir=None, leaf_size=64,
                           ao_rays=None, compact=False, seed=0, lods=1)
    items = plan_batch([tmp_path / "trees"], tmp_path / "out", job)

    def running(dask_worker):
        return [dask_worker.periodic_callbacks[k].is_running() for k in ("profile", "profile-cycle")]

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0") as cluster, \
            Client(cluster) as client:
        assert list(client.run(running).values()) == [[True, True]]
        recs = run_batch(items, job, client, skip_up_to_date=False)
        assert [r["profiling"] for r in recs] == [False, False]
        assert list(client.run(running).values()) == [[True, True]]
